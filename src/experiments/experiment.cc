// parse_experiment and read_experiment (experiment.h): an experiment file read
// section by section (the section readers: reader.h), every problem collected.

#include "experiments/experiment.h"

#include "experiments/reader.h"

namespace hilstand::experiments {
namespace {

using detail::Reader;
using detail::read_text;

}  // namespace

Loaded<Experiment> parse_experiment(const std::string& path, std::string_view text) {
  TomlReader r(path, text);
  Loaded<Experiment> out;
  if (!r.ok()) {
    out.diagnostics = r.diagnostics();
    return out;
  }
  Reader rd(r, path);
  Experiment e;
  e.path = path;
  e.text = std::string(text);
  const toml::table& root = r.root();
  r.check_keys(root,
               {"experiment", "stand", "battery", "profile", "procedure", "flight_plan", "parasitic", "safety",
                "prognoser", "metadata"},
               "the experiment file");
  detail::read_header(rd, root, e);
  detail::read_stand(rd, root, e);
  detail::read_battery(rd, root, e);
  bool profile_ok = false;
  const bool has_procedure = root.contains("procedure");
  if (has_procedure && root.contains("profile")) {
    r.error(root.get("procedure")->source(),
            "the experiment has both [profile] and [procedure]: a run replays a current profile or plays a procedure, "
            "not both (a procedure replays a profile with a step of kind = \"profile\")");
  } else if (!has_procedure) {
    detail::read_profile(rd, root, e, profile_ok);
  }
  // A procedure (hilstand's or the cycler's) may have no flight plan: its runs are estimated, not predicted.
  if ((!has_procedure && !e.cycler_procedure) || root.contains("flight_plan")) detail::read_flight_plan(rd, root, e);
  detail::read_safety(rd, root, e);
  detail::check_cycler_procedure(rd, root, e, profile_ok);
  if (has_procedure) detail::read_procedure(rd, root, e, profile_ok);
  detail::read_prognoser(rd, root, e);
  detail::read_parasitic(rd, root, e, profile_ok);
  detail::read_metadata(rd, root, e);
  if (profile_ok && !e.procedure && !e.cycler_procedure) detail::check_profile_limits(rd, root, e);
  detail::check_battery_validity(rd, root, e);
  // The stand's questions (drivers/stand/validate_stand.h) are answered with the
  // stand's own code: the rig file's reader (its channel, its packs) and the
  // relay bank's (whether it can make each scheduled resistance).
  detail::check_physical(rd, root, e, profile_ok);
  out.diagnostics = r.diagnostics();
  out.diagnostics.insert(out.diagnostics.end(), rd.extra().begin(), rd.extra().end());
  if (out.diagnostics.empty()) out.value = e;
  out.partial = std::move(e);
  return out;
}

double planned_duration_s(const Experiment& e) {
  if (e.procedure) return procedure_bound_s(*e.procedure);
  if (e.cycler_procedure) return e.cycler_procedure_expected_s;
  return e.profile.time_s.empty() ? 0.0 : e.profile.end_s() - e.profile.start_s();
}

Loaded<Experiment> read_experiment(const std::string& path) {
  const auto text = read_text(path);
  if (!text) return {std::nullopt, {{path, 0, 0, "cannot open the experiment file for reading"}}, std::nullopt};
  return parse_experiment(path, *text);
}

}  // namespace hilstand::experiments
