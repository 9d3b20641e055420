#include "sim/sim_channel.h"

#include <algorithm>
#include <cmath>

namespace hilstand::sim {
namespace {

constexpr double kEpsilonS = 1e-9;

std::vector<BatteryParams> pack_params(const ChannelConfig& c) {
  std::vector<BatteryParams> p;
  for (const auto& pack : c.packs) p.push_back(pack.params);
  return p;
}

bool in_range(double v, double max) { return std::isfinite(v) && v >= 0 && v <= max; }

}  // namespace

double parallel_resistance_ohm(const std::vector<double>& closed_ohm) {
  double conductance_s = 0;
  for (double r : closed_ohm) conductance_s += 1.0 / r;
  return conductance_s > 0 ? 1.0 / conductance_s : BatteryString::kOpen;
}

SimChannel::SimChannel(const ChannelConfig& config, const NoiseConfig& noise, std::uint64_t seed,
                       double watchdog_s)
    : config_(config),
      noise_(noise),
      watchdog_s_(watchdog_s),
      battery_(pack_params(config), config.initial_soc),
      rng_(seed) {
  sample_sensors(BatteryString::kOpen);
}

// The channel's string as the cell a procedure runs on; the prediction of a
// tick steps a copy, with the parasitic load as it is.
class StringCell : public maccor::Cell {
 public:
  StringCell(const BatteryString& b, double R_p_ohm) : b_(b), R_p_ohm_(R_p_ohm) {}
  double voltage() const override { return b_.voltage_v(); }
  double voltage_after(double current_a, double dt_s) const override {
    BatteryString next = b_;
    next.step(current_a, R_p_ohm_, dt_s);
    return next.voltage_v();
  }
  void advance(double, double) override {}  // the channel steps its own string
  double soc() const override {
    double lowest = 1e9;
    for (std::size_t k = 0; k < b_.size(); ++k) lowest = std::min(lowest, b_.pack_soc(k));
    return lowest;
  }

