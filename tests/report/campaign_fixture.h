#pragma once
// A results database written through the store's own API (ResultsStore, a
// real SQLite file) from simulated runs, for the report's tests and benchmark
// until the runner fills one. The physics is real: two edge540 packs in series
// (BatteryString, Eqs. 1-4) along the paper's sample flight plan's median power
// demand (i = P / V), with a parasitic resistance switched in at 200 s. The
// estimates, predictions and parasitic estimates are NOT a UKF or predictor:
// they are the true values plus a deterministic error that shrinks over time,
// shaped like the real ones so every chart and metric has data. Do not read
// prognostic quality into them.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "demand/flight_plan.h"
#include "records/run_record.h"
#include "demand/power_demand.h"
#include "model/battery_file.h"
#include "model/battery_string.h"
#include "store/results_store.h"
#include "support/run_header.h"

namespace hilstand::report::testing {

inline constexpr double kNoResistor = std::numeric_limits<double>::infinity();

struct FixtureOptions {
  std::vector<double> rp_ohm = {kNoResistor, 10, 5, 1};  // one run each; kNoResistor: nominal
  double duration_s = 810;         // cut short at the plan's end
  double rp_at_s = 200;
  double prediction_interval_s = 30;
  double cutoff_v = 17.0;          // per pack, as the paper
  double soc0 = 1.0;
};

struct FixtureCampaign {
  std::int64_t campaign_id = 0;
  std::vector<std::int64_t> run_ids;
  std::vector<std::size_t> sample_counts;
  std::vector<double> cutoff_time_s;  // NaN when the run completed
  std::string flight_plan_path;
};


// A load that comes and goes: one run of 100 s whose live analysis saw a
// parasitic load from 20 to 40 s (episode 1, R_p median rising from 5.2 to
// 5.4 ohm) and from 60 to 70 s (episode 2, 10 ohm), and nothing between.
inline std::int64_t write_two_load_run(const std::string& db_path) {
  store::ResultsStore db(db_path);
  const RunHeader h = hilstand::testing::test_run_header("two-loads");
  const std::int64_t id = db.begin_run(h);
  for (int k = 0; k <= 1000; ++k) {
    const double t = 0.1 * k;
    SampleRow row;
    row.time_s = t;
    row.string_voltage_v = row.pack_voltage_v[0] + row.pack_voltage_v[1];
    db.add_sample(id, row);
    const bool first = t >= 20 && t <= 40, second = t >= 60 && t <= 70;
    if (!first && !second) continue;
    ParasiticRow q{t, first ? 8.0 : 4.0, first ? 5.0 : 10.0, first ? 5.0 + 1e-3 * k : 10.0};
    q.episode = first ? 1 : 2;
    db.add_parasitic(id, q);
  }
  db.end_run(id, RunOutcome::kCompleted, "profile done", h.started_at + std::chrono::seconds(100));
  return id;
}

inline FixtureCampaign write_fixture_campaign(const std::string& db_path, const std::string& source_dir,
                                              const FixtureOptions& o = {}) {
  const std::string battery_path = source_dir + "/profiles/batteries/edge540-pack.toml";
  const std::string plan_path = source_dir + "/profiles/flightplans/edge540-sample.toml";
  const BatteryParams pack = load_battery_file(battery_path).params;
  const PowerDemand demand = sample_power_demand(load_flight_plan(plan_path), BatteryStringId::kB12);
  const double dt_s = demand.dt_s();
  const auto steps = static_cast<std::size_t>(std::lround(std::min(o.duration_s, demand.end_s()) / dt_s));

  FixtureCampaign out;
  out.flight_plan_path = plan_path;
  store::StoreOptions store_options;
  store_options.batch_interval_s = 120;  // fewer fsyncs: a fixture need not survive a crash
  store::ResultsStore db(db_path, store_options);
  const auto now = std::chrono::system_clock::time_point(std::chrono::seconds(1'765'000'000));
  out.campaign_id = db.create_campaign({"fixture campaign", "", "", now, "written by tests/report/campaign_fixture.h", ""});

  for (std::size_t r = 0; r < o.rp_ohm.size(); ++r) {
    const double rp = o.rp_ohm[r];
    const std::string name = rp == kNoResistor ? "fixture-nominal" : fmt::format("fixture-rp{:g}", rp);
    RunHeader h;
    h.experiment_name = name;
    h.experiment_path = "experiments/" + name + ".toml";
    h.experiment_text = fmt::format("# fixture\n[parasitic]\nresistance_ohm = {}\nat_s = {}\n", rp, o.rp_at_s);
    h.hilstand_version = "fixture";
    h.stand_identity = "fixture: BatteryString, 2 x edge540-pack";
    h.started_at = now + std::chrono::minutes(15 * static_cast<int>(r));
    h.campaign_id = out.campaign_id;
    h.campaign_position = static_cast<std::int64_t>(r);
    records::RunRecord record;  // what `hilstand run` records, with the fields the report reads
    record.name = name;
    record.flight_plan_path = plan_path;
    for (int k = 0; k < 2; ++k) {
      record.packs.push_back({.battery_path = "profiles/batteries/edge540-pack.toml",
                              .q_max_c = pack.q_max_c,
                              .R_s_ohm = pack.R_s_ohm});
    }
    h.settings_json = records::to_json(record);
    h.seed = static_cast<std::int64_t>(r);
    const std::int64_t id = db.begin_run(h);
    out.run_ids.push_back(id);
    db.add_event(id, {0, EventKind::kStateChange, "preparing -> running"});

    // First pass: the physics, so the predictions below know the run's end.
    BatteryString string({pack, pack}, o.soc0);
    struct Step {
      double t, i_load, v1, v2, soc1, soc2;
      bool closed;
    };
    std::vector<Step> trace;
    double cutoff_s = std::numeric_limits<double>::quiet_NaN();
    for (std::size_t k = 0; k <= steps; ++k) {
      const double t = static_cast<double>(k) * dt_s;
      const bool closed = rp != kNoResistor && t >= o.rp_at_s;
      const double i_load = std::max(0.0, demand.power_w(k)) / string.voltage_v();
      trace.push_back({t, i_load, string.pack_voltage_v(0), string.pack_voltage_v(1), string.pack_soc(0),
                       string.pack_soc(1), closed});
      if (string.min_pack_voltage_v() < o.cutoff_v) {
        cutoff_s = t;
        break;
      }
      if (k < steps) string.step(i_load, closed ? rp : BatteryString::kOpen, dt_s);
    }
    out.sample_counts.push_back(trace.size());
    out.cutoff_time_s.push_back(cutoff_s);
    const double end_s = std::isnan(cutoff_s) ? trace.back().t : cutoff_s;
    const double plan_end_s = demand.end_s();

    bool relay_logged = false, detected = false;
    double rp_median = 0;
    std::vector<double> rp_seen;
    double next_prediction_s = o.prediction_interval_s;
    for (const Step& s : trace) {
      const double v = s.v1 + s.v2;
      const double i_p = s.closed ? v / rp : 0.0;
      if (s.closed && !relay_logged) {
        db.add_event(id, {s.t, EventKind::kRelaySwitch, fmt::format("closed {:g} ohm", rp)});
        relay_logged = true;
      }
      SampleRow row;
      row.time_s = s.t;
      row.set_current_a = row.cycler_current_a = s.i_load;
      row.battery_current_a = s.i_load + i_p;
      row.string_voltage_v = v;
      row.pack_voltage_v[0] = s.v1;
      row.pack_voltage_v[1] = s.v2;
      row.relay_closed = s.closed;
      row.parasitic_resistance_ohm = s.closed ? rp : kNoValue;
      db.add_sample(id, row);
      const double wobble = std::exp(-s.t / 120.0);
      for (int p = 1; p <= 2; ++p) {
        EstimateRow e;
        e.time_s = s.t;
        e.pack = p;
        e.soc = (p == 1 ? s.soc1 : s.soc2) + 0.02 * wobble * std::sin(s.t / 9.0 + p);
        e.soc_std = 0.004 + 0.04 * std::exp(-s.t / 60.0);
        e.voltage_est_v = p == 1 ? s.v1 : s.v2;
        e.innovation_v = 0.01 * std::sin(s.t);
        e.nis = 1.0;
        db.add_estimate(id, e);
      }
      if (s.closed && s.t >= o.rp_at_s + 3) {
        if (!detected) {
          db.add_event(id, {s.t, EventKind::kDetection, fmt::format("parasitic load, i_p {:.3f} A", i_p)});
          detected = true;
        }
        const double noisy_i_p = i_p * (1 + 0.05 * std::sin(s.t * 3.1));
        rp_seen.push_back(v / noisy_i_p);
        auto mid = rp_seen.begin() + static_cast<std::ptrdiff_t>(rp_seen.size() / 2);
        std::nth_element(rp_seen.begin(), mid, rp_seen.end());
        rp_median = *mid;
        db.add_parasitic(id, {s.t, noisy_i_p, v / noisy_i_p, rp_median});
      } else if (s.t >= 1) {
        db.add_parasitic(id, {s.t, 0.002 * std::sin(s.t), kNoValue, kNoValue});
      }
      if (s.t + 1e-9 >= next_prediction_s && s.t < end_s) {
        next_prediction_s += o.prediction_interval_s;
        const double spread = std::max(5.0, 0.25 * (end_s - s.t));  // narrows towards the end
        const double bias = 0.1 * (end_s - s.t) * std::cos(s.t / 50.0);
        PredictionRow p;
        p.time_s = s.t;
        p.eod_time_median_s = std::min(plan_end_s, end_s + bias);
        p.eod_time_min_s = std::min(plan_end_s, p.eod_time_median_s - spread);
        p.eod_time_max_s = std::min(plan_end_s, p.eod_time_median_s + spread);
        const double soc_end = std::isnan(cutoff_s) ? std::min(trace.back().soc1, trace.back().soc2) : 0.0;
        p.soc_eom_median = std::max(0.0, soc_end + 0.03 * wobble);
        p.soc_eom_min = std::max(0.0, p.soc_eom_median - spread / 400.0);
        p.soc_eom_max = p.soc_eom_median + spread / 400.0;
        // Share of the spread that reaches the plan's end.
        const double lo = p.eod_time_median_s - spread, hi = p.eod_time_median_s + spread;
        p.probability_complete = std::clamp((hi - plan_end_s) / (hi - lo), 0.0, 1.0);
        p.verdict = p.probability_complete >= 0.95   ? Verdict::kSafe
                    : p.probability_complete <= 0.05 ? Verdict::kUnsafe
                                                     : Verdict::kUncertain;
        db.add_prediction(id, p);
      }
    }
    if (!std::isnan(cutoff_s)) {
      db.add_event(id, {cutoff_s, EventKind::kCutoff, fmt::format("pack below {:g} V", o.cutoff_v)});
    }
    db.end_run(id, RunOutcome::kCompleted, std::isnan(cutoff_s) ? "profile done" : "cut-off reached",
               h.started_at + std::chrono::seconds(static_cast<int>(end_s)));
  }
  return out;
}

}  // namespace hilstand::report::testing
