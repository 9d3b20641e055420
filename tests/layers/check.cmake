# ctest's test of the layer check: configures tests/layers/project with one CASE
# and requires the outcome that case calls for.
#   cmake -DCASE=... -DSOURCE_DIR=<repository> -DWORK_DIR=<scratch> -P check.cmake
# downward configures; every other case must fail, with the message that names the edge.
set(expect_downward "")
set(expect_upward "top \\(src/top, layer 1\\) links high \\(src/high, layer 2\\): a module links only lower layers")
set(expect_same_layer "top \\(src/top, layer 2\\) links peer \\(src/peer, layer 2\\)")
set(expect_driver "top \\(src/top\\) links the driver device \\(drivers/device\\): the core never links a driver")
set(expect_no_layer "module top \\(src/top\\): LAYER must be a whole number")

file(REMOVE_RECURSE ${WORK_DIR})
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR}/tests/layers/project -B ${WORK_DIR}
                        -DCASE=${CASE} -DHILSTAND_SOURCE_DIR=${SOURCE_DIR}
                RESULT_VARIABLE status OUTPUT_VARIABLE out ERROR_VARIABLE err)
string(REGEX REPLACE "[ \t\r\n]+" " " err "${err}")  # CMake wraps long messages
if(CASE STREQUAL "downward")
  if(NOT status EQUAL 0)
    message(FATAL_ERROR "a project whose edges all go down was refused:\n${err}")
  endif()
  return()
endif()
if(status EQUAL 0)
  message(FATAL_ERROR "CASE=${CASE}: the configuration succeeded; the layer check must refuse it")
endif()
if(NOT err MATCHES "${expect_${CASE}}")
  message(FATAL_ERROR "CASE=${CASE}: refused, but without the message '${expect_${CASE}}':\n${err}")
endif()
