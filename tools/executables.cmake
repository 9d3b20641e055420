# Executables besides build/bin/hilstand, one line (or a few) each.

# build/bin/hilstand-sim: the simulated test stand (drivers/sim).
add_executable(hilstand-sim ${CMAKE_CURRENT_SOURCE_DIR}/hilstand-sim/main.cc)
target_link_libraries(hilstand-sim PRIVATE hilstand_sim CLI11::CLI11 fmt::fmt)
hilstand_warnings(hilstand-sim)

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
