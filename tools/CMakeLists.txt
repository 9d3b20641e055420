# build/bin/hilstand: the command line. Each subcommand lives in its own cmd_*.cc.
file(GLOB hilstand_cli_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/hilstand/*.cc)
add_executable(hilstand ${hilstand_cli_sources})
target_link_libraries(hilstand PRIVATE hilstand_cli_deps CLI11::CLI11)
hilstand_warnings(hilstand)

include(${CMAKE_CURRENT_SOURCE_DIR}/executables.cmake OPTIONAL)
