cmake_minimum_required(VERSION 3.25)
project(hilstand VERSION 0.1.0 LANGUAGES CXX)

# hilstand: hardware-in-the-loop test-stand controller for battery experiments.
# Layout: src/ is the core library (no sockets, no main), drivers/ the device
# layer, tools/ the executables, tests/ the GoogleTest suites and benchmarks.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(HILSTAND_WERROR "Treat warnings as errors (on in CI)" OFF)
option(HILSTAND_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
include(cmake/sanitizers.cmake)  # HILSTAND_SANITIZE, HILSTAND_BENCHMARKS, HILSTAND_FUZZ_TARGETS

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(fmt REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL 3 REQUIRED COMPONENTS Crypto)  # SHA-256 of stored experiment files
find_package(PostgreSQL REQUIRED)  # libpq: the lab store (drivers/pg)
find_package(EXPAT REQUIRED)  # Maccor procedure files are XML (src/maccor)
find_package(Ceres REQUIRED)  # hilstand fit: Levenberg-Marquardt with automatic derivatives (src/fit)

function(hilstand_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
  if(HILSTAND_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# One static library per module directory, so that a module and its tests build
# without the rest of the tree.
#   hilstand_module(NAME DIR dir LAYER n [DEPS targets...] [PRIVATE targets...])
# The build enforces the layers: a module's headers are found only through its
# own include root, build/modules/<name>/<dir> (a link to the source
# directory), which only the modules that link it inherit. DEPS are the
# modules and libraries its headers include, passed on to whoever links it;
# PRIVATE are those only its sources include, linked but not passed on. A
# module or test that includes a header of one it does not link itself fails
# to compile, even when something it links uses that module inside. LAYER is
# the module's layer: it links only lower ones (cmake/layers.cmake checks it).
include(cmake/layers.cmake)
function(hilstand_module name)
  cmake_parse_arguments(ARG "" "DIR;LAYER" "DEPS;PRIVATE" ${ARGN})
  hilstand_declare_layer(${name} LAYER "${ARG_LAYER}" DIR ${ARG_DIR} LINKS ${ARG_DEPS} ${ARG_PRIVATE})
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${ARG_DIR}/*.cc)
  get_filename_component(leaf ${ARG_DIR} NAME)
  set(root ${CMAKE_CURRENT_BINARY_DIR}/modules/${name})
  file(MAKE_DIRECTORY ${root})
  file(CREATE_LINK ${CMAKE_CURRENT_SOURCE_DIR}/${ARG_DIR} ${root}/${leaf} SYMBOLIC)
  set(dirs ${root})
  if(name STREQUAL "hilstand_common")
    list(APPEND dirs ${CMAKE_CURRENT_BINARY_DIR}/generated)  # common/version.h
  endif()
  if(NOT sources)  # headers only (or not written yet)
    add_library(${name} INTERFACE)
    target_include_directories(${name} INTERFACE ${dirs})
    target_link_libraries(${name} INTERFACE ${ARG_DEPS} ${ARG_PRIVATE})
    return()
  endif()
  add_library(${name} STATIC ${sources})
  target_include_directories(${name} PUBLIC ${dirs})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE})
  hilstand_warnings(${name})
endfunction()

configure_file(src/common/version.h.in ${CMAKE_CURRENT_BINARY_DIR}/generated/common/version.h @ONLY)

include(cmake/modules.cmake)

enable_testing()
include(GoogleTest)
add_subdirectory(tests)
add_subdirectory(tools)
