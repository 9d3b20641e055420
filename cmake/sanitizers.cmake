# -DHILSTAND_SANITIZE=address,undefined (ASan + UBSan) or =thread (TSan):
# every target of the tree, libraries, executables and tests alike, compiles
# and links with the sanitizers, so the children the tests start
# (bin/hilstand, bin/hilstand-sim) are checked too. tools/test --all builds both
# configurations and sets the runtime options (halt on the first report, logs
# kept in the build tree). The libFuzzer targets build with their own
# sanitizers, and the benchmarks and figure tools measure speed and print
# figures: none of them is built here by default.
set(HILSTAND_SANITIZE "" CACHE STRING "Sanitizers for every target: address,undefined | address | undefined | thread (empty: none)")
if(HILSTAND_SANITIZE)
  string(REPLACE "," ";" _sanitizers "${HILSTAND_SANITIZE}")
  foreach(s IN LISTS _sanitizers)
    if(NOT s MATCHES "^(address|undefined|thread)$")
      message(FATAL_ERROR "HILSTAND_SANITIZE=${HILSTAND_SANITIZE}: unknown sanitizer '${s}' (use address,undefined or thread)")
    endif()
  endforeach()
  if("thread" IN_LIST _sanitizers AND "address" IN_LIST _sanitizers)
    message(FATAL_ERROR "HILSTAND_SANITIZE=${HILSTAND_SANITIZE}: thread and address cannot be combined; build them in two trees")
  endif()
  # -O1 -g1: stacks with file and line at a bearable speed; -g1 keeps the line
  # tables a report needs and drops the variable and type information that
  # made a fifth of the compile time and most of the link time. It comes
  # after the build type's -O3 on the command line, so it wins.
  add_compile_options(-fsanitize=${HILSTAND_SANITIZE} -fno-omit-frame-pointer -O1 -g1)
  add_link_options(-fsanitize=${HILSTAND_SANITIZE})
  # The instrumentation defeats g++'s flow analysis: -Wmaybe-uninitialized then
  # fires inside libstdc++ (std::regex's std::function states) under -Werror.
  # The Release tree keeps the warning.
  add_compile_options(-Wno-maybe-uninitialized)
  if("undefined" IN_LIST _sanitizers)
    # UB ends the process (and so fails the test) instead of printing and going on.
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
  if("address" IN_LIST _sanitizers AND "undefined" IN_LIST _sanitizers)
    # With g++'s shared libasan and libubsan, UBSan ignores log_path and writes to
    # stderr, which hilstand-sim's parent drains unread; linked in, both honour it.
    add_link_options(-static-libasan -static-libubsan)
  endif()
  if("thread" IN_LIST _sanitizers)
    # Tests that assert wall-clock bounds of real-time runs skip those
    # assertions under TSan, which slows every memory access several fold.
    add_compile_definitions(HILSTAND_TSAN=1)
    # Asio's std_fenced_block uses atomic_thread_fence, which TSan does not
    # model; g++ warns (-Wtsan) in every file that includes Asio.
    add_compile_options(-Wno-tsan)
  endif()
  message(STATUS "hilstand: sanitizers ${HILSTAND_SANITIZE}")
  set(_hilstand_extras_default OFF)
else()
  set(_hilstand_extras_default ON)
endif()
option(HILSTAND_BENCHMARKS "Build the Google Benchmark executables (tests/bench)" ${_hilstand_extras_default})
option(HILSTAND_FIGURE_TOOLS "Build the tools that print the READMEs' figures (tools/executables.cmake)" ${_hilstand_extras_default})
option(HILSTAND_FUZZ_TARGETS "Build the libFuzzer targets when clang++ is found (tests/fuzz)" ${_hilstand_extras_default})
