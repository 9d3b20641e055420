// hilstand inspect: what the recorded-data reader makes of a file, before it
// is given to estimate, prognose or simulate: the format, the column, unit
// and sign taken for each quantity, and each quantity's range.

#include <fmt/format.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "commands.h"
#include "data_args.h"
#include "data_check.h"
#include "inspect_waveform.h"
#include "model/battery_file.h"
#include "model/mwf.h"

namespace hilstand::cli {
namespace {

struct InspectArgs {
  std::string path;
  DataArgs data;
  std::string battery_path;  // --battery: the data checked against it (data_check.h)
};

// The range of one quantity, a block of rows at a time.
struct Range {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -std::numeric_limits<double>::infinity();
  bool any = false;
  void add(const std::vector<double>& v) {
    if (v.empty()) return;
    const auto [l, h] = std::minmax_element(v.begin(), v.end());
    lo = std::min(lo, *l);
    hi = std::max(hi, *h);
    any = true;
  }
  void print(const std::string& what, const char* unit) const {
    if (any) fmt::print("  {:<15} {:>12.6g} .. {:<12.6g} {}\n", what, lo, hi, unit);
  }
};

// The time steps, for their median: every one up to kSample, then a uniform
// sample of that many (a reservoir, with a fixed seed so that two runs print
// the same), so that memory does not grow with the file.
class Steps {
 public:
  static constexpr std::size_t kSample = std::size_t{1} << 16;
  void add(double step) {
    ++count_;
    if (sample_.size() < kSample) {
      sample_.push_back(step);
      return;
    }
    const std::uint64_t k = random_() % count_;
    if (k < kSample) sample_[k] = step;
  }
  std::string median() {
    if (sample_.empty()) return "one row";
    auto mid = sample_.begin() + static_cast<long>(sample_.size() / 2);
    std::nth_element(sample_.begin(), mid, sample_.end());
    if (count_ <= kSample) return fmt::format("median step {:.6g} s", *mid);
    return fmt::format("median step {:.6g} s, of {} steps sampled from {}", *mid, sample_.size(), count_);
  }

 private:
  std::vector<double> sample_;
  std::uint64_t count_ = 0;
  std::mt19937_64 random_{1};
};

// What inspect prints of a file, gathered a block of rows at a time.
struct Summary {
  std::size_t rows = 0;
  std::int64_t first_line = 0, last_line = 0;
  double first_time = 0, last_time = 0;
  Steps steps;
  Range current, motor_current, voltage, power;
  std::vector<Range> packs;

  void add(const data::Recording& block) {
    if (block.size() == 0) return;
    for (std::size_t k = 0; k < block.size(); ++k) {
      const double t = block.time_s[k];
      if (rows + k == 0) {
        first_line = block.lines[k];
        first_time = t;
      } else if (t > last_time) {
        steps.add(t - last_time);  // a repeated time is no step
      }
      last_time = t;
    }
    rows += block.size();
    last_line = block.lines.back();
    current.add(block.current_a);
    motor_current.add(block.motor_current_a);
    voltage.add(block.voltage_v);
    power.add(block.power_w);
    packs.resize(std::max(packs.size(), block.pack_voltage_v.size()));
    for (std::size_t k = 0; k < block.pack_voltage_v.size(); ++k) packs[k].add(block.pack_voltage_v[k]);
  }
};

constexpr std::size_t kBlockRows = 65536;

int run_inspect(const InspectArgs& a) {
  if (mwf::is_waveform_path(a.path)) return inspect_waveform(a.path);
  // Checked against a battery, the rows are all needed at once (the check
  // simulates the pack through them); without, the file is read a block at a
  // time and inspect's memory does not grow with it.
  Summary sum;
  data::Recording r;
  if (!a.battery_path.empty()) {
    DataArgs quiet = a.data;
    quiet.quiet = true;
    r = read_data(a.path, quiet);
    sum.add(r);
  } else {
    r = data::stream_recording(a.path, read_options(a.data), kBlockRows,
                               [&](const data::Recording& block) { sum.add(block); });
  }
  fmt::print("{}: {}, {} rows from line {} to {}\n", a.path, r.format, sum.rows, sum.first_line, sum.last_line);
  for (const auto& n : r.notes) fmt::print("  {}\n", n);
  fmt::print("  time            {:>12.6g} .. {:<12.6g} s ({:.6g} s, {})\n", sum.first_time, sum.last_time,
             sum.last_time - sum.first_time, sum.steps.median());
  fmt::print("  repeated times  {} (rows at the time of the row before, kept as instantaneous changes)\n",
             r.repeated_times);
  sum.current.print("current", "A (discharge positive)");
  sum.motor_current.print("motor current", "A");
  sum.voltage.print("voltage", "V");
  sum.power.print("power", "W (discharge positive)");
  for (std::size_t k = 0; k < sum.packs.size(); ++k) sum.packs[k].print(fmt::format("pack {} voltage", k + 1), "V");
  if (!a.battery_path.empty()) {
    check_data(r, load_battery_file(a.battery_path), datacheck::Use::kPackVoltages, a.data);
    if (!a.data.unchecked) fmt::print("  fits the pack of {}\n", a.battery_path);
  }
  return kExitOk;
}

}  // namespace

void add_inspect(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<InspectArgs>();
  CLI::App* cmd = app.add_subcommand(
      "inspect", "Show what hilstand reads from a recorded-data file (format, columns, units, sign, ranges)");
  cmd->add_option("FILE", args->path, "Recorded data: hilstand's, or a Maccor, Arbin, Neware, BioLogic (.mpt), PEC, Battery Archive, Battery "
                  "Data Format or NASA playback export; or a Maccor waveform (.mwf)")
      ->required()
      ->check(CLI::ExistingFile);
  add_data_options(cmd, args->data);
  cmd->add_option("--battery", args->battery_path,
                  "Check the data against this battery file as estimate, prognose, fit and simulate do (exit 2 when "
                  "they do not fit)")
      ->check(CLI::ExistingFile);
  cmd->callback([args, &exit_code] { exit_code = run_inspect(*args); });
}

}  // namespace hilstand::cli
