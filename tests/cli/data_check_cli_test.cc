// Recorded data checked against the pack, as a user meets it: a flight that
// `hilstand simulate` writes, then the same file with a column in the wrong
// unit or the current's sign flipped, given to inspect --battery, estimate,
// prognose, fit and simulate --profile. Each wrong file is refused (exit 2)
// by each command with its cause and the option that reads it right; the good
// file passes every one. The case x command table is printed.

#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "support/shell_command.h"

namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }

hilstand::testing::CommandResult hilstand_cmd(const std::string& args) {
  return hilstand::testing::run_shell(std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand " + args);
}

struct Columns {
  double time_s, current_a, voltage_v, soc;
};

// The CSV `hilstand simulate` wrote, each row edited, the header kept.
std::string edited(const std::string& csv_path, const std::function<Columns(Columns)>& edit) {
  std::ifstream in(csv_path);
  std::string line;
  std::getline(in, line);
  std::ostringstream out;
  out.precision(12);
  out << line << '\n';
  while (std::getline(in, line)) {
    Columns c{};
    char sep = 0;
    std::istringstream row(line);
    row >> c.time_s >> sep >> c.current_a >> sep >> c.voltage_v >> sep >> c.soc;
    c = edit(c);
    out << c.time_s << ',' << c.current_a << ',' << c.voltage_v << ',' << c.soc << '\n';
  }
  return out.str();
}

struct Case {
  std::string name;
  std::function<Columns(Columns)> edit;
  std::vector<std::string> says;  // the cause and the fix, in every command's message
};

TEST(DataCheckCli, EachWrongUnitIsRefusedByEachCommandAndTheGoodFilePasses) {
  const fs::path dir = fs::temp_directory_path() / ("hilstand-datacheck-cli-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string battery = source("profiles/batteries/edge540-pack.toml");
  const std::string good = (dir / "flight.csv").string();
  const auto sim = hilstand_cmd("simulate --battery " + battery + " --profile " +
                                source("profiles/currents/edge540-sample-b12.csv") + " --out " + good);
  ASSERT_EQ(sim.status, 0) << sim.output;

  const std::vector<Case> cases{
      {"good", [](Columns c) { return c; }, {}},
      {"mV as V", [](Columns c) { c.voltage_v *= 1e3; return c; },
       {"is the column in mV?", "--columns voltage=voltage_v:mV"}},
      {"mA as A", [](Columns c) { c.current_a *= 1e3; return c; },
       {"is the column in mA?", "--columns current=current_a:mA"}},
      {"h as s", [](Columns c) { c.time_s /= 3600; return c; },
       {"is the time column in h?", "--columns time=time_s:h"}},
      {"min as s", [](Columns c) { c.time_s /= 60; return c; },
       {"is the time column in min?", "--columns time=time_s:min"}},
      {"sign flipped", [](Columns c) { c.current_a = -c.current_a; return c; },
       {"is discharge counted negative in the file?", "--discharge-negative"}},
  };
  struct Command {
    std::string name;
    std::function<std::string(const std::string& file, const std::string& tag)> args;
  };
  const std::vector<Command> commands{
      {"inspect --battery", [&](const std::string& f, const std::string&) { return "inspect " + f + " --battery " + battery; }},
      {"estimate", [&](const std::string& f, const std::string& tag) {
         return "estimate --battery " + battery + " --data " + f + " --current-applies-forward --out " +
                (dir / (tag + "-est.csv")).string();
       }},
      {"prognose", [&](const std::string& f, const std::string& tag) {
         return "prognose --battery " + battery + " --plan " + source("profiles/flightplans/edge540-sample.toml") +
                " --data " + f + " --samples 0 --interval 120 --out " + (dir / (tag + "-prog.csv")).string();
       }},
      {"fit", [&](const std::string& f, const std::string& tag) {
         return "fit --battery " + battery + " --data " + f + " --initial-soc 1 --max-iterations 20 --quiet -o " +
                (dir / (tag + "-fit.toml")).string();
       }},
      {"simulate --profile", [&](const std::string& f, const std::string& tag) {
         return "simulate --battery " + battery + " --profile " + f + " --out " + (dir / (tag + "-sim.csv")).string();
       }},
  };

  std::ostringstream table;
  table << "| case |";
  for (const auto& c : commands) table << ' ' << c.name << " |";
  table << "\n|---|";
  for (std::size_t k = 0; k < commands.size(); ++k) table << "---|";
  table << '\n';
  int n = 0;
  for (const auto& c : cases) {
    const std::string tag = "case" + std::to_string(n++);
    const std::string file = (dir / (tag + ".csv")).string();
    std::ofstream(file) << edited(good, c.edit);
    table << "| " << c.name << " |";
    for (const auto& cmd : commands) {
      const auto r = hilstand_cmd(cmd.args(file, tag));
      const bool refused = r.status == 2;
      if (c.says.empty()) {
        EXPECT_EQ(r.status, 0) << c.name << ", " << cmd.name << ":\n" << r.output;
        table << " exit " << r.status << " |";
        continue;
      }
      EXPECT_EQ(r.status, 2) << c.name << ", " << cmd.name << ":\n" << r.output;
      bool named = true;
      for (const auto& s : c.says) {
        EXPECT_THAT(r.output, HasSubstr(s)) << c.name << ", " << cmd.name;
        named = named && r.output.find(s) != std::string::npos;
      }
      EXPECT_THAT(r.output, HasSubstr(file)) << c.name << ", " << cmd.name;
      table << " exit " << r.status << (refused && named ? ", cause named" : ", CAUSE NOT NAMED") << " |";
    }
    table << '\n';
  }
  std::cout << table.str();
  fs::remove_all(dir);
}

TEST(DataCheckCli, TheFixTheMessageGivesReadsTheFileRight) {
  const fs::path dir = fs::temp_directory_path() / ("hilstand-datacheck-fix-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string battery = source("profiles/batteries/edge540-pack.toml");
  const std::string good = (dir / "flight.csv").string();
  ASSERT_EQ(hilstand_cmd("simulate --battery " + battery + " --profile " +
                         source("profiles/currents/edge540-sample-b12.csv") + " --out " + good).status, 0);
  const std::string hours = (dir / "hours.csv").string();
  std::ofstream(hours) << edited(good, [](Columns c) { c.time_s /= 3600; return c; });
  const auto refused = hilstand_cmd("inspect " + hours + " --battery " + battery);
  EXPECT_EQ(refused.status, 2) << refused.output;
  const auto fixed = hilstand_cmd("inspect " + hours + " --battery " + battery + " --columns time=time_s:h");
  EXPECT_EQ(fixed.status, 0) << fixed.output;
  EXPECT_THAT(fixed.output, HasSubstr("fits the pack of"));
  const auto unchecked = hilstand_cmd("inspect " + hours + " --battery " + battery + " --unchecked-data");
  EXPECT_EQ(unchecked.status, 0) << unchecked.output;
  fs::remove_all(dir);
}

}  // namespace
