#include "stand/macnet_stand.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>

namespace hilstand {

// MacNet takes a direct-mode current as a magnitude and a direction; hilstand's
// sign is discharge positive, so a negative set point is a charge.
inline macnet::ChannelMode direction(double current_a) {
  return current_a < 0 ? macnet::ChannelMode::kCharge : macnet::ChannelMode::kDischarge;
}
namespace {

bool link_problem(macnet::CallStatus s) {
  return s == macnet::CallStatus::kTimeout || s == macnet::CallStatus::kLinkDown;
}

constexpr int kStatActive = 2;  // (4,7) Stat of a channel running its test

// RF2 end codes that mean the cycler's own voltage limits ended the test.
bool is_voltage_end(int rf2) { return rf2 == 133 || rf2 == 157 || rf2 == 197 || rf2 == 253; }

const char* stat_name(int stat) {
  switch (stat) {
    case 0: return "available";
    case 2: return "active";
    case 3: return "suspended";
    case 4: return "completed";
    case 5: return "in a problem state";
    default: return "in an unknown state";
  }
}

}  // namespace

MacNetCycler::MacNetCycler(macnet::MacNetClient& client, int channel, std::size_t packs, bool real_time)
    : client_(client), channel_(channel), packs_(packs), real_time_(real_time) {}

void MacNetCycler::fail(const std::string& what, macnet::CallStatus status, const std::string& message) const {
  throw DeviceError(fmt::format("cycler {} channel {}", client_.uri(), channel_ + 1),
                    fmt::format("{}: {} ({})", what, macnet::to_string(status), message), link_problem(status));
}

StandInfo MacNetCycler::identify() {
  const auto r = client_.system_info();
  if (!r.ok()) fail("system information (1,2)", r.status, r.message);
  if (r.value.test_channels <= channel_) {
    throw DeviceError(fmt::format("cycler {}", client_.uri()),
                      fmt::format("it has {} test channel(s); the experiment uses channel {}", r.value.test_channels,
                                  channel_ + 1));
  }
  // Aux inputs are counted per system; this channel needs its own set.
  const auto aux = client_.aux_readings(channel_);
  if (!aux.ok()) fail("auxiliary readings (4,4)", aux.status, aux.message);
  StandInfo info;
  info.system_id = r.value.system_id;
  info.test_channels = r.value.test_channels;
  info.aux_channels = static_cast<int>(aux.value.values.size());
  return info;
}

void MacNetCycler::make_channel_idle() {
  const auto ch = client_.channel_readings(channel_);
  if (!ch.ok()) fail("channel readings (4,7)", ch.status, ch.message);
  if (ch.value.stat == 0) return;
  std::string done;
  if (ch.value.stat == kStatActive) {
    const auto s = client_.suspend(channel_);
    // Result 2: it ended between the reading and the suspend; the reset follows.
    if (!s.ok() && !(s.status == macnet::CallStatus::kRejected && s.result_code == 2)) {
      fail(fmt::format("the channel was found active (Stat 2, RF1 {}); suspend (6,3)", ch.value.rf1), s.status,
           s.message);
    }
    done = "suspended (6,3), ";
  }
  const auto r = client_.reset(channel_);
  if (!r.ok()) {
    fail(fmt::format("the channel was found {} (Stat {}, RF2 {}); reset (6,5)", stat_name(ch.value.stat), ch.value.stat,
                     ch.value.rf2),
         r.status, r.message);
  }
  const auto after = client_.channel_readings(channel_);
  if (!after.ok()) fail("channel readings (4,7) after the reset", after.status, after.message);
  if (after.value.stat != 0) {
    throw DeviceError(fmt::format("cycler {} channel {}", client_.uri(), channel_ + 1),
                      fmt::format("found {} (Stat {}, RF2 {}), reset (6,5), and it is still Stat {} (RF2 {}); clear "
                                  "the channel on the tester",
                                  stat_name(ch.value.stat), ch.value.stat, ch.value.rf2, after.value.stat,
                                  after.value.rf2));
  }
  started_ = false;
  if (note_) {
    note_(fmt::format("found channel {} {} (Stat {}, RF1 {}, RF2 {}, TestTime {:.1f} s): {}reset (6,5); now available",
                      channel_ + 1, stat_name(ch.value.stat), ch.value.stat, ch.value.rf1, ch.value.rf2,
                      ch.value.test_time_s, done));
  }
}

macnet::SafetyLimits macnet_limits(const CyclerLimits& limits) {
  macnet::SafetyLimits l;
  l.v_safe_max_v = limits.v_max_v;
  l.v_safe_min_v = limits.v_min_v;
  l.i_safe_chg_a = limits.i_max_charge_a;
  l.i_safe_dis_a = limits.i_max_discharge_a;
  l.p_bat_safe_chg_w = limits.v_max_v * limits.i_max_charge_a;
  l.p_bat_safe_dis_w = limits.v_max_v * limits.i_max_discharge_a;
  return l;
}

std::string limits_not_taken(const macnet::SafetyLimits& asked, const macnet::SafetyLimits& echoed) {
  // The tester echoes what it took: a limit it did not take protects nothing,
  // so every field must come back as sent.
  std::vector<std::pair<const char*, double>> sent;
  macnet::visit_fields(asked, [&](const char* key, double v) { sent.emplace_back(key, v); });
  std::string differ;
  std::size_t i = 0;
  macnet::visit_fields(echoed, [&](const char*, double got) {
    const auto& [key, want] = sent[i++];
    const char* unit = key[0] == 'V' ? "V" : key[0] == 'I' ? "A" : "W";
    if (!(std::abs(got - want) <= 1e-6 * std::max(1.0, std::abs(want)))) {
      if (!differ.empty()) differ += "; ";
      differ += fmt::format("{} asked {:g} {}, echoed {:g} {}", key, want, unit, got, unit);
    }
  });
  return differ;
}

void MacNetCycler::program_limits(const CyclerLimits& limits) {
  make_channel_idle();
  const macnet::SafetyLimits l = macnet_limits(limits);
  const auto r = client_.set_safety_limits(channel_, l);
  if (!r.ok()) fail("safety limits (6,10)", r.status, r.message);
  if (const std::string differ = limits_not_taken(l, r.value); !differ.empty()) {
    throw DeviceError(fmt::format("cycler {} channel {}", client_.uri(), channel_ + 1),
                      fmt::format("safety limits (6,10) not taken as sent: {}", differ));
  }
}

DirectStart MacNetCycler::start_direct(double current_a) {
  const bool again = started_;
  if (again) {
    const auto ch = client_.channel_readings(channel_);
    if (!ch.ok()) fail("channel readings (4,7)", ch.status, ch.message);
    if (ch.value.stat == kStatActive) return DirectStart::kStillRunning;  // the next (6,8) carries on
    if (ch.value.stat == 3) {
      const auto r = client_.resume(channel_);
      if (!r.ok()) fail("resume (6,4)", r.status, r.message);
      return DirectStart::kResumedFromSuspended;
    }
    // Ended meanwhile (a limit, or reset on the tester): start anew below.
  }
  macnet::DirectModeStart start;
  start.test_name = "hilstand";
  start.current_a = std::abs(current_a);
  start.mode = direction(current_a);
  start.data_time_s = 0;
  const auto r = client_.start_direct_mode(channel_, start);
  if (!r.ok()) fail("start direct mode (6,7)", r.status, r.message);
  started_ = true;
  return again ? DirectStart::kRestarted : DirectStart::kStarted;
}

SetPointResult MacNetCycler::set_current(double current_a) {
  macnet::SetPoint sp;
  sp.current_a = std::abs(current_a);
  sp.mode = direction(current_a);
  return set_point_taken(client_.set_direct_output(channel_, sp), current_a);
}

SetPointResult MacNetCycler::set_point_taken(macnet::CallResult<int> r, double current_a, bool retry) {
  macnet::SetPoint sp;
  sp.current_a = std::abs(current_a);
  sp.mode = direction(current_a);
  if (r.status == macnet::CallStatus::kThrottled && real_time_ && retry) {
    // A tick that started a little early after a late one: wait the few
    // milliseconds the cycler's 100 ms rule asks rather than drop the set point.
    std::this_thread::sleep_until(client_.next_set_point_time(channel_));
    r = client_.set_direct_output(channel_, sp);
  }
  if (r.status == macnet::CallStatus::kTooFast && real_time_ && retry) {
    // The cycler counts 10 ms ticks: jitter on the link can make 100 ms look
    // like 9 ticks. One tick later the set point is welcome (and still counted).
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    r = client_.set_direct_output(channel_, sp);
  }
  switch (r.status) {
    case macnet::CallStatus::kOk: return SetPointResult::kOk;
    case macnet::CallStatus::kTooFast:
    case macnet::CallStatus::kThrottled: return SetPointResult::kTooFast;
    // The Result code says why (4 direct mode not active, 2 channel not
    // active...), so it goes into the message rather than a bare "rejected".
    case macnet::CallStatus::kRejected: fail(fmt::format("set point {:.3f} A (6,8)", current_a), r.status, r.message);
    default: fail("set direct-mode output (6,8)", r.status, r.message);
  }
}

StandReading MacNetCycler::read() {
  const auto [ch, aux] = client_.readings_and_aux(channel_);  // one round trip
  return reading_from(ch, aux);
}

StandReading MacNetCycler::reading_from(const macnet::CallResult<macnet::ChannelReadings>& ch,
                                        const macnet::CallResult<macnet::AuxReadings>& aux) const {
  if (!ch.ok()) fail("channel readings (4,7)", ch.status, ch.message);
  if (!aux.ok()) fail("auxiliary readings (4,4)", aux.status, aux.message);
  if (aux.value.values.size() < packs_ + 1) {
    throw DeviceError(fmt::format("cycler {} channel {}", client_.uri(), channel_ + 1),
                      fmt::format("(4,4) returned {} aux values; {} expected", aux.value.values.size(), packs_ + 1));
  }
  StandReading s;
  s.test_time_s = ch.value.test_time_s;
  s.cycler_current_a = -ch.value.current_a;  // Maccor reports discharge as negative
  s.string_voltage_v = ch.value.voltage_v;
  s.pack_voltage_v.assign(aux.value.values.begin(), aux.value.values.begin() + static_cast<long>(packs_));
  s.battery_current_a = aux.value.values[packs_];
  s.cycler_step = CyclerStep{.step = ch.value.step,
                             .cycle = ch.value.cycle,
                             .step_time_s = ch.value.step_time_s,
                             .capacity_ah = std::abs(ch.value.capacity_ah)};
  if (ch.value.stat != kStatActive) {
    s.status = is_voltage_end(ch.value.rf2)                                    ? ChannelStatus::kEndedAtVoltageLimit
               : ch.value.stat == 4 && ch.value.rf2 == macnet::rf2::kNormalEnd ? ChannelStatus::kEndedNormally
                                                                               : ChannelStatus::kEnded;
    s.status_detail = fmt::format("Stat {}, RF1 {}, RF2 {}", ch.value.stat, ch.value.rf1, ch.value.rf2);
  }
  return s;
}

void MacNetTickLink::carry(const std::vector<TickCall*>& calls) {
  std::vector<std::pair<int, macnet::SetPoint>> set_points;
  std::vector<std::pair<TickCall*, MacNetCycler*>> sets, reads;
  std::vector<int> read_channels;
  for (TickCall* c : calls) {
    auto* cycler = dynamic_cast<MacNetCycler*>(c->cycler);
    if (!cycler) {
      c->error = std::make_exception_ptr(std::logic_error("MacNetTickLink: a call for a cycler not on MacNet"));
      continue;
    }
    if (c->kind == TickCall::Kind::kSetCurrent) {
      macnet::SetPoint sp;
      sp.current_a = std::abs(c->current_a);
      sp.mode = direction(c->current_a);
      set_points.emplace_back(cycler->channel(), sp);
      sets.emplace_back(c, cycler);
    } else if (c->kind == TickCall::Kind::kRead) {
      read_channels.push_back(cycler->channel());
      reads.emplace_back(c, cycler);
    }
  }
  if (!sets.empty()) {
    auto replies = client_.set_direct_output_many(set_points);
    // In real time a set point refused for coming too soon (the client's 100 ms
    // rule, kThrottled, or the cycler's 10 ms ticks, kTooFast) is sent again
    // once it may go, as set_current does for one channel: here all of them
    // after one wait, in one more batch, rather than a wait and a round trip each.
    std::vector<std::size_t> again;
    auto wait_until = std::chrono::steady_clock::now();
    for (std::size_t k = 0; k < sets.size(); ++k) {
      const auto status = replies[k].status;
      if (!sets[k].second->real_time() ||
          (status != macnet::CallStatus::kThrottled && status != macnet::CallStatus::kTooFast)) {
        continue;
      }
      again.push_back(k);
      const auto when = status == macnet::CallStatus::kThrottled
                            ? client_.next_set_point_time(set_points[k].first)
                            : std::chrono::steady_clock::now() + std::chrono::milliseconds(10);
      wait_until = std::max(wait_until, when);
    }
    if (!again.empty()) {
      std::this_thread::sleep_until(wait_until);
      std::vector<std::pair<int, macnet::SetPoint>> retry;
      for (std::size_t k : again) retry.push_back(set_points[k]);
      auto second = client_.set_direct_output_many(retry);
      for (std::size_t j = 0; j < again.size(); ++j) replies[again[j]] = std::move(second[j]);
    }
    for (std::size_t k = 0; k < sets.size(); ++k) {
      try {
        sets[k].first->set_result =
            sets[k].second->set_point_taken(std::move(replies[k]), sets[k].first->current_a, /*retry=*/false);
      } catch (...) {
        sets[k].first->error = std::current_exception();
      }
    }
  }
  if (!reads.empty()) {
    const auto replies = client_.readings_and_aux_many(read_channels);
    for (std::size_t k = 0; k < reads.size(); ++k) {
      try {
        reads[k].first->reading = reads[k].second->reading_from(replies[k].first, replies[k].second);
      } catch (...) {
        reads[k].first->error = std::current_exception();
      }
    }
  }
}

void MacNetCycler::output_off() {
  const auto r = client_.suspend(channel_);
  // Result 2, channel not active: the cycler has already ended the test
  // (its own limit or watchdog), so the output is off.
  const bool off = r.ok() || (r.status == macnet::CallStatus::kRejected && r.result_code == 2);
  if (!off) fail("suspend (6,3)", r.status, r.message);
  const auto reset = client_.reset(channel_);
  if (!reset.ok()) {
    fail("the output is off, but reset (6,5) failed, so the next (6,7) on this channel will be refused", reset.status,
         reset.message);
  }
  started_ = false;
}

WaveformFiles waveform_files(const WaveformPlay& play, const macnet::WaveformLimits& limits) {
  macnet::WaveformEnds ends;
  ends.discharge_end_v = play.string_end_min_v;
  ends.charge_end_v = play.string_end_max_v;
  ends.discharge_limit_v = play.string_limit_min_v;
  ends.charge_limit_v = play.string_limit_max_v;
  ends.report_s = play.tick_s;
  // A profile read from a waveform file goes as it is; any other is written from its currents.
  const auto rows = play.rows.empty() ? macnet::waveform_rows(play.current_a, play.tick_s, ends) : play.rows;
  WaveformFiles f;
  f.mwf = macnet::format_waveform(rows);
  f.name = macnet::waveform_name(f.mwf);
  f.procedure = macnet::format_procedure(f.name);
  f.rows = rows.size();
  f.duration_s = macnet::waveform_duration_s(rows);
  f.problems = macnet::check_waveform(rows, f.name, limits);
  return f;
}

namespace {

void write_file(const std::filesystem::path& path, const std::string& text) {
  std::filesystem::create_directories(path.parent_path());
  const auto tmp = path.string() + ".part";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.close();
    if (!out) throw std::runtime_error(fmt::format("could not write {}", tmp));
  }
  std::filesystem::rename(tmp, path);  // a tester never reads half a file
}

}  // namespace

