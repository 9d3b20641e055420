# libFuzzer targets, built with clang++ directly (the rest of the tree builds
# with g++), only when clang++ is found. -DHILSTAND_FUZZ=ON makes a missing
# clang++ an error instead of a skip.
find_program(HILSTAND_CLANGXX NAMES clang++ clang++-14)
if(NOT HILSTAND_CLANGXX)
  if(HILSTAND_FUZZ)
    message(FATAL_ERROR "HILSTAND_FUZZ=ON but clang++ was not found (tools/setup-deps installs clang)")
  endif()
  message(STATUS "clang++ not found: libFuzzer targets skipped")
  return()
endif()

set(_fuzz_bin ${PROJECT_BINARY_DIR}/bin/macnet_codec_fuzz)
set(_fuzz_sources ${PROJECT_SOURCE_DIR}/tests/fuzz/macnet_codec_fuzz.cc ${PROJECT_SOURCE_DIR}/drivers/macnet/codec.cc)
add_custom_command(
  OUTPUT ${_fuzz_bin}
  COMMAND ${HILSTAND_CLANGXX} -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
          -I${PROJECT_SOURCE_DIR}/src -I${PROJECT_SOURCE_DIR}/drivers ${_fuzz_sources} -lfmt -o ${_fuzz_bin}
  DEPENDS ${_fuzz_sources} ${PROJECT_SOURCE_DIR}/drivers/macnet/codec.h
  COMMENT "Building the MacNet codec fuzzer with clang++"
  VERBATIM)
add_custom_target(macnet_codec_fuzz ALL DEPENDS ${_fuzz_bin})

# Bounded run: new inputs go to the build tree, seeds are read from the source tree.
file(MAKE_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz-corpus/macnet)
add_test(NAME fuzz.macnet_codec
         COMMAND ${_fuzz_bin} -max_total_time=10 -runs=1000000 -seed=1 -max_len=4096
                 ${PROJECT_BINARY_DIR}/fuzz-corpus/macnet ${PROJECT_SOURCE_DIR}/tests/fuzz/corpus/macnet)
set_tests_properties(fuzz.macnet_codec PROPERTIES TIMEOUT 120)
