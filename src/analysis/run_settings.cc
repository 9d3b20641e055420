#include "analysis/run_settings.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>

#include "common/error.h"
#include "common/toml_reader.h"
#include "model/battery_file.h"

namespace hilstand::analysis {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

}  // namespace

RunSettings run_settings(const records::RunRecord& r) {
  RunSettings s;
  s.prediction_interval_s = r.prognoser.prediction_interval_s;
  s.load_bound_fraction = r.prognoser.load_bound_fraction;
  s.detection_threshold_a = r.prognoser.detection_threshold_a;
  if (r.prognoser.completion_samples) s.completion_samples = *r.prognoser.completion_samples;
  if (r.prognoser.detection_debounce_samples) s.detection_debounce_samples = *r.prognoser.detection_debounce_samples;
  s.initial_soc = r.initial_soc;
  s.cutoff_v = r.safety.pack_min_voltage_v;
  s.seed = r.seed;
  s.flight_plan_path = r.flight_plan_path;
  s.recorded_demand_path = r.recorded_demand_path;
  for (const records::RunRecordPack& p : r.packs) s.packs.push_back({p.battery_path, p.q_max_c, p.R_s_ohm});
  return s;
}

RunSettings run_settings(const experiments::Experiment& e) { return run_settings(experiments::run_record(e)); }

RunSettings settings_from_run(std::string_view settings_json, const std::string& where) {
  const records::RunRecord r = records::read_run_record(settings_json, where);
  records::require_analysis_keys(r, where);
  return run_settings(r);
}

namespace {

void apply(TomlReader& r, RunSettings& s) {
  r.throw_if_errors();
  const fs::path dir = fs::path(r.path()).parent_path();
  auto resolve = [&](const std::string& p) {
    const fs::path f(p);
    return (f.is_absolute() ? f : dir / f).lexically_normal().string();
  };
  RunSettings out = s;
  const toml::table& root = r.root();
  r.check_keys(root, {"prognoser", "pack"}, "the prognoser file");
  if (const toml::table* t = r.table(root, "prognoser", false)) {
    r.check_keys(*t,
                 {"load_bound_fraction", "prediction_interval", "detection_threshold", "detection_debounce",
                  "completion_samples", "flight_plan", "recorded_demand"},
                 "[prognoser]");
    if (auto v = r.number(*t, "load_bound_fraction", false)) {
      if (*v >= 0 && *v < 1) {
        out.load_bound_fraction = *v;
      } else {
        r.error(r.node(*t, "load_bound_fraction"), fmt::format("load_bound_fraction {}: expected 0 <= f < 1 "
                                                               "(0.2 for +-20 % on the demand)", *v));
      }
    }
    if (auto v = r.quantity(*t, "prediction_interval", Dimension::kTime, false)) {
      if (const std::string bad = records::check_prediction_interval(*v); bad.empty()) {
        out.prediction_interval_s = *v;
      } else {
        r.error(r.node(*t, "prediction_interval"), "prediction_interval: " + bad);
      }
    }
    if (auto v = r.quantity(*t, "detection_threshold", Dimension::kCurrent, false)) {
      if (*v > 0) {
        out.detection_threshold_a = *v;
      } else {
        r.error(r.node(*t, "detection_threshold"), "detection_threshold must be a positive current");
      }
    }
    if (auto v = r.integer(*t, "detection_debounce", false)) {
      if (*v >= 1 && *v <= 10000) {
        out.detection_debounce_samples = static_cast<int>(*v);
      } else {
        r.error(r.node(*t, "detection_debounce"),
                "detection_debounce: expected the number of consecutive samples over the threshold, 1 or more");
      }
    }
    if (auto v = r.integer(*t, "completion_samples", false)) {
      if (*v >= 0 && static_cast<std::size_t>(*v) <= records::kMaxCompletionSamples) {
        out.completion_samples = static_cast<std::size_t>(*v);
      } else {
        r.error(r.node(*t, "completion_samples"), "completion_samples: expected 0 (no probability) to 1000000");
      }
    }
    if (t->contains("flight_plan") && t->contains("recorded_demand")) {
      r.error(r.node(*t, "recorded_demand"), "give 'flight_plan' or 'recorded_demand', not both");
    }
    // One replaces the other: the re-analysis predicts against what is named here.
    if (auto v = r.string(*t, "flight_plan", false)) {
      out.flight_plan_path = resolve(*v);
      out.recorded_demand_path.clear();
    }
    if (auto v = r.string(*t, "recorded_demand", false)) {
      out.recorded_demand_path = resolve(*v);
      out.flight_plan_path.clear();
    }
  }
  if (const toml::node* packs = root.get("pack")) {
    const toml::array* a = packs->as_array();
    if (a == nullptr || !a->is_array_of_tables()) {
      r.error(packs, "'pack' must be an array of tables: write each pack as [[pack]]");
    } else if (a->size() != s.packs.size()) {
      r.error(packs, fmt::format("{} [[pack]] table(s) given, but the run has {} pack(s): give one per pack, "
                                 "in string order (an empty [[pack]] keeps that pack as it was)",
                                 a->size(), s.packs.size()));
    } else {
      for (std::size_t k = 0; k < a->size(); ++k) {
        const toml::table& p = *a->get(k)->as_table();
        r.check_keys(p, {"file", "q_max", "R_s"}, "[[pack]]");
        PackSettings& pack = out.packs[k];
        if (auto f = r.string(p, "file", false)) {
          // A new parameter file brings its own q_max and R_s unless they are given too.
          pack.battery_path = resolve(*f);
          try {
            const BatteryFile file = load_battery_file(pack.battery_path);
            pack.q_max_c = file.params.q_max_c;
            pack.R_s_ohm = file.params.R_s_ohm;
          } catch (const InputError& e) {
            r.error(r.node(p, "file"), e.what());
          }
        }
        if (auto v = r.quantity(p, "q_max", Dimension::kCharge, false)) {
          if (*v > 0) pack.q_max_c = *v; else r.error(r.node(p, "q_max"), "q_max must be a positive charge");
        }
        if (auto v = r.quantity(p, "R_s", Dimension::kResistance, false)) {
          if (*v > 0) pack.R_s_ohm = *v; else r.error(r.node(p, "R_s"), "R_s must be a positive resistance");
        }
      }
    }
  }
  r.throw_if_errors();
  s = std::move(out);
}

}  // namespace