std::string MacNetCycler::deliver(const std::vector<TesterFile>& files) {
  const std::string device = fmt::format("cycler {} channel {}", client_.uri(), channel_ + 1);
  switch (delivery_.kind) {
    case WaveformDelivery::Kind::kSimUpload: {
      // In parts well under the link's frame limit (a request is at most 64 KiB).
      constexpr std::size_t kPartBytes = 32 * 1024;
      for (const TesterFile& f : files) {
        std::size_t offset = 0;
        do {
          const std::string part = f.text->substr(offset, kPartBytes);
          const bool final = offset + part.size() >= f.text->size();
          const auto r = client_.call(
              "hilstand.sim", macnet::Json{{"Upload",
                                            {{"Kind", f.kind}, {"Name", f.name}, {"Text", part}, {"Offset", offset},
                                             {"Final", final}}}});
          if (!r.ok()) {
            throw DeviceError(device, fmt::format("upload of the {} {}: {} ({})", f.kind, f.name,
                                                  macnet::to_string(r.status), r.message),
                              link_problem(r.status));
          }
          offset += part.size();
        } while (offset < f.text->size());
      }
      return "uploaded to the simulated tester";
    }
    case WaveformDelivery::Kind::kShare:
    case WaveformDelivery::Kind::kOperator: {
      const std::filesystem::path root(delivery_.dir);
      const bool share = delivery_.kind == WaveformDelivery::Kind::kShare;
      std::vector<std::string> written;
      try {
        for (const TesterFile& f : files) {
          const auto path = (share ? root / f.folder : root) / (f.name + f.extension);
          write_file(path, *f.text);
          written.push_back(path.string());
        }
      } catch (const std::exception& e) {
        throw DeviceError(device, fmt::format("the files for the tester could not be written to {}: {}", root.string(),
                                              e.what()));
      }
      return share ? fmt::format("copied to the tester's Maccor folder {} ({})", root.string(), fmt::join(written, ", "))
                   : fmt::format("written to {} for the operator", fmt::join(written, " and "));
    }
  }
  return {};
}