 private:
  const BatteryString& b_;
  double R_p_ohm_;
};

struct SimChannel::Procedure {
  std::shared_ptr<const maccor::ProcedureFile> file;
  maccor::ExecutionOptions options;
  std::unique_ptr<maccor::ProcedureRun> run;
};

void SimChannel::begin_own_clock_test(const std::string& test_name, double now_s) {
  setpoint_ = DirectSetpoint{};
  current_usable_ = power_usable_ = resistance_usable_ = false;
  test_name_ = test_name == "Random" ? "SIM" + std::to_string(rng_() % 1000000) : test_name;
  last_command_s_.reset();
  last_setpoint_s_ = now_s;
  test_start_s_ = step_start_s_ = now_s;
  readings_ = ChannelReadings{};
  readings_.stat = stat::kActive;
}

const maccor::Execution* SimChannel::procedure_execution() const {
  return procedure_ ? &procedure_->run->result() : nullptr;
}

int SimChannel::start_procedure(std::shared_ptr<const maccor::ProcedureFile> procedure, const std::string& test_name,
                                double now_s) {
  if (readings_.stat == stat::kActive || readings_.stat == stat::kSuspended) return macnet::procedure_result::kNotAvailable;
  if (!valid_test_name(test_name) || !procedure || procedure->steps.empty()) return macnet::procedure_result::kNoProcedure;
  auto p = std::make_shared<Procedure>();
  p->file = std::move(procedure);
  p->options.dt_s = kTickS;
  p->options.capacity_ah = config_.packs.empty() ? 0 : config_.packs.front().params.C_max_c / 3600.0;
  p->options.max_test_time_s = std::numeric_limits<double>::infinity();
  p->options.ignored_ends = ignored_ends_;
  if (!maccor::unsupported(*p->file, p->options).empty()) return macnet::procedure_result::kNoProcedure;
  p->run = std::make_unique<maccor::ProcedureRun>(*p->file, p->options, battery_.voltage_v());
  wave_.clear();
  begin_own_clock_test(test_name, now_s);
  readings_.rf1 = rf1::kRest;
  readings_.rf2 = rf2::kNone;
  readings_.step = p->run->step();
  procedure_ = std::move(p);
  if (procedure_->run->finished()) end_test(procedure_->run->result().reached_end ? rf2::kNormalEnd : rf2::kTimeoutFault);
  return macnet::procedure_result::kOk;
}

void SimChannel::step_procedure(double dt_s, double R_p_ohm) {
  maccor::ProcedureRun& run = *procedure_->run;
  const StringCell cell(battery_, R_p_ohm);
  procedure_current_a_ = run.current(cell, dt_s);
  const int step_before = run.step();
  battery_.step(procedure_current_a_, R_p_ohm, dt_s);
  readings_.capacity_ah += std::abs(procedure_current_a_) * dt_s / 3600.0;
  readings_.energy_wh += std::abs(procedure_current_a_) * battery_.voltage_v() * dt_s / 3600.0;
  sample_sensors(R_p_ohm);
  // The end entries act on the cycler's own (noisy) measurement, as a real one's do.
  run.after_tick(dt_s, readings_.voltage_v, procedure_current_a_, cell.soc());
  readings_.test_time_s = run.test_time_s();
  readings_.step = run.step();
  readings_.cycle = run.cycle();
  readings_.step_time_s = run.step_time_s();
  if (run.step() != step_before) readings_.capacity_ah = readings_.energy_wh = 0;  // per step, as the tester counts
  readings_.rf1 = procedure_current_a_ > 0 ? rf1::kDischarge : procedure_current_a_ < 0 ? rf1::kCharge : rf1::kRest;
  if (run.finished()) {
    procedure_current_a_ = 0;
    end_test(run.result().reached_end ? rf2::kNormalEnd : rf2::kTimeoutFault);
  }
}

double SimChannel::load_current_a() const {
  if (readings_.stat != stat::kActive) return 0.0;
  if (procedure_) return procedure_current_a_;
  // A waveform row at its current, or at constant power against the string's
  // voltage, within the row's limit (mwf::WaveformRow::current_a).
  if (!wave_.empty()) return wave_row_ < wave_.size() ? wave_[wave_row_].current_a(battery_.voltage_v()) : 0.0;
  if (setpoint_.mode == 'R') return 0.0;
  // Set points are mutually limiting: the smallest current any active one allows.
  const double v = battery_.voltage_v();
  double i_a = std::numeric_limits<double>::infinity();
  if (current_usable_ && in_range(setpoint_.current_a, kMaxCurrentA)) i_a = std::min(i_a, setpoint_.current_a);
  if (power_usable_ && in_range(setpoint_.power_w, kMaxPowerW) && v > 0) i_a = std::min(i_a, setpoint_.power_w / v);
  if (resistance_usable_ && setpoint_.resistance_ohm > 0 && std::isfinite(setpoint_.resistance_ohm)) {
    i_a = std::min(i_a, v / setpoint_.resistance_ohm);
  }
  if (!std::isfinite(i_a)) return 0.0;  // nothing usable was set
  return setpoint_.mode == 'C' ? -i_a : i_a;
}

int SimChannel::rf1_for_mode() const {
  switch (setpoint_.mode) {
    case 'C': return rf1::kCharge;
    case 'D': return rf1::kDischarge;
    default: return rf1::kRest;
  }
}

bool SimChannel::valid_test_name(const std::string& name) const {
  const bool ascii =
      std::all_of(name.begin(), name.end(), [](char c) { return static_cast<unsigned char>(c) >= 0x20 && c != 0x7f; });
  return !name.empty() && name.size() <= 25 && ascii;
}

int SimChannel::start_waveform(const std::vector<macnet::WaveformRow>& rows, const std::string& test_name,
                               double now_s) {
  if (readings_.stat == stat::kActive || readings_.stat == stat::kSuspended) return macnet::procedure_result::kNotAvailable;
  if (!valid_test_name(test_name) || rows.empty()) return macnet::procedure_result::kNoProcedure;
  procedure_.reset();
  wave_ = rows;
  wave_end_s_.clear();
  double t = 0;
  for (const auto& r : wave_) wave_end_s_.push_back(t += r.duration_s);
  wave_row_ = 0;
  begin_own_clock_test(test_name, now_s);
  readings_.rf1 = wave_[0].state == 'C' ? rf1::kCharge : wave_[0].state == 'D' ? rf1::kDischarge : rf1::kRest;
  readings_.rf2 = rf2::kNone;
  readings_.step = 1;
  return macnet::procedure_result::kOk;
}

void SimChannel::seek_row(double t_s) {
  // Rows are played in order; a row ends when the test clock reaches its end.
  while (wave_row_ < wave_.size() && t_s + kEpsilonS >= wave_end_s_[wave_row_]) ++wave_row_;
}

int SimChannel::start_direct(const DirectSetpoint& sp, const std::string& test_name, double now_s) {
  if (readings_.stat == stat::kActive || readings_.stat == stat::kSuspended) return direct_result::kNotAvailable;
  if (!valid_test_name(test_name)) return direct_result::kCreateFailed;
  if (sp.mode != 'C' && sp.mode != 'D' && sp.mode != 'R') return direct_result::kCreateFailed;
  wave_.clear();
  procedure_.reset();
  setpoint_ = sp;
  current_usable_ = in_range(sp.current_a, kMaxCurrentA);
  power_usable_ = in_range(sp.power_w, kMaxPowerW);
  resistance_usable_ = sp.resistance_ohm > 0 && std::isfinite(sp.resistance_ohm);
  test_name_ = test_name == "Random" ? "SIM" + std::to_string(rng_() % 1000000) : test_name;
  last_command_s_ = now_s;
  last_setpoint_s_ = now_s;
  test_start_s_ = now_s;
  step_start_s_ = now_s;
  readings_ = ChannelReadings{};
  readings_.stat = stat::kActive;
  readings_.rf1 = rf1_for_mode();
  readings_.rf2 = rf2::kNone;
  readings_.step = 1;
  return direct_result::kOk;
}

int SimChannel::set_direct(const DirectSetpoint& sp, double now_s) {
  if (readings_.stat != stat::kActive) return direct_result::kNotActive;
  if (!wave_.empty()) return direct_result::kDirectNotActive;  // a procedure's test takes no set points
  // The cycler counts 10 ms ticks: a gap of 99.9 ms usually spans 10 of them.
  auto tick = [](double t_s) { return std::floor(t_s / kTickS + 1e-6); };
  if (last_command_s_ && tick(now_s) - tick(*last_command_s_) < kThrottleTicks) return direct_result::kTooFast;
  if (sp.mode != 'C' && sp.mode != 'D' && sp.mode != 'R') return direct_result::kDirectNotActive;
  last_command_s_ = now_s;
  last_setpoint_s_ = now_s;
  if (sp.mode != setpoint_.mode) step_start_s_ = now_s;
  setpoint_ = sp;
  readings_.rf1 = rf1_for_mode();
  return direct_result::kOk;
}

int SimChannel::suspend(double now_s) {
  (void)now_s;
  if (readings_.stat != stat::kActive) return direct_result::kNotActive;
  readings_.stat = stat::kSuspended;
  readings_.rf1 = rf1::kSuspended;
  readings_.rf2 = rf2::kOperatorSuspended;
  readings_.current_a = 0;  // the output is off at once, not at the next sample
  return 0;
}

int SimChannel::resume(double now_s) {
  if (readings_.stat != stat::kSuspended) return direct_result::kNotActive;
  readings_.stat = stat::kActive;
  readings_.rf1 = rf1_for_mode();
  readings_.rf2 = rf2::kNone;
  last_setpoint_s_ = now_s;  // the watchdog counts from the resume
  return 0;
}

int SimChannel::reset() {
  readings_.stat = stat::kAvailable;
  readings_.rf1 = rf1::kAvailable;
  readings_.rf2 = rf2::kNone;
  setpoint_ = DirectSetpoint{};
  wave_.clear();
  wave_end_s_.clear();
  procedure_.reset();
  procedure_current_a_ = 0;
  last_command_s_.reset();
  readings_.current_a = 0;
  return 0;
}

SafetyLimits SimChannel::set_safety(const SafetyLimits& l) {
  auto take = [](double requested, double& field) {
    if (std::isfinite(requested) && requested >= 0) field = requested;
  };
  take(l.v_safe_max_v, limits_.v_safe_max_v);
  take(l.v_safe_min_v, limits_.v_safe_min_v);
  take(l.i_safe_chg_a, limits_.i_safe_chg_a);
  take(l.i_safe_dis_a, limits_.i_safe_dis_a);
  take(l.p_bat_safe_chg_w, limits_.p_bat_safe_chg_w);
  take(l.p_bat_safe_dis_w, limits_.p_bat_safe_dis_w);
  return limits_;
}

void SimChannel::end_test(int rf2_code) {
  // The simulator ends the test on a limit (Stat 4, RF1 31): the output is off
  // and a new (6,7) may start another one; only the watchdog and the operator suspend.
  readings_.stat = stat::kCompleted;
  readings_.rf1 = rf1::kComplete;
  readings_.rf2 = rf2_code;
}

void SimChannel::step(double dt_s, double now_s, double R_p_ohm) {
  if (procedure_ && readings_.stat == stat::kActive) {
    step_procedure(dt_s, R_p_ohm);
    if (readings_.stat == stat::kActive) check_limits(procedure_current_a_);
    return;
  }
  if (procedure_) {
    battery_.step(0.0, R_p_ohm, dt_s);  // ended or suspended: output off
    sample_sensors(R_p_ohm);
    return;
  }
  const bool playing = readings_.stat == stat::kActive && !wave_.empty();
  if (playing) seek_row(now_s - dt_s - test_start_s_);  // the row in force over this step
  const double i_load_a = load_current_a();
  battery_.step(i_load_a, R_p_ohm, dt_s);
  if (readings_.stat == stat::kActive) {
    // Never negative: in real time a command is stamped with the rig clock,
    // which may be a few ms ahead of the physics (SimRig::clock_s).
    readings_.test_time_s = std::max(0.0, now_s - test_start_s_);
    readings_.step_time_s = std::max(0.0, now_s - step_start_s_);
    readings_.capacity_ah += std::abs(i_load_a) * dt_s / 3600.0;
    readings_.energy_wh += std::abs(i_load_a) * battery_.voltage_v() * dt_s / 3600.0;
    if (playing) {
      // The waveform runs on the cycler's clock: no watchdog, the test ends with its last row.
      const double t = now_s - test_start_s_;
      if (t + kEpsilonS >= wave_end_s_.back()) {
        sample_sensors(R_p_ohm);
        return end_test(rf2::kNormalEnd);
      }
    } else if (watchdog_s_ > 0 && now_s - last_setpoint_s_ >= watchdog_s_ - kEpsilonS) {
      readings_.stat = stat::kSuspended;
      readings_.rf1 = rf1::kSuspended;
      readings_.rf2 = rf2::kTimeoutFault;
    }
  }
  sample_sensors(R_p_ohm);
  if (readings_.stat != stat::kActive) return;
  if (!check_limits(i_load_a)) return;
  if (playing && wave_row_ < wave_.size()) {
    // The row's end condition ends the FastWave step, and with it this test.
    const macnet::WaveformRow& r = wave_[wave_row_];
    const double v = readings_.voltage_v;
    const bool below = r.end_operation == "<=" && v <= r.end_value;
    const bool above = r.end_operation == ">=" && v >= r.end_value;
    if (r.end_mode == 'V' && (below || above)) return end_test(rf2::kVoltageEnd);
  }
}

bool SimChannel::check_limits(double i_load_a) {
  // Limits act on the cycler's own (noisy) measurement, as a real one would.
  const double v = readings_.voltage_v;
  const double i = std::abs(readings_.current_a);
  if (v < limits_.v_safe_min_v || v > limits_.v_safe_max_v) {
    end_test(rf2::kVoltageSafety);
    return false;
  }
  if ((i_load_a > 0 && i > limits_.i_safe_dis_a) || (i_load_a < 0 && i > limits_.i_safe_chg_a)) {
    end_test(rf2::kCurrentSafety);
    return false;
  }
  for (std::size_t k = 0; k < config_.packs.size(); ++k) {
    if (config_.packs[k].min_voltage_v > 0 && aux_[k] < config_.packs[k].min_voltage_v) {
      end_test(rf2::kAuxVoltage);
      return false;
    }
  }
  return true;
}

void SimChannel::sample_sensors(double R_p_ohm) {
  // Sensors are sampled once per physics step (sample and hold), so readings
  // depend on the seed and the simulated time only, not on how often they are polled.
  auto noisy = [&](double value, double sigma) { return sigma > 0 ? value + sigma * unit_normal_(rng_) : value; };
  const double i_load_a = load_current_a();
  readings_.current_a = -noisy(i_load_a, noise_.current_a);
  if (i_load_a == 0) readings_.current_a = 0;  // output off reads zero
  readings_.voltage_v = noisy(battery_.voltage_v(), noise_.voltage_v);
  aux_.resize(battery_.size() + 1);
  for (std::size_t k = 0; k < battery_.size(); ++k) {
    aux_[k] = noisy(battery_.pack_voltage_v(k), noise_.aux_voltage_v);
  }
  aux_.back() = noisy(i_load_a + battery_.parasitic_current_a(R_p_ohm), noise_.aux_current_a);
}

}  // namespace hilstand::sim
