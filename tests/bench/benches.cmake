hilstand_bench(hilstand-bench-prognosis SOURCES prognosis_bench.cc DEPS hilstand_prognosis)
hilstand_bench(hilstand-bench-estimation SOURCES estimation_bench.cc DEPS hilstand_estimation)
hilstand_bench(hilstand-bench-macnet SOURCES macnet_bench.cc DEPS hilstand_macnet)
hilstand_bench(hilstand-bench-report SOURCES report_bench.cc DEPS hilstand_report hilstand_store hilstand_model hilstand_demand)