WaveformStarted MacNetCycler::start_test(WaveformStarted started, const std::vector<TesterFile>& files,
                                         std::string_view comment) {
  const std::string device = fmt::format("cycler {} channel {}", client_.uri(), channel_ + 1);
  if (started_) {
    const auto ch = client_.channel_readings(channel_);
    if (!ch.ok()) fail("channel readings (4,7)", ch.status, ch.message);
    started.resumed = true;
    // Ended or suspended meanwhile: the run reads why and ends; nothing is
    // restarted half-way through a test.
    started.delivery = ch.value.stat == kStatActive ? "still running on the cycler"
                                                    : fmt::format("the test is no longer active (Stat {})", ch.value.stat);
    return started;
  }
  started.delivery = deliver(files);
  macnet::Json start = {{"TestName", "hilstand"}, {"ProcName", started.name}, {"Comment", comment},
                        {"Crate", 1}, {"ChamberNum", 0}, {"StartCycle", 0}, {"TotCycles", 0}, {"Mass", 1},
                        {"VGain", 0}, {"AbsTRepAlign", 0}, {"ParallelR", 0}, {"VDivHiR", 0}, {"VDivLoR", 0}};
  const auto r = client_.macnet(6, 2, channel_, start);
  if (!r.ok()) {
    std::string hint;
    if (r.status == macnet::CallStatus::kRejected && delivery_.kind == WaveformDelivery::Kind::kOperator) {
      std::string copies;
      for (const TesterFile& f : files) {
        copies += fmt::format("{}{}{} to C:\\Maccor\\{}", copies.empty() ? "" : " and ", f.name, f.extension, f.folder);
      }
      hint = fmt::format("; the files were {}: copy {} on the tester (or set [stand] waveform_dir to where that "
                         "folder is mounted), then run again",
                         started.delivery, copies);
    }
    throw DeviceError(device, fmt::format("start test with procedure {} (6,2): {} ({}){}", started.name,
                                          macnet::to_string(r.status), r.message, hint),
                      link_problem(r.status));
  }
  started_ = true;
  return started;
}

