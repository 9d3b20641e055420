# SKIP_UNDER_TSAN: the suite's code runs on one thread (parsers, models, estimators, the fit),
# so the ThreadSanitizer build does not build it; the Release and ASan + UBSan builds run it.
hilstand_test_suite(common_tests DIR common SKIP_UNDER_TSAN DEPS hilstand_common)
hilstand_test_suite(model_tests DIR model SKIP_UNDER_TSAN DEPS hilstand_model)
hilstand_test_suite(data_tests DIR data DEPS hilstand_data hilstand_store)  # tests/data/samples: one small file per format
hilstand_test_suite(runner_tests DIR runner DEPS hilstand_runner hilstand_model)
hilstand_test_suite(campaign_tests DIR campaign DEPS hilstand_campaign hilstand_store)  # fake stands, a real SQLite file
hilstand_test_suite(transport_tests DIR transport DEPS hilstand_transport hilstand_common)
hilstand_test_suite(maccor_tests DIR maccor SKIP_UNDER_TSAN DEPS hilstand_maccor fmt::fmt)
hilstand_test_suite(macnet_tests DIR macnet DEPS hilstand_macnet hilstand_stand)  # macnet_stand_test: the cycler role on MacNet
hilstand_test_suite(relay_tests DIR relay DEPS hilstand_relay)
hilstand_test_suite(guard_tests DIR guard DEPS hilstand_guard hilstand_relay hilstand_transport)  # build/bin/hilstand-guard against a board on loopback
add_dependencies(guard_tests hilstand-guard)
hilstand_test_suite(eload_tests DIR eload DEPS hilstand_eload hilstand_sim hilstand_stand hilstand_transport)  # the driver against SimServer's SCPI load on loopback, and a scripted load on a pseudo-terminal
hilstand_test_suite(sim_tests DIR sim DEPS hilstand_sim hilstand_process hilstand_macnet hilstand_relay hilstand_transport)  # server_test: SimServer in-process
add_dependencies(sim_tests hilstand-sim)  # the tests start build/bin/hilstand-sim
hilstand_test_suite(store_tests DIR store DEPS hilstand_store)
hilstand_test_suite(experiments_tests DIR experiments SKIP_UNDER_TSAN DEPS hilstand_experiments)
hilstand_test_suite(datacheck_tests DIR datacheck SKIP_UNDER_TSAN DEPS hilstand_datacheck hilstand_data hilstand_model hilstand_common)
hilstand_test_suite(estimation_tests DIR estimation SKIP_UNDER_TSAN DEPS hilstand_estimation)
# SLOW (ctest label `slow`, Release only in tools/test --all): the prognoser over whole simulated runs and
# 17 500 Monte Carlo trajectories, minutes under the sanitizers; the rest of the suite drives the same code.
hilstand_test_suite(prognosis_tests DIR prognosis DEPS hilstand_prognosis
                    SLOW MustShow.* CompletionProbability.IsStableToAboutOnePercentAcrossSeeds)
hilstand_test_suite(demand_tests DIR demand SKIP_UNDER_TSAN DEPS hilstand_demand)
hilstand_test_suite(diagnosis_tests DIR diagnosis SKIP_UNDER_TSAN DEPS hilstand_diagnosis hilstand_demand)
if(HILSTAND_FUZZ_TARGETS OR HILSTAND_FUZZ)
  include(${CMAKE_CURRENT_SOURCE_DIR}/fuzz/fuzz.cmake)
endif()
# SLOW: a whole campaign, then headless Chromium, which is not instrumented anyway.
hilstand_test_suite(report_tests DIR report DEPS hilstand_report hilstand_store hilstand_model hilstand_demand
                    SLOW BrowserTest.*)
