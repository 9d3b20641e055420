# Google Benchmark executables: build/bin/hilstand-bench-<area>. Run with tools/bench.
function(hilstand_bench name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE HILSTAND_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  hilstand_warnings(${name})
endfunction()

include(${CMAKE_CURRENT_SOURCE_DIR}/benches.cmake)