WaveformStarted MacNetCycler::start_waveform(const WaveformPlay& play) {
  const std::string device = fmt::format("cycler {} channel {}", client_.uri(), channel_ + 1);
  const WaveformFiles files = waveform_files(play, delivery_.limits);
  if (!files.problems.empty()) {
    throw DeviceError(device, fmt::format("the cycler would refuse waveform {}: {}", files.name,
                                          fmt::join(files.problems, "; ")));
  }
  return start_test({files.name, files.rows, files.duration_s, {}, false},
                    {{"waveform", "WAVEFORM", files.name, ".MWF", &files.mwf},
                     {"procedure", "Procedur", files.name, ".000", &files.procedure}},
                    "hilstand waveform replay");
}

WaveformStarted MacNetCycler::start_procedure(const ProcedureDelivery& procedure) {
  return start_test({procedure.name, 0, 0, {}, false}, {{"procedure", "Procedur", procedure.name, ".000", &procedure.text}},
                    "hilstand procedure run");
}

bool MacNetCycler::reconnect() { return client_.connect().status == transport::IoStatus::kOk; }

void RelayParasiticLoad::connect(double resistance_ohm) {
  const auto r = bank_.set_resistance(resistance_ohm);
  if (!r.ok()) {
    throw DeviceError("relay bank", r.message, r.status == relay::LoadStatus::kLinkDown);
  }
}

void RelayParasiticLoad::open_all() {
  const auto r = bank_.open_all();
  if (!r.ok()) throw DeviceError("relay bank", r.message, r.status == relay::LoadStatus::kLinkDown);
}

std::chrono::nanoseconds SimVirtualPacer::wait_for_tick(long /*tick*/) {
  const double dt_s = std::chrono::duration<double>(period_).count();
  const auto r = client_.call("hilstand.sim", macnet::Json{{"Advance_s", dt_s}});
  if (!r.ok()) {
    throw DeviceError(fmt::format("simulator {}", client_.uri()),
                      fmt::format("advance virtual time: {} ({})", macnet::to_string(r.status), r.message),
                      link_problem(r.status));
  }
  clock_.advance(period_);
  return std::chrono::nanoseconds(0);
}

}  // namespace hilstand
