// Reading one run for the report: store rows into columnar series (run_rows.h).

#include "report/run_rows.h"

#include <algorithm>
#include <cmath>

namespace hilstand::report {

RunInfo read_run_info(store::ResultsReader& reader, std::int64_t run_id) {
  const store::RunsRow s = reader.run(run_id);
  RunInfo r;
  r.id = s.id;
  r.campaign_id = s.campaign_id;
  r.campaign_position = s.campaign_position;
  r.campaign_name = s.campaign_name;
  r.name = s.experiment_name;
  r.experiment_path = s.experiment_path;
  r.experiment_text = s.experiment_text;
  r.experiment_sha256 = s.experiment_sha256;
  r.hilstand_version = s.hilstand_version;
  r.stand_identity = s.stand_identity;
  r.started_at_utc = s.started_at_utc;
  r.ended_at_utc = s.ended_at_utc.value_or("");
  r.outcome = s.outcome;
  r.reason = s.reason;
  r.settings_json = s.settings_json;
  r.seed = s.seed;
  r.uuid = s.uuid;
  r.stand_host = s.stand_host;
  r.cycler_serial = s.cycler_serial;
  r.channel = s.channel;
  for (store::StoredInput& in : reader.run_inputs(run_id)) r.inputs.push_back(std::move(in.file));
  return r;
}

SampleSeries read_samples(store::ResultsReader& reader, std::int64_t run_id) {
  // Series for packs 1 and 2 from the start; a further pack's from the first
  // row that has it on, NaN in the rows before.
  SampleSeries out;
  out.pack_voltage_v.resize(2);
  reader.for_each_sample(run_id, [&](const SampleRow& r) {
    std::size_t present = 2;
    for (std::size_t k = r.pack_voltage_v.size(); k > 2; --k) {
      if (!std::isnan(r.pack_voltage_v[k - 1])) {
        present = k;
        break;
      }
    }
    if (present > out.pack_voltage_v.size()) {
      out.pack_voltage_v.resize(present, std::vector<double>(out.time_s.size(), kNoValue));
    }
    out.time_s.push_back(r.time_s);
    for (std::size_t k = 0; k < out.pack_voltage_v.size(); ++k) out.pack_voltage_v[k].push_back(r.pack_voltage_v[k]);
    out.string_voltage_v.push_back(r.string_voltage_v);
    out.battery_current_a.push_back(std::isnan(r.battery_current_a) ? r.cycler_current_a : r.battery_current_a);
    out.set_current_a.push_back(r.set_current_a);
    out.parasitic_resistance_ohm.push_back(r.parasitic_resistance_ohm);
  });
  return out;
}

std::vector<PackEstimates> read_estimates(store::ResultsReader& reader, std::int64_t analysis_id) {
  // The rows come in time order, the packs of one time together: each goes to
  // its pack's series (a string has few packs), which end up in pack order.
  std::vector<PackEstimates> out;
  reader.for_each_estimate(analysis_id, [&](const EstimateRow& r) {
    auto it = std::find_if(out.begin(), out.end(), [&](const PackEstimates& p) { return p.pack == r.pack; });
    if (it == out.end()) it = out.insert(out.end(), PackEstimates{r.pack, {}, {}, {}});
    it->time_s.push_back(r.time_s);
    it->soc.push_back(r.soc);
    it->soc_std.push_back(r.soc_std);
  }, store::ResultsReader::EstimateColumns::kSocOnly);
  std::sort(out.begin(), out.end(), [](const PackEstimates& a, const PackEstimates& b) { return a.pack < b.pack; });
  return out;
}

PredictionSeries read_predictions(store::ResultsReader& reader, std::int64_t analysis_id) {
  const std::vector<PredictionRow> rows = reader.predictions(analysis_id);
  bool any_string_level = false;
  for (const auto& r : rows) any_string_level = any_string_level || !r.pack;
  PredictionSeries out;
  auto push = [&](const PredictionRow& r) {
    out.time_s.push_back(r.time_s);
    out.soc_eom_min.push_back(r.soc_eom_min);
    out.soc_eom_median.push_back(r.soc_eom_median);
    out.soc_eom_max.push_back(r.soc_eom_max);
    out.eod_min_s.push_back(r.eod_time_min_s);
    out.eod_median_s.push_back(r.eod_time_median_s);
    out.eod_max_s.push_back(r.eod_time_max_s);
    out.verdict.push_back(r.verdict);
    out.probability_complete.push_back(r.probability_complete);
  };
  for (std::size_t i = 0; i < rows.size();) {
    std::size_t j = i;
    const PredictionRow* pick = nullptr;
    for (; j < rows.size() && rows[j].time_s == rows[i].time_s; ++j) {
      const PredictionRow& r = rows[j];
      if (any_string_level) {
        if (!r.pack) pick = &r;
      } else if (pick == nullptr || r.soc_eom_median < pick->soc_eom_median) {
        pick = &r;  // the pack that runs out first decides
      }
    }
    if (pick != nullptr) push(*pick);
    i = j;
  }
  return out;
}

ParasiticSeries read_parasitic(store::ResultsReader& reader, std::int64_t analysis_id) {
  ParasiticSeries out;
  reader.for_each_parasitic(analysis_id, [&](const ParasiticRow& r) {
    out.time_s.push_back(r.time_s);
    out.i_p_a.push_back(r.i_p_a);
    out.R_p_ohm.push_back(r.R_p_ohm);
    out.R_p_median_ohm.push_back(r.R_p_median_ohm);
    out.episode.push_back(r.episode);
  });
  return out;
}

std::vector<ParasiticEpisodeSpan> parasitic_episodes(const ParasiticSeries& q) {
  std::vector<ParasiticEpisodeSpan> out;
  for (std::size_t k = 0; k < q.time_s.size(); ++k) {
    const bool estimated = std::isfinite(q.R_p_median_ohm[k]);
    if (q.episode[k] == 0 && !estimated && (out.empty() || out.back().episode != 0)) continue;
    if (out.empty() || q.episode[k] != out.back().episode) out.push_back({q.episode[k], q.time_s[k], q.time_s[k], std::nullopt});
    out.back().last_time_s = q.time_s[k];
    if (estimated) out.back().R_p_ohm = q.R_p_median_ohm[k];
  }
  for (auto& e : out) {
    if (e.episode == 0) e.episode = 1;
  }
  return out;
}

}  // namespace hilstand::report