add_dependencies(report_tests hilstand hilstand-sim)  # browser_test reports a real `hilstand run` campaign
hilstand_test_suite(cli_tests DIR cli DEPS hilstand_data)  # query_test reads an export back with src/data
add_dependencies(cli_tests hilstand hilstand-sim)  # the tests run build/bin/hilstand, and its runs start hilstand-sim
hilstand_test_suite(analysis_tests DIR analysis DEPS hilstand_analysis hilstand_store)
add_dependencies(analysis_tests hilstand hilstand-sim)  # the tests run build/bin/hilstand run and reprocess
# SLOW: the paper campaign twice at once (8 whole runs) within a 300 s bound, the shipped
# parallel campaign against the same one by one, and the
# characterization campaign (3.5 h of rig time), its fits and 8 flights; the reliability
# tests drive the same processes under the sanitizers.
hilstand_test_suite(e2e_tests DIR e2e DEPS hilstand_store hilstand_process hilstand_macnet hilstand_transport
                    hilstand_model hilstand_experiments hilstand_maccor
                    SLOW PaperCampaign.* Characterization.* ParallelCampaign.* MaccorProcedure.TheShippedProcedure*
                         MaccorProcedure.TheParasiticLoad*)
add_dependencies(e2e_tests hilstand hilstand-sim hilstand-guard)  # the tests run build/bin/hilstand (which starts hilstand-guard) and build/bin/hilstand-sim
# SLOW: the full-parameter fits of the NASA cell (held out by pieces) and of simulated discharges; the
# sandwich sigma's coverage over 2 x 50 seeded fits (a 10-seed variant runs in every build).
# Not under TSan: Ceres runs on one thread (src/fit sets num_threads = 1); the `hilstand run`
# processes its command-line tests record data with are the ones e2e and cli check under TSan.
hilstand_test_suite(fit_tests DIR fit SKIP_UNDER_TSAN DEPS hilstand_fit hilstand_model hilstand_common hilstand_data hilstand_store
                    SLOW Generalization.* FitCli.RecoversEachPacksQmaxAndRsFromAStoredRun
                    Uncertainty.TheSandwichSigmaCoversTheTruthInFiftySeededFitsWithCorrelatedNoise)
if(TARGET fit_tests)  # not built under TSan
  add_dependencies(fit_tests hilstand hilstand-sim)  # cli_fit_test runs build/bin/hilstand fit and hilstand run
endif()
# The live view (drivers/web): its server over loopback sockets on a real SQLite file, and (SLOW: a real-time
# run and headless Chromium, not instrumented) the page against `hilstand run --serve`.
hilstand_test_suite(web_tests DIR web DEPS hilstand_web hilstand_store hilstand_process nlohmann_json::nlohmann_json fmt::fmt
                    OpenSSL::Crypto SLOW LiveBrowser.*)
add_dependencies(web_tests hilstand hilstand-sim)  # the browser and command-line tests run build/bin/hilstand
# The lab store on PostgreSQL: each test binary starts throwaway servers of its own (tests/support/pg_server.h).
# SLOW: a minute of a real-time run while the server crashes and comes back; the paper campaign
# read from both engines (each test process runs the campaign first). The reads on PostgreSQL run
# under the sanitizers in forwarder_test, the forwarder in every configuration.
hilstand_test_suite(pg_tests DIR pg DEPS hilstand_pg hilstand_store hilstand_common fmt::fmt
                    SLOW RunIntoLabStore.AServerCrashDuringARealTimeRunLosesNothing PgRead.*)
add_dependencies(pg_tests hilstand hilstand-sim)  # run_into_lab_store_test runs build/bin/hilstand run and sync
# hilstand against a MacNet server written in Python from Maccor's description, not from our codec
# (tests/interop/macnet_server.py, standard library only): pretty-printed replies, a fixed id, idle
# connections closed; `hilstand probe` and a short real-time run. Skipped, saying so, without python3.
hilstand_test_suite(interop_tests DIR interop DEPS hilstand_store hilstand_process hilstand_macnet hilstand_transport
                    hilstand_model fmt::fmt LABELS interop)
add_dependencies(interop_tests hilstand)  # the tests run build/bin/hilstand probe and run
