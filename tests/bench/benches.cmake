hilstand_bench(hilstand-bench-prognosis SOURCES prognosis_bench.cc DEPS hilstand_prognosis)
hilstand_bench(hilstand-bench-estimation SOURCES estimation_bench.cc DEPS hilstand_estimation)
hilstand_bench(hilstand-bench-macnet SOURCES macnet_bench.cc DEPS hilstand_macnet)
hilstand_bench(hilstand-bench-sim SOURCES sim_bench.cc DEPS hilstand_macnet hilstand_process)
add_dependencies(hilstand-bench-sim hilstand-sim)
hilstand_bench(hilstand-bench-report SOURCES report_bench.cc DEPS hilstand_report hilstand_store hilstand_model hilstand_demand)
target_include_directories(hilstand-bench-report PRIVATE ${PROJECT_SOURCE_DIR}/tests)  # tests/report: its campaign fixture, tests/support
hilstand_bench(hilstand-bench-store SOURCES store_bench.cc DEPS hilstand_store)
hilstand_bench(hilstand-bench-data SOURCES data_bench.cc DEPS hilstand_data fmt::fmt)
hilstand_bench(hilstand-bench-fit SOURCES fit_bench.cc DEPS hilstand_fit hilstand_model)
hilstand_bench(hilstand-bench-store-writer SOURCES store_writer_bench.cc DEPS hilstand_store)
# Not a Google Benchmark: prints its own figures (drivers/sim/README.md, "Tests and figures").
add_executable(hilstand-bench-sim-channels sim_channels_bench.cc)
target_link_libraries(hilstand-bench-sim-channels PRIVATE hilstand_macnet hilstand_process hilstand_transport fmt::fmt)
target_compile_definitions(hilstand-bench-sim-channels PRIVATE HILSTAND_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
hilstand_warnings(hilstand-bench-sim-channels)
add_dependencies(hilstand-bench-sim-channels hilstand-sim)
# Not a Google Benchmark: the live view's latency, page load and cost to the 10 Hz loop (drivers/web/README.md).
add_executable(hilstand-bench-web web_bench.cc)
target_link_libraries(hilstand-bench-web PRIVATE hilstand_web hilstand_store fmt::fmt nlohmann_json::nlohmann_json OpenSSL::Crypto)
target_include_directories(hilstand-bench-web PRIVATE ${PROJECT_SOURCE_DIR}/tests)  # tests/web: its clients
target_compile_definitions(hilstand-bench-web PRIVATE HILSTAND_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           HILSTAND_BINARY_DIR="${PROJECT_BINARY_DIR}")
hilstand_warnings(hilstand-bench-web)
add_dependencies(hilstand-bench-web hilstand hilstand-sim)
# Not a Google Benchmark: the lab store's ingest, forward lag and catch-up after an outage (drivers/pg/README.md).
add_executable(hilstand-bench-forward forward_bench.cc)
target_link_libraries(hilstand-bench-forward PRIVATE hilstand_pg hilstand_store fmt::fmt)
target_include_directories(hilstand-bench-forward PRIVATE ${PROJECT_SOURCE_DIR}/tests)  # tests/support: the throwaway server
hilstand_warnings(hilstand-bench-forward)
# Not a Google Benchmark: `hilstand inspect` on a Maccor text export of 100 MB and 1 GB against
# pandas.read_csv on the same file, time and peak memory of each (src/data/README.md, "Speed").
add_executable(hilstand-bench-export-read export_read_bench.cc)
target_link_libraries(hilstand-bench-export-read PRIVATE fmt::fmt)
target_compile_definitions(hilstand-bench-export-read PRIVATE HILSTAND_BINARY_DIR="${PROJECT_BINARY_DIR}")
hilstand_warnings(hilstand-bench-export-read)
add_dependencies(hilstand-bench-export-read hilstand)
