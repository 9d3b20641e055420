#include "campaign/campaign.h"

#include <fmt/format.h>

#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>

#include "common/error.h"
#include "common/input_file.h"
#include "common/version.h"
#include "runner/orchestrator.h"
#include "campaign/store_recorder.h"

namespace hilstand {
namespace {

std::string host_name() {
  std::array<char, 256> name{};
  if (gethostname(name.data(), name.size() - 1) != 0) return {};
  return std::string(name.data());
}

// Every file the run read, as read when the plan was validated: the
// experiment, the files it names, the campaign. A rig named by the campaign
// (which replaces the experiment's stand) is read here, where it is not yet.
std::vector<InputFile> run_inputs(const experiments::Experiment& e, const experiments::Campaign& campaign) {
  std::vector<InputFile> inputs;
  add_input(inputs, {InputRole::kExperiment, e.path, e.text});
  for (const InputFile& f : e.inputs) add_input(inputs, f);
  if (e.stand.kind == experiments::StandSpec::Kind::kSimulatedRig && !e.stand.rig_path.empty() &&
      find_input(inputs, InputRole::kRig, e.stand.rig_path) == nullptr) {
    try {
      add_input(inputs, {InputRole::kRig, e.stand.rig_path, read_file_bytes(e.stand.rig_path)});
    } catch (const InputError&) {
      // The stand does not open either; the run's row says why.
    }
  }
  if (!campaign.single_experiment) add_input(inputs, {InputRole::kCampaign, campaign.path, campaign.text});
  return inputs;
}

RunHeader run_header(const experiments::Experiment& e, const experiments::Campaign& campaign,
                            const std::string& stand_identity, std::optional<std::int64_t> campaign_id,
                            std::int64_t position) {
  RunHeader h;
  h.experiment_name = e.name;
  h.experiment_path = e.path;
  h.experiment_text = e.text;
  h.hilstand_version = kVersion;
  h.stand_identity = stand_identity;
  h.started_at = std::chrono::system_clock::now();
  h.campaign_id = campaign_id;
  h.campaign_position = position;
  const records::RunRecord record = experiments::run_record(e);
  h.settings_json = records::to_json(record);
  h.profile_end_s = record.profile_end_s;
  h.prediction_interval_s = record.prognoser.prediction_interval_s;
  h.seed = static_cast<std::int64_t>(e.seed);
  h.stand_host = host_name();
  h.channel = e.stand.channel;
  h.inputs = run_inputs(e, campaign);
  return h;
}

// The stand a run was meant for, as the experiment names it: the identity of
// a run whose stand did not open.
std::string named_stand(const experiments::Experiment& e) {
  return e.stand.kind == experiments::StandSpec::Kind::kSimulatedRig ? e.stand.rig_path : e.stand.cycler_uri;
}

// An experiment that cannot even reach its stand still gets a run row saying why.
RunResult failed_before_start(EndKind kind, const std::string& why) {
  RunResult r;
  r.state = RunState::kFailed;
  r.outcome = RunOutcome::kFailed;
  r.end_kind = kind;
  r.reason = why;
  r.data_complete = true;
  return r;
}

}  // namespace

std::string lateness_summary(std::vector<double> lateness_ms) {
  if (lateness_ms.empty()) return "no real-time ticks";
  std::sort(lateness_ms.begin(), lateness_ms.end());
  auto quantile = [&](double q) {
    return lateness_ms[static_cast<std::size_t>(q * static_cast<double>(lateness_ms.size() - 1) + 0.5)];
  };
  return fmt::format("tick lateness over {} ticks: median {:.3f} ms, 99th percentile {:.3f} ms, worst {:.3f} ms",
                     lateness_ms.size(), quantile(0.5), quantile(0.99), lateness_ms.back());
}

store::StoreOptions run_store_options() {
  // Samples lost on SIGKILL are those buffered since the last commit. A batch
  // commits when a row arrives batch_interval_s after the batch's first one,
  // so just before a commit ends the buffer holds up to
  //   batch_interval_s + one tick (0.1 s, the row that triggers it) + the
  //   commit's own time (an fsync under synchronous=FULL: tens of ms, a few
  //   hundred on a loaded machine).
  // For that to stay under the promised 1 s with room for a slow commit,
  // batch_interval_s = 0.5 s: 0.5 + 0.1 leaves 0.4 s for the commit. (At
  // 1.0 s the worst case was 1.0 + 0.1 + the commit: up to 1.5 s was seen.)
  store::StoreOptions o;
  o.batch_interval_s = 0.5;
  return o;
}

RunPlan make_run_plan(const experiments::Experiment& e, int max_reconnects) {
  RunPlan plan;
  plan.profile = e.profile;
  plan.procedure = e.procedure;
  plan.waveform = e.replay_mode == experiments::ReplayMode::kWaveform;
  if (e.cycler_procedure) {
    CyclerProcedure p;
    p.file = e.cycler_procedure;
    const InputFile* text = find_input(e.inputs, InputRole::kProfile, e.cycler_procedure_path);
    p.delivery = {std::filesystem::path(e.cycler_procedure_path).stem().string(), text ? text->content : std::string()};
    p.expected_s = e.cycler_procedure_expected_s;
    // A battery far from its model takes longer; the cycler's own ends still end the test.
    p.bound_s = std::max(2 * p.expected_s, p.expected_s + 600);
    p.shadow.capacity_ah = experiments::procedure_capacity_ah(e);
    plan.cycler_procedure = std::move(p);
  }
  for (const auto& p : e.parasitic) plan.parasitic.push_back({p.at_s, p.resistance_ohm, p.until_s});
  plan.limits = e.safety;
  plan.packs = e.battery.packs.size();
  plan.max_reconnects = max_reconnects;
  return plan;
}

namespace {

// Where a campaign's records go: the single-run store (one after another) or
// the one writer of runs in parallel.
struct RunSink {
  std::function<std::int64_t(const CampaignHeader&)> campaign;
  std::function<std::int64_t(const RunHeader&)> begin;
  std::function<void(std::int64_t, const EventRow&)> event;
  // The run's end, with the cycler's serial when the stand was prepared (empty otherwise).
  std::function<void(std::int64_t, const RunResult&)> end;
};

std::optional<std::int64_t> begin_campaign(const experiments::Campaign& campaign, RunSink& sink) {
  if (campaign.single_experiment) return std::nullopt;
  CampaignHeader header;
  header.name = campaign.name;
  header.file_path = campaign.path;
  header.file_text = campaign.text;
  header.created_at = std::chrono::system_clock::now();
  header.notes = campaign.description;
  return sink.campaign(header);
}

// A stand that does not open still gets a run row saying why.
CampaignRun unavailable(const experiments::Experiment& e, const experiments::Campaign& campaign,
                        const std::exception& ex, RunSink& sink, std::optional<std::int64_t> campaign_id,
                        std::size_t position) {
  CampaignRun run;
  run.name = e.name;
  run.channel = e.stand.channel;
  run.run_id = sink.begin(run_header(e, campaign, named_stand(e), campaign_id, static_cast<std::int64_t>(position)));
  run.result = failed_before_start(EndKind::kStandUnavailable, fmt::format("stand not available: {}", ex.what()));
  sink.end(run.run_id, run.result);
  return run;
}

// After the runner (or a failure before it): the stand's post-mortem, the
// lateness and link counters, the run's end in the store, the stand closed.
void finish_run(CampaignRun& run, const experiments::Experiment& e, OpenStand& stand, RunSink& sink,
                std::chrono::steady_clock::time_point started, const std::function<void(const std::string&)>& log) {
  if (run.result.outcome != RunOutcome::kCompleted) {
    // The link errors are the symptom; the stand may know the cause.
    if (const auto cause = stand.post_mortem()) run.result.reason += "; " + *cause;
  }
  run.duration_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  if (!run.result.tick_lateness_ms.empty()) {
    const std::string lateness = lateness_summary(run.result.tick_lateness_ms);
    log(fmt::format("{}: {}", e.name, lateness));
    try {
      sink.event(run.run_id, {static_cast<double>(run.result.ticks) * 0.1, EventKind::kInfo, lateness});
    } catch (const std::exception&) {
      // The end of the run below reports a store that no longer writes.
    }
  }
  const StandLinkCounters counters = stand.counters();
  if (run.result.throttle_rejections > 0 || counters.stale_replies_dropped > 0 ||
      counters.foreign_id_replies_accepted > 0) {
    log(fmt::format("{}: {} throttle rejection(s), {} stale repl(ies) dropped, {} repl(ies) with a foreign id "
                    "accepted",
                    e.name, run.result.throttle_rejections, counters.stale_replies_dropped,
                    counters.foreign_id_replies_accepted));
  }
  try {
    sink.end(run.run_id, run.result);
  } catch (const std::exception& ex) {
    // The run stays open in the file (the next open marks it interrupted), or
    // it lost rows: either way its outcome is not reported as complete.
    run.result.data_complete = false;
    if (run.result.outcome == RunOutcome::kCompleted) run.result.outcome = RunOutcome::kFailed;
    run.result.reason += fmt::format("; the store could not record the end of the run: {}", ex.what());
  }
  stand.close();
  log(fmt::format("run {} ({}): {}: {}", run.run_id, e.name, to_string(run.result.outcome), run.result.reason));
}

bool left_unsafe(const std::vector<CampaignRun>& runs) {
  return std::any_of(runs.begin(), runs.end(),
                     [](const CampaignRun& r) { return r.result.outcome == RunOutcome::kUnsafeStop; });
}

std::string run_intro(const CampaignRun& run, const experiments::Experiment& e, const OpenStand& stand) {
  return fmt::format("run {} ({}): {} on {}", run.run_id, e.name, e.variation.empty() ? e.description : e.variation,
                     stand.identity());
}

}  // namespace

CampaignResult run_campaign(const experiments::Campaign& campaign, store::ResultsStore& store,
                            StandProvider& stands, const CampaignOptions& options,
                            const std::atomic<bool>& stop_requested) {
  auto log = [&](const std::string& line) {
    if (options.log) options.log(line);
  };
  RunSink sink;
  sink.campaign = [&](const CampaignHeader& h) { return store.create_campaign(h); };
  sink.begin = [&](const RunHeader& h) { return store.begin_run(h); };
  sink.event = [&](std::int64_t id, const EventRow& ev) { store.add_event(id, ev); };
  sink.end = [&](std::int64_t id, const RunResult& r) {
    store.end_run(id, r.outcome, r.reason, std::chrono::system_clock::now(), r.cycler_serial, r.end_kind);
  };
  CampaignResult result;
  const std::optional<std::int64_t> campaign_id = begin_campaign(campaign, sink);
  if (campaign_id) result.campaign_id = *campaign_id;
  for (std::size_t i = 0; i < campaign.experiments.size(); ++i) {
    const experiments::Experiment& e = campaign.experiments[i];
    if (stop_requested.load()) {
      result.stopped = true;
      log(fmt::format("stopped: {} not run", e.name));
      continue;
    }
    if (left_unsafe(result.runs)) {
      // A stand left unsafe is not energised again until someone has looked at it.
      result.stopped = true;
      log(fmt::format("{} not run: an earlier run's stop could not make the stand safe", e.name));
      continue;
    }
    std::unique_ptr<OpenStand> stand;
    try {
      stand = stands.open(e);
    } catch (const std::exception& ex) {
      result.runs.push_back(unavailable(e, campaign, ex, sink, campaign_id, i));
      log(fmt::format("{}: failed: {}", e.name, result.runs.back().result.reason));
      continue;
    }
    CampaignRun run;
    run.name = e.name;
    run.channel = e.stand.channel;
    run.run_id = store.begin_run(run_header(e, campaign, stand->identity(), campaign_id, static_cast<std::int64_t>(i)));
    stand->run_begun(run.run_id);
    log(run_intro(run, e, *stand));

    const auto started = std::chrono::steady_clock::now();
    StoreRecorder recorder(store, run.run_id);
    std::atomic<bool> run_stop{false};  // this run alone (CampaignOptions::started)
    // The run row exists: from here on, whatever fails ends this run as
    // `failed` with the reason, never a row left open for the next start.
    try {
      if (const auto not_ready = stand->connect()) {
        run.result = failed_before_start(EndKind::kStandUnavailable, *not_ready);
      } else {
        stand->on_note([&](const std::string& note) {
          recorder.event({0, EventKind::kInfo, note});
          log(fmt::format("{}: {}", e.name, note));
        });
        Cycler& cycler = stand->cycler();
        ParasiticLoad& load = stand->load();
        Pacer& pacer = stand->pacer();
        std::unique_ptr<LiveAnalysis> analysis = options.make_analysis(e, stand->real_time());
        Runner runner(cycler, load, *analysis, recorder, pacer, stop_requested);
        runner.stop_also_on(run_stop);
        if (options.started) options.started(run.run_id, [&run_stop] { run_stop.store(true); });
        if (options.progress) runner.on_progress([&](const Progress& p) { options.progress(e, p); });
        run.result = runner.run(make_run_plan(e, options.max_reconnects));
        run.predictions_skipped = analysis->predictions_skipped();
      }
    } catch (const std::exception& ex) {
      // Before the runner started (the analysis failing to build) nothing was
      // energised; after, the runner has already stopped the stand safely.
      run.result = failed_before_start(EndKind::kError, fmt::format("{} could not run: {}", e.name, ex.what()));
    }
    finish_run(run, e, *stand, sink, started, log);
    if (options.ended) options.ended(e, run);
    result.runs.push_back(std::move(run));
    if (stop_requested.load()) result.stopped = true;
  }
  return result;
}

namespace {

// One experiment of a parallel campaign from its start to its end.
struct ParallelRun {
  std::size_t position = 0;
  experiments::Experiment experiment;  // with the channel it runs on
  CampaignRun run;
  std::unique_ptr<OpenStand> stand;
  std::unique_ptr<SharedStoreRecorder> recorder;
  std::unique_ptr<LiveAnalysis> analysis;
  std::chrono::steady_clock::time_point started;
};

}  // namespace

CampaignResult run_campaign_parallel(const experiments::Campaign& campaign, store::StoreWriter& writer,
                                     ParallelStandProvider& stands, const CampaignOptions& options,
                                     const std::atomic<bool>& stop_requested) {
  auto log = [&](const std::string& line) {
    if (options.log) options.log(line);
  };
  RunSink sink;
  sink.campaign = [&](const CampaignHeader& h) { return writer.create_campaign(h); };
  sink.begin = [&](const RunHeader& h) { return writer.begin_run(h); };
  sink.event = [&](std::int64_t id, const EventRow& ev) { writer.add_event(id, ev); };
  sink.end = [&](std::int64_t id, const RunResult& r) {
    writer.end_run(id, r.outcome, r.reason, std::chrono::system_clock::now(), r.cycler_serial, r.end_kind);
  };
  CampaignResult result;
  const std::optional<std::int64_t> campaign_id = begin_campaign(campaign, sink);
  if (campaign_id) result.campaign_id = *campaign_id;

  Orchestrator orchestrator(stands.pacer(), stop_requested);
  std::vector<std::unique_ptr<ParallelRun>> runs;  // started, in the order started
  std::size_t next = 0;                            // the next experiment to start
  bool refused = false;                            // a stand was left unsafe: start nothing more

  // Starts experiment `next` (on `channel` when given); false when it ended
  // before running (its stand did not open or connect), so the channel is
  // still free.
  std::function<bool(std::optional<int>)> start_next;
  auto end_of = [&](ParallelRun& pr, std::optional<int> channel) {
    if (pr.analysis) pr.run.predictions_skipped = pr.analysis->predictions_skipped();
    finish_run(pr.run, pr.experiment, *pr.stand, sink, pr.started, log);
    if (options.ended) options.ended(pr.experiment, pr.run);
    if (pr.run.result.outcome == RunOutcome::kUnsafeStop) refused = true;
    result.runs.push_back(pr.run);
    pr.analysis.reset();
    pr.stand.reset();
    // The channel is free: the next experiment waiting for one takes it.
    if (channel) {
      while (next < campaign.experiments.size() && !start_next(channel)) {
      }
    }
  };
  start_next = [&](std::optional<int> channel) -> bool {
    const std::size_t i = next++;
    const experiments::Experiment& planned = campaign.experiments[i];
    if (stop_requested.load() || refused) {
      result.stopped = true;
      log(refused ? fmt::format("{} not run: an earlier run's stop could not make its stand safe", planned.name)
                  : fmt::format("stopped: {} not run", planned.name));
      return false;
    }
    auto pr = std::make_unique<ParallelRun>();
    pr->position = i;
    pr->experiment = planned;
    if (channel) pr->experiment.stand.channel = *channel;
    const experiments::Experiment& e = pr->experiment;
    pr->run.name = e.name;
    pr->run.channel = e.stand.channel;
    try {
      pr->stand = stands.open(e);
    } catch (const std::exception& ex) {
      result.runs.push_back(unavailable(e, campaign, ex, sink, campaign_id, i));
      log(fmt::format("{}: failed: {}", e.name, result.runs.back().result.reason));
      return false;
    }
    pr->run.run_id = writer.begin_run(run_header(e, campaign, pr->stand->identity(), campaign_id, static_cast<std::int64_t>(i)));
    pr->stand->run_begun(pr->run.run_id);
    log(run_intro(pr->run, e, *pr->stand));
    pr->started = std::chrono::steady_clock::now();
    pr->recorder = std::make_unique<SharedStoreRecorder>(writer, pr->run.run_id, SharedStoreRecorder::Events::kPosted);
    ParallelRun& ref = *pr;
    runs.push_back(std::move(pr));
    try {
      if (const auto not_ready = ref.stand->connect()) {
        ref.run.result = failed_before_start(EndKind::kStandUnavailable, *not_ready);
        end_of(ref, std::nullopt);
        return false;
      }
      ref.stand->on_note([&ref, &log](const std::string& note) {
        ref.recorder->event({0, EventKind::kInfo, note});
        log(fmt::format("{}: {}", ref.experiment.name, note));
      });
      ref.analysis = options.make_analysis(e, ref.stand->real_time());
      OrchestratedRun o;
      o.name = e.name;
      o.cycler = &ref.stand->cycler();
      o.load = &ref.stand->load();
      o.analysis = ref.analysis.get();
      o.recorder = ref.recorder.get();
      o.plan = make_run_plan(e, options.max_reconnects);
      if (options.progress) o.progress = [&ref, &options](const Progress& p) { options.progress(ref.experiment, p); };
      o.on_end = [&ref, &end_of, channel](const RunResult& r) {
        ref.run.result = r;
        end_of(ref, channel);
      };
      const std::size_t index = orchestrator.add(std::move(o));
      if (options.started) options.started(ref.run.run_id, [&orchestrator, index] { orchestrator.stop(index); });
    } catch (const std::exception& ex) {
      // Nothing was energised: the runner had not started.
      ref.run.result = failed_before_start(EndKind::kError, fmt::format("{} could not run: {}", e.name, ex.what()));
      end_of(ref, std::nullopt);
      return false;
    }
    return true;
  };

  if (campaign.channels.empty()) {
    while (next < campaign.experiments.size()) start_next(std::nullopt);
  } else {
    for (int channel : campaign.channels) {
      while (next < campaign.experiments.size() && !start_next(channel)) {
      }
    }
  }
  orchestrator.run();
  std::stable_sort(result.runs.begin(), result.runs.end(),
                   [](const CampaignRun& a, const CampaignRun& b) { return a.run_id < b.run_id; });
  if (stop_requested.load()) result.stopped = true;
  result.orchestrator = orchestrator.stats();
  return result;
}

}  // namespace hilstand
