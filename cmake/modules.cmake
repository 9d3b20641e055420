# The libraries of hilstand, lowest layer first. Each globs its own directory.
# DEPS: what its headers include (dependents inherit them); PRIVATE: what only
# its sources include (hilstand_module in CMakeLists.txt). LAYER: a module links
# only lower layers, and a core module (src/, layers 0-5) never a driver
# (drivers/, 6-9); hilstand_check_layers() at the end refuses the configuration
# otherwise (docs/architecture.md draws the map).

# Core (src/): no sockets, no main.
hilstand_module(hilstand_common DIR src/common LAYER 0 DEPS tomlplusplus::tomlplusplus PRIVATE fmt::fmt)
# The record of a run: the rows the runner produces and the store keeps, the text of each enum value.
hilstand_module(hilstand_records DIR src/records LAYER 1 DEPS hilstand_common PRIVATE fmt::fmt nlohmann_json::nlohmann_json)
hilstand_module(hilstand_model DIR src/model LAYER 1 DEPS hilstand_common Eigen3::Eigen)
# Recorded lab data (Maccor, Arbin, Battery Data Format, NASA, hilstand files) read by column name and unit.
hilstand_module(hilstand_data DIR src/data LAYER 1 DEPS hilstand_common PRIVATE fmt::fmt)
# The lab's own Maccor procedure files (.000, XML read with expat): read, checked, described.
hilstand_module(hilstand_maccor DIR src/maccor LAYER 1 DEPS hilstand_common PRIVATE EXPAT::EXPAT fmt::fmt)
hilstand_module(hilstand_estimation DIR src/estimation LAYER 2 DEPS hilstand_model)
# Recorded data checked against the pack it is used with (units, sign, charge balance).
hilstand_module(hilstand_datacheck DIR src/datacheck LAYER 2 DEPS hilstand_data hilstand_model PRIVATE hilstand_common fmt::fmt)
hilstand_module(hilstand_demand DIR src/demand LAYER 2 DEPS hilstand_model PRIVATE fmt::fmt)
# Parameter identification (hilstand fit): the model fitted to recorded voltage with Ceres Solver.
hilstand_module(hilstand_fit DIR src/fit LAYER 2 DEPS hilstand_model PRIVATE hilstand_common Ceres::ceres fmt::fmt)
hilstand_module(hilstand_diagnosis DIR src/diagnosis LAYER 2 DEPS hilstand_model)
hilstand_module(hilstand_prognosis DIR src/prognosis LAYER 3 DEPS hilstand_model hilstand_demand hilstand_estimation hilstand_diagnosis hilstand_data Eigen3::Eigen PRIVATE Boost::headers Threads::Threads)
hilstand_module(hilstand_store DIR src/store LAYER 2 DEPS SQLite::SQLite3 hilstand_records hilstand_common Threads::Threads PRIVATE OpenSSL::Crypto fmt::fmt nlohmann_json::nlohmann_json)
hilstand_module(hilstand_experiments DIR src/experiments LAYER 3 DEPS hilstand_model hilstand_records hilstand_common hilstand_maccor PRIVATE hilstand_demand fmt::fmt nlohmann_json::nlohmann_json)
hilstand_module(hilstand_report DIR src/report LAYER 5 DEPS hilstand_store hilstand_records hilstand_demand hilstand_common nlohmann_json::nlohmann_json PRIVATE fmt::fmt hilstand_run_inputs)  # run_inputs: a recorded demand rebuilt as the run made it
include(cmake/report_assets.cmake)  # embeds uPlot and the report's script into hilstand_report
hilstand_module(hilstand_run_inputs DIR src/run_inputs LAYER 3 DEPS hilstand_records hilstand_demand hilstand_model hilstand_common PRIVATE fmt::fmt)  # a stored run's packs and demand, from its record
hilstand_module(hilstand_runner DIR src/runner LAYER 3 DEPS hilstand_common hilstand_model hilstand_records hilstand_maccor)  # no database: the campaign records its rows (campaign/store_recorder.h)
# The analysis of a run, live or offline (reprocess): the runner's LiveAnalysis role filled by the prognoser.
hilstand_module(hilstand_analysis DIR src/analysis LAYER 4 DEPS hilstand_runner hilstand_run_inputs hilstand_store hilstand_prognosis hilstand_experiments hilstand_demand hilstand_model PRIVATE hilstand_common nlohmann_json::nlohmann_json fmt::fmt)
# Orchestration: campaigns and runs in the store, stands from a StandProvider (drivers/stand implements it).
hilstand_module(hilstand_campaign DIR src/campaign LAYER 4 DEPS hilstand_runner hilstand_experiments hilstand_store PRIVATE hilstand_common fmt::fmt)

