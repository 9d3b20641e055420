# Executables besides build/bin/hilstand, one line (or a few) each.

# build/bin/hilstand-sim: the simulated test stand (drivers/sim).
add_executable(hilstand-sim ${CMAKE_CURRENT_SOURCE_DIR}/hilstand-sim/main.cc)
target_link_libraries(hilstand-sim PRIVATE hilstand_sim CLI11::CLI11 fmt::fmt)
hilstand_warnings(hilstand-sim)

# build/bin/hilstand-guard: the guardian hilstand run starts beside itself (drivers/guard).
add_executable(hilstand-guard ${CMAKE_CURRENT_SOURCE_DIR}/hilstand-guard/main.cc)
target_link_libraries(hilstand-guard PRIVATE hilstand_guard CLI11::CLI11)
hilstand_warnings(hilstand-guard)

# The tools that print the figures the READMEs quote: not built in the
# sanitizer trees, which build what the tests run (HILSTAND_FIGURE_TOOLS).
if(NOT HILSTAND_FIGURE_TOOLS)
  return()
endif()

# build/bin/hilstand-diagnosis-figures: the detector figures of src/diagnosis/README.md.
add_executable(hilstand-diagnosis-figures ${CMAKE_CURRENT_SOURCE_DIR}/diagnosis-figures/main.cc)
target_link_libraries(hilstand-diagnosis-figures PRIVATE hilstand_diagnosis CLI11::CLI11)
target_compile_definitions(hilstand-diagnosis-figures PRIVATE HILSTAND_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hilstand_warnings(hilstand-diagnosis-figures)

# build/bin/hilstand-fit-heldout: the held-out figures of src/fit/README.md.
add_executable(hilstand-fit-heldout ${CMAKE_CURRENT_SOURCE_DIR}/fit-heldout/main.cc)
target_link_libraries(hilstand-fit-heldout PRIVATE hilstand_fit hilstand_data hilstand_model CLI11::CLI11 fmt::fmt)
target_compile_definitions(hilstand-fit-heldout PRIVATE HILSTAND_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hilstand_warnings(hilstand-fit-heldout)

# build/bin/hilstand-bench-guardian: the guardian's kill figure (drivers/guard/README.md); not a test.
add_executable(hilstand-bench-guardian ${CMAKE_CURRENT_SOURCE_DIR}/bench-guardian/main.cc)
target_link_libraries(hilstand-bench-guardian PRIVATE hilstand_process hilstand_macnet hilstand_transport CLI11::CLI11 fmt::fmt)
target_compile_definitions(hilstand-bench-guardian PRIVATE HILSTAND_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           HILSTAND_BINARY_DIR="${PROJECT_BINARY_DIR}")
hilstand_warnings(hilstand-bench-guardian)
