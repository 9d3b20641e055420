# The libraries of hilstand, in dependency order. Each globs its own directory.

# Core (src/): no sockets, no main.
hilstand_module(hilstand_common DIR src/common DEPS fmt::fmt tomlplusplus::tomlplusplus)
hilstand_module(hilstand_model DIR src/model DEPS hilstand_common Eigen3::Eigen)
hilstand_module(hilstand_runner DIR src/runner DEPS hilstand_common)

# Everything the hilstand command line links; add a module here when a subcommand uses it.
add_library(hilstand_cli_deps INTERFACE)
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_model)
