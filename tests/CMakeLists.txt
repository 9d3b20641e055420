# One GoogleTest executable per test directory, each linked to the modules it tests.
#   hilstand_test_suite(NAME DIR dir DEPS libs... [SLOW Suite.Test...] [LABELS label...])
# SLOW names the tests (GoogleTest filter patterns) that take minutes; they get
# the ctest label `slow`, which the sanitizer builds of tools/test --all skip.
# LABELS are ctest labels for every test of the suite (`ctest -L interop`).
function(hilstand_test_suite name)
  cmake_parse_arguments(ARG "SKIP_UNDER_TSAN" "DIR" "DEPS;SLOW;LABELS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${ARG_DIR}/*_test.cc)
  if(NOT sources)
    message(STATUS "test suite ${name}: no tests in tests/${ARG_DIR} yet")
    return()
  endif()
  if(ARG_SKIP_UNDER_TSAN AND HILSTAND_SANITIZE MATCHES "thread")
    # The code the suite checks runs on one thread (tests/suites.cmake says why for each):
    # ThreadSanitizer has nothing to find there, and the ASan + UBSan build runs the suite.
    message(STATUS "test suite ${name}: single-threaded code, not built under ThreadSanitizer")
    return()
  endif()
  # Every test carries its suite's directory as a label (ctest -L pg), besides any it names.
  list(PREPEND ARG_LABELS ${ARG_DIR})
  add_executable(${name} ${sources})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})  # tests/support/
  target_compile_definitions(${name} PRIVATE
    HILSTAND_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    HILSTAND_BINARY_DIR="${PROJECT_BINARY_DIR}"
    # Public data beside the repository, read by tests only (each skips when it is absent).
    HILSTAND_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  hilstand_warnings(${name})
  # The code under test is the libraries', built as they ship; a test's own code is
  # mostly calls and comparisons, and with less optimisation it compiles in a fifth
  # (Release, -O1) to a third (sanitizers, -O0) less time.
  if(HILSTAND_SANITIZE)
    target_compile_options(${name} PRIVATE -O0)
  else()
    target_compile_options(${name} PRIVATE -O1)
  endif()
  # A run the tests make never reads or leaves the user's unsafe-stand markers
  # (hilstand run --acknowledge-unsafe); tests of the markers set their own.
  set(state ENVIRONMENT "HILSTAND_STATE_DIR=${PROJECT_BINARY_DIR}/test-state")
  list(JOIN ARG_LABELS ";" labels)
  set(labels LABELS "${labels}")
  if(ARG_SLOW)
    list(JOIN ARG_SLOW ":" slow)
    gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${slow}"
                         PROPERTIES ${labels} ${state})
    gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 60 TEST_FILTER "${slow}"
                         PROPERTIES LABELS "slow;${ARG_LABELS}" ${state})
  else()
    gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 60
                         PROPERTIES ${labels} ${state})
  endif()
endfunction()

include(${CMAKE_CURRENT_SOURCE_DIR}/suites.cmake)

# The layer check (cmake/layers.cmake) on a project of its own: it accepts edges that go down
# and refuses an upward, a same-layer and a core-to-driver edge, and a module with no layer.
foreach(case downward upward same_layer driver no_layer)
  add_test(NAME Layers.${case}
           COMMAND ${CMAKE_COMMAND} -DCASE=${case} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/layers/${case} -P ${CMAKE_CURRENT_SOURCE_DIR}/layers/check.cmake)
  set_tests_properties(Layers.${case} PROPERTIES LABELS layers)
endforeach()
if(HILSTAND_BENCHMARKS)
  add_subdirectory(bench)
endif()
