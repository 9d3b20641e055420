#pragma once
// A real results database for tests: a short piece of the paper's sample
// flight replayed by `hilstand run` on the simulated stand (hilstand-sim, in
// virtual time), with the live prognoser, into a fresh file. Slower than the
// store-API fixture (campaign_fixture.h) but every row is what the runner and
// the prognoser really write.

#include <fmt/format.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace hilstand::testing {

struct RealCampaign {
  std::string db_path;
  std::string log;  // what `hilstand run` printed
  int exit_status = -1;
};

inline std::string hilstand_binary() { return std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand"; }

// Runs `command` through the shell; returns its exit status and, in `output`, stdout and stderr.
inline int run_command(const std::string& command, std::string* output = nullptr) {
  const std::string capture = (std::filesystem::temp_directory_path() /
                               fmt::format("hilstand-cmd-{}-{}.out", ::getpid(), std::rand())).string();
  const int rc = std::system(fmt::format("{} > '{}' 2>&1", command, capture).c_str());
  if (output) {
    std::ifstream in(capture);
    std::ostringstream s;
    s << in.rdbuf();
    *output = s.str();
  }
  std::filesystem::remove(capture);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

// The first `profile_s` of the sample flight's B1,2 current, written to `dir`,
// then one run per entry of `rp_ohm` (nullopt: no parasitic load; else that
// resistance from `rp_at_s`), as one campaign when there are several.
// `extra_toml` is appended to every experiment as written (e.g. [[parasitic]]
// tables with `until`, for loads that come and go).
inline RealCampaign run_real_campaign(const std::filesystem::path& dir, double profile_s,
                                      const std::vector<std::optional<double>>& rp_ohm, double rp_at_s = 30,
                                      const std::string& extra_toml = "") {
  namespace fs = std::filesystem;
  const std::string src = HILSTAND_SOURCE_DIR;
  fs::create_directories(dir);
  {
    std::ifstream in(src + "/profiles/currents/edge540-sample-b12.csv");
    std::ofstream out(dir / "profile.csv");
    std::string line;
    std::getline(in, line);
    out << line << '\n';
    while (std::getline(in, line)) {
      if (std::stod(line.substr(0, line.find(','))) > profile_s + 1e-9) break;
      out << line << '\n';
    }
  }
  auto experiment = [&](const std::string& name, std::optional<double> rp) {
    std::string text = fmt::format(R"([experiment]
name = "{0}"
description = "short real run for tests"
seed = 3
[stand]
rig = "{1}/profiles/rigs/edge540-stand.toml"
channel = 1
[battery]
initial_soc = 1.0
[[battery.pack]]
file = "{1}/profiles/batteries/edge540-pack.toml"
q_max = {{ value = 23685.96, unit = "C" }}
R_s = {{ value = 0.019, unit = "ohm" }}
[[battery.pack]]
file = "{1}/profiles/batteries/edge540-pack.toml"
q_max = {{ value = 23591.40, unit = "C" }}
R_s = {{ value = 0.021, unit = "ohm" }}
[profile]
current = "profile.csv"
[flight_plan]
file = "{1}/profiles/flightplans/edge540-sample.toml"
[safety]
pack_min_voltage = {{ value = 17, unit = "V" }}
pack_max_voltage = {{ value = 21.25, unit = "V" }}
max_discharge_current = {{ value = 100, unit = "A" }}
max_charge_current = {{ value = 0, unit = "A" }}
watchdog = {{ value = 2, unit = "s" }}
[prognoser]
prediction_interval = {{ value = 30, unit = "s" }}
load_bound_fraction = 0.3
detection_threshold = {{ value = 0.5, unit = "A" }}
)",
                                   name, src);
    if (rp) {
      text += fmt::format("[[parasitic]]\nat = {{ value = {}, unit = \"s\" }}\nresistance = {{ value = {}, unit = \"ohm\" }}\n",
                          rp_at_s, *rp);
    }
    text += extra_toml;
    const std::string file = name + ".toml";
    std::ofstream(dir / file) << text;
    return file;
  };
  std::string plan;
  if (rp_ohm.size() == 1) {
    plan = (dir / experiment("short-run", rp_ohm[0])).string();
  } else {
    std::string list;
    for (std::size_t k = 0; k < rp_ohm.size(); ++k) {
      const std::string name = rp_ohm[k] ? fmt::format("short-rp{}", *rp_ohm[k]) : std::string("short-nominal");
      list += fmt::format("{}\"{}\"", k ? ", " : "", experiment(name, rp_ohm[k]));
    }
    std::ofstream(dir / "campaign.toml") << fmt::format(
        "[campaign]\nname = \"short\"\ndescription = \"short real runs for tests\"\nexperiments = [{}]\n", list);
    plan = (dir / "campaign.toml").string();
  }
  RealCampaign c;
  c.db_path = (dir / "results.db").string();
  c.exit_status = run_command(fmt::format("'{}' run '{}' --db '{}' --quiet", hilstand_binary(), plan, c.db_path), &c.log);
  return c;
}

}  // namespace hilstand::testing