# Drivers (drivers/): byte streams, device protocols.
hilstand_module(hilstand_transport DIR drivers/transport LAYER 6 PRIVATE Boost::boost Threads::Threads hilstand_common fmt::fmt)
hilstand_module(hilstand_macnet DIR drivers/macnet LAYER 7 DEPS hilstand_transport hilstand_model nlohmann_json::nlohmann_json PRIVATE hilstand_common fmt::fmt)
hilstand_module(hilstand_relay DIR drivers/relay LAYER 7 DEPS hilstand_transport hilstand_common PRIVATE fmt::fmt)
# A programmable electronic load (SCPI, constant-resistance mode): the second parasitic-load device.
hilstand_module(hilstand_eload DIR drivers/eload LAYER 7 DEPS hilstand_transport hilstand_common PRIVATE fmt::fmt)
hilstand_module(hilstand_process DIR drivers/process LAYER 6 DEPS hilstand_common PRIVATE fmt::fmt Threads::Threads)
# The guardian of a run (hilstand-guard) and the controller's side of it: relays opened when the controller dies.
hilstand_module(hilstand_guard DIR drivers/guard LAYER 8 DEPS hilstand_common PRIVATE hilstand_relay hilstand_eload hilstand_macnet hilstand_transport fmt::fmt)
hilstand_module(hilstand_sim DIR drivers/sim LAYER 8 DEPS hilstand_model hilstand_macnet hilstand_relay hilstand_eload hilstand_maccor PRIVATE hilstand_transport Boost::boost Threads::Threads fmt::fmt)  # server.cc: Asio
hilstand_module(hilstand_stand DIR drivers/stand LAYER 9 DEPS hilstand_campaign hilstand_runner hilstand_macnet hilstand_relay hilstand_eload hilstand_experiments PRIVATE hilstand_guard hilstand_sim hilstand_process hilstand_demand)

# The lab store on PostgreSQL (libpq): its schema, the read path, the forwarder from a stand's SQLite journal.
hilstand_module(hilstand_pg DIR drivers/pg LAYER 6 DEPS hilstand_store PostgreSQL::PostgreSQL PRIVATE hilstand_common fmt::fmt)

# The live view (hilstand run --serve, hilstand serve): an HTTP server (Boost.Beast) over a read-only
# connection to the results database, the report's flight-plan demand, uPlot from the report's assets.
hilstand_module(hilstand_web DIR drivers/web LAYER 7 DEPS hilstand_store PRIVATE hilstand_report hilstand_demand Boost::boost
                Threads::Threads OpenSSL::Crypto fmt::fmt nlohmann_json::nlohmann_json)
include(cmake/web_assets.cmake)

# Everything the hilstand command line links; add a module here when a subcommand uses it.
add_library(hilstand_cli_deps INTERFACE)
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_campaign hilstand_stand)  # hilstand run
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_macnet)  # hilstand probe
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_store hilstand_experiments hilstand_model hilstand_estimation hilstand_report hilstand_demand)
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_data)  # estimate, prognose, simulate --profile
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_datacheck)  # the data checked against the battery
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_prognosis)  # hilstand prognose
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_analysis)  # hilstand reprocess
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_fit)  # hilstand fit
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_web)  # hilstand run --serve, hilstand serve
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_maccor)  # hilstand validate PROC.000
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_guard)  # hilstand runs: the guardians' records
target_link_libraries(hilstand_cli_deps INTERFACE hilstand_pg)  # --db postgresql://, hilstand sync

hilstand_check_layers()
