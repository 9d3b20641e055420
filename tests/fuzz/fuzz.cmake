# libFuzzer targets, built with clang++ directly (the rest of the tree builds
# with g++), only when clang++ is found. -DHILSTAND_FUZZ=ON makes a missing
# clang++ an error instead of a skip. README.md beside this file says what each
# target feeds and how to run one for longer.
find_program(HILSTAND_CLANGXX NAMES clang++ clang++-14)
if(NOT HILSTAND_CLANGXX)
  if(HILSTAND_FUZZ)
    message(FATAL_ERROR "HILSTAND_FUZZ=ON but clang++ was not found (tools/setup-deps installs clang)")
  endif()
  message(STATUS "clang++ not found: libFuzzer targets skipped")
  return()
endif()

set(_fuzz_dir ${PROJECT_SOURCE_DIR}/tests/fuzz)
set(_fuzz_obj_dir ${PROJECT_BINARY_DIR}/fuzz-obj)
# The TOML parser is the Debian toml++ library hilstand links, as it ships
# (release, uninstrumented): the fuzzers measure hilstand's readers, and one
# execution stays several times cheaper than with toml++ compiled from its
# header under the sanitizers.
get_target_property(_fuzz_eigen_include Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
set(_fuzz_flags -std=c++20 -O2 -g -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined
    -fno-sanitize-recover=undefined -DTOML_HEADER_ONLY=0 -DTOML_SHARED_LIB=1 -DHILSTAND_FUZZ_FIXTURES="${_fuzz_dir}/fixtures"
    -I${PROJECT_SOURCE_DIR}/src -I${PROJECT_SOURCE_DIR}/drivers -I${PROJECT_BINARY_DIR}/generated
    -I${_fuzz_dir} -isystem ${_fuzz_eigen_include})

# No fill of fresh allocations, a smaller quarantine and shorter allocation
# stacks: about half the cost of an execution of the file readers, which
# allocate a lot, for a shorter use-after-free window.
set(_fuzz_asan_options ASAN_OPTIONS=max_malloc_fill_size=0:quarantine_size_mb=16:malloc_context_size=4)

# One clang object per source file, shared by every fuzzer that lists it.
function(_hilstand_fuzz_object source out_var)
  file(RELATIVE_PATH rel ${PROJECT_SOURCE_DIR} ${source})
  set(obj ${_fuzz_obj_dir}/${rel}.o)
  get_property(done GLOBAL PROPERTY _hilstand_fuzz_obj_${rel} SET)
  if(NOT done)
    set_property(GLOBAL PROPERTY _hilstand_fuzz_obj_${rel} TRUE)
    get_filename_component(obj_dir ${obj} DIRECTORY)
    file(MAKE_DIRECTORY ${obj_dir})
    add_custom_command(
      OUTPUT ${obj}
      COMMAND ${HILSTAND_CLANGXX} ${_fuzz_flags} -MD -MF ${obj}.d -c ${source} -o ${obj}
      DEPENDS ${source}
      DEPFILE ${obj}.d
      COMMENT "clang++ (fuzz) ${rel}"
      VERBATIM)
  endif()
  set(${out_var} ${obj} PARENT_SCOPE)
endfunction()

# A module directory (e.g. src/model) as a static archive of clang objects, so a
# fuzzer links the objects it uses and follows the module as others add files.
# Several fuzzers link the same archive: one custom target (fuzz_lib_<name>)
# builds it, and each fuzzer waits for that target, so parallel builds never
# run the archive's rules twice at once (CMake's rule for an output that more
# than one target uses).
find_program(HILSTAND_AR NAMES llvm-ar-14 llvm-ar ar REQUIRED)
function(_hilstand_fuzz_module dir out_var)
  string(REPLACE "/" "_" name ${dir})
  set(lib ${_fuzz_obj_dir}/lib${name}.a)
  get_property(done GLOBAL PROPERTY _hilstand_fuzz_lib_${name} SET)
  if(NOT done)
    set_property(GLOBAL PROPERTY _hilstand_fuzz_lib_${name} TRUE)
    file(GLOB sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/${dir}/*.cc)
    set(objs)
    foreach(src ${sources})
      _hilstand_fuzz_object(${src} obj)
      list(APPEND objs ${obj})
    endforeach()
    add_custom_command(
      OUTPUT ${lib}
      COMMAND ${CMAKE_COMMAND} -E rm -f ${lib}
      COMMAND ${HILSTAND_AR} rcs ${lib} ${objs}
      DEPENDS ${objs}
      COMMENT "Archiving ${dir} for the fuzzers"
      VERBATIM)
    add_custom_target(fuzz_lib_${name} DEPENDS ${lib})
  endif()
  set(${out_var} ${lib} PARENT_SCOPE)
  set(${out_var}_target fuzz_lib_${name} PARENT_SCOPE)
endfunction()

# hilstand_fuzzer(NAME name CORPUS dir [SOURCES files...] [MODULES dirs...] [ARGS libFuzzer flags...])
# builds bin/<name>_fuzz from tests/fuzz/<name>_fuzz.cc, the single sources
# listed and the module directories it reads through, and adds two tests:
# fuzz.<name> (a bounded run from the seeds in corpus/<dir>) and
# fuzz.<name>.regressions (every file in regressions/<dir> replayed once).
function(hilstand_fuzzer)
  cmake_parse_arguments(ARG "" "NAME;CORPUS" "SOURCES;MODULES;ARGS" ${ARGN})
  set(bin ${PROJECT_BINARY_DIR}/bin/${ARG_NAME}_fuzz)
  set(objs)
  foreach(src ${_fuzz_dir}/${ARG_NAME}_fuzz.cc ${ARG_SOURCES})
    if(NOT IS_ABSOLUTE ${src})
      set(src ${PROJECT_SOURCE_DIR}/${src})
    endif()
    _hilstand_fuzz_object(${src} obj)
    list(APPEND objs ${obj})
  endforeach()
  set(libs)
  set(lib_targets)
  foreach(dir ${ARG_MODULES})
    _hilstand_fuzz_module(${dir} lib)
    list(APPEND libs ${lib})
    list(APPEND lib_targets ${lib_target})
  endforeach()
  add_custom_command(
    OUTPUT ${bin}
    COMMAND ${HILSTAND_CLANGXX} -fsanitize=fuzzer,address,undefined ${objs} -Wl,--start-group ${libs}
            -Wl,--end-group -ltomlplusplus -lfmt -lexpat -o ${bin}
    DEPENDS ${objs} ${libs}
    COMMENT "Linking the ${ARG_NAME} fuzzer"
    VERBATIM)
  add_custom_target(${ARG_NAME}_fuzz ALL DEPENDS ${bin})
  if(lib_targets)
    add_dependencies(${ARG_NAME}_fuzz ${lib_targets})
  endif()

  # Bounded run: new inputs go to the build tree, seeds are read from the source tree.
  set(work ${PROJECT_BINARY_DIR}/fuzz-corpus/${ARG_CORPUS})
  file(MAKE_DIRECTORY ${work})
  add_test(NAME fuzz.${ARG_NAME}
           COMMAND ${bin} -max_total_time=10 -seed=1 -timeout=10 -rss_limit_mb=2048 ${ARG_ARGS}
                   ${work} ${_fuzz_dir}/corpus/${ARG_CORPUS})
  set_tests_properties(fuzz.${ARG_NAME} PROPERTIES TIMEOUT 120 ENVIRONMENT ${_fuzz_asan_options})
  # Every crash a fuzzer found is kept as a file here; each must now pass.
  file(GLOB regressions CONFIGURE_DEPENDS ${_fuzz_dir}/regressions/${ARG_CORPUS}/*)
  list(FILTER regressions EXCLUDE REGEX "/README[^/]*$")
  if(regressions)
    add_test(NAME fuzz.${ARG_NAME}.regressions
             COMMAND ${bin} -timeout=10 -rss_limit_mb=2048 ${ARG_ARGS} ${regressions})
    set_tests_properties(fuzz.${ARG_NAME}.regressions PROPERTIES TIMEOUT 120 ENVIRONMENT ${_fuzz_asan_options})
  endif()
endfunction()

set(_readers src/experiments src/maccor src/demand src/model src/records src/common)  # in link order
hilstand_fuzzer(NAME macnet_codec CORPUS macnet SOURCES drivers/macnet/codec.cc ARGS -max_len=4096)
hilstand_fuzzer(NAME relay_codec CORPUS relay SOURCES drivers/relay/relay_codec.cc ARGS -max_len=256)
hilstand_fuzzer(NAME waveform CORPUS waveform SOURCES src/model/mwf.cc ARGS -max_len=4096)
hilstand_fuzzer(NAME procedure CORPUS procedure MODULES src/maccor src/common ARGS -max_len=8192)
hilstand_fuzzer(NAME scpi_codec CORPUS scpi SOURCES drivers/eload/scpi_codec.cc ARGS -max_len=2048)
hilstand_fuzzer(NAME profile CORPUS profile MODULES src/model src/common ARGS -max_len=8192)
hilstand_fuzzer(NAME recording CORPUS recording MODULES src/data src/common ARGS -max_len=8192)
hilstand_fuzzer(NAME battery CORPUS battery MODULES src/model src/common
                ARGS -max_len=4096 -dict=${_fuzz_dir}/toml.dict)
hilstand_fuzzer(NAME rig_file CORPUS rig SOURCES drivers/sim/rig_file.cc MODULES src/model src/common
                ARGS -max_len=4096 -dict=${_fuzz_dir}/toml.dict)
hilstand_fuzzer(NAME experiment CORPUS experiment MODULES ${_readers}
                ARGS -max_len=8192 -dict=${_fuzz_dir}/toml.dict)
hilstand_fuzzer(NAME campaign CORPUS campaign MODULES ${_readers}
                ARGS -max_len=4096 -dict=${_fuzz_dir}/toml.dict)