void apply_prognoser_file(const std::string& path, RunSettings& s) {
  TomlReader r(path);
  apply(r, s);
}

void apply_prognoser_text(const std::string& path, std::string_view text, RunSettings& s) {
  TomlReader r(path, text);
  apply(r, s);
}

PrognoserSettings prognoser_settings(const RunSettings& a) {
  PrognoserSettings s;
  s.prediction_interval_s = a.prediction_interval_s;
  s.load_bound_fraction = a.load_bound_fraction;
  if (a.detection_threshold_a > 0) s.detector.threshold_a = a.detection_threshold_a;
  s.detector.consecutive_samples = a.detection_debounce_samples;
  s.initial_soc = a.initial_soc;
  s.predictor.cutoff_v = a.cutoff_v;
  s.completion.cutoff_v = a.cutoff_v;
  s.completion.seed = a.seed;
  s.completion.samples = a.completion_samples;
  s.predict = has_demand(a);  // a procedure run without a plan is estimated only
  return s;  // predict_inline is PrognoserAnalysis's to set (inline unless real time)
}

bool has_demand(const RunSettings& s) { return !s.flight_plan_path.empty() || !s.recorded_demand_path.empty(); }

records::RunRecord with_settings(records::RunRecord r, const RunSettings& s) {
  r.prognoser.prediction_interval_s = s.prediction_interval_s;
  r.prognoser.load_bound_fraction = s.load_bound_fraction;
  r.prognoser.detection_threshold_a = s.detection_threshold_a;
  r.prognoser.detection_debounce_samples = s.detection_debounce_samples;
  r.prognoser.completion_samples = s.completion_samples;
  r.initial_soc = s.initial_soc;
  r.safety.pack_min_voltage_v = s.cutoff_v;
  r.seed = s.seed;
  r.flight_plan_path = s.flight_plan_path;
  r.recorded_demand_path = s.recorded_demand_path;
  r.packs.resize(s.packs.size());
  for (std::size_t k = 0; k < s.packs.size(); ++k) {
    r.packs[k].battery_path = s.packs[k].battery_path;
    r.packs[k].q_max_c = s.packs[k].q_max_c;
    r.packs[k].R_s_ohm = s.packs[k].R_s_ohm;
  }
  r.absent.clear();  // every key the analysis used is set now
  return r;
}

}  // namespace hilstand::analysis
