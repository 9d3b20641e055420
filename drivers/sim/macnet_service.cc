#include "sim/macnet_service.h"

#include <fmt/chrono.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/version.h"
#include "maccor/execution.h"

namespace hilstand::sim {
namespace {

using macnet::Json;
using macnet::Reply;
using macnet::RpcError;
namespace code = macnet::rpc_code;

struct ParamError {
  RpcError error;
};

RpcError invalid(std::string message) { return {code::kInvalidParams, std::move(message), {}}; }

// Reads an optional number; a present key of the wrong type is an error.
double number(const Json& p, const char* key, double absent) {
  auto it = p.find(key);
  if (it == p.end() || it->is_null()) return absent;
  if (!it->is_number()) throw ParamError{invalid(fmt::format("Invalid {}: must be a number", key))};
  return it->get<double>();
}

double required_number(const Json& p, const char* key) {
  if (!p.contains(key)) throw ParamError{invalid(fmt::format("Missing key {}", key))};
  return number(p, key, 0);
}

// ChMode is a letter ("D") or, as the manual also allows, its code (68).
char ch_mode(const Json& p) {
  auto it = p.find("ChMode");
  if (it == p.end()) throw ParamError{invalid("Missing key ChMode")};
  if (it->is_string() && it->get<std::string>().size() == 1) return it->get<std::string>()[0];
  if (it->is_number_integer()) return static_cast<char>(it->get<int>());
  throw ParamError{invalid("Invalid ChMode: must be \"C\", \"D\" or \"R\"")};
}

DirectSetpoint setpoint(const Json& p) {
  DirectSetpoint sp;
  sp.current_a = required_number(p, "Current");
  sp.voltage_v = number(p, "Voltage", DirectSetpoint::kAbsent);
  sp.power_w = number(p, "Power", DirectSetpoint::kAbsent);
  sp.resistance_ohm = number(p, "Resistance", DirectSetpoint::kAbsent);
  sp.current_range = static_cast<int>(number(p, "CurrentRange", 1));
  sp.mode = ch_mode(p);
  return sp;
}

// FClass, FNum and Chan echo the request, as a Maccor does.
Json header(const macnet::Function& f) {
  Json r = {{"FClass", f.fclass}, {"FNum", f.fnum}};
  if (f.chan) r["Chan"] = *f.chan;
  return r;
}

}  // namespace

std::string MacNetService::tester_time(double rig_time_s) const {
  const auto t = options_.tester_epoch + std::chrono::seconds(static_cast<std::int64_t>(std::floor(rig_time_s)));
  const std::time_t tt = std::chrono::system_clock::to_time_t(t);
  std::tm tm{};
  gmtime_r(&tt, &tm);
  return fmt::format("{:%Y-%m-%dT%H:%M:%S}", tm);
}

Reply MacNetService::handle(const macnet::Request& request, WallClock::time_point wall_now) {
  try {
    if (request.method == "MacNet") {
      Reply reply = macnet(request, wall_now);
      // A MacNet server that does not echo ids (foreign_id): its own count instead.
      if (reply.result && rig_.faults().cycler_misbehaves(FaultKind::kForeignId, wall_now)) {
        reply.id = Json(kForeignIdBase + ++foreign_ids_sent_);
      }
      return reply;
    }
    if (request.method == kSimMethod) return sim(request, wall_now);
    return {request.id, std::nullopt,
            RpcError{code::kMethodNotFound, fmt::format("Method not found: {}", request.method), {}}};
  } catch (const ParamError& e) {
    return {request.id, std::nullopt, e.error};
  }
}

SimChannel& MacNetService::channel_of(const macnet::Function& f) {
  if (!f.chan) throw ParamError{invalid("Missing key Chan")};
  if (*f.chan < 0 || static_cast<std::size_t>(*f.chan) >= rig_.channel_count()) {
    throw ParamError{invalid(
        fmt::format("Invalid Chan {}: this cycler has channels 0..{}", *f.chan, rig_.channel_count() - 1))};
  }
  return rig_.channel(static_cast<std::size_t>(*f.chan));
}

bool MacNetService::system_function(const macnet::Function& f, Json& r) {
  if (f.fnum == 1) {
    r["Version"] = fmt::format("hilstand-sim {}", kVersion);
    return true;
  }
  if (f.fnum != 2) return false;
  std::size_t aux = 0;
  for (std::size_t c = 0; c < rig_.channel_count(); ++c) aux += rig_.channel(c).aux_values().size();
  r["SystemID"] = rig_.config().system_id;
  r["SystemType"] = 0;  // a lab system: direct mode is allowed
  r["ControllerBoards"] = 1;
  r["TestChannels"] = rig_.channel_count();
  r["AuxBoards"] = 1;
  r["AuxChannels"] = aux;
  return true;
}

bool MacNetService::reading_function(const macnet::Function& f, const Json& p, Json& r, WallClock::time_point wall_now) {
  if (f.fnum == 1) {
    // Status of Len channels from Chan (default: all of them).
    const int first = f.chan.value_or(0);
    const int len = static_cast<int>(number(p, "Len", static_cast<double>(rig_.channel_count()) - first));
    if (first < 0 || len < 0 || static_cast<std::size_t>(first + len) > rig_.channel_count()) {
      throw ParamError{invalid(fmt::format("Invalid Chan/Len {}/{}: this cycler has channels 0..{}", first, len,
                                           rig_.channel_count() - 1))};
    }
    Json list = Json::array();
    for (int c = first; c < first + len; ++c) {
      const auto rd = rig_.channel(static_cast<std::size_t>(c)).readings();
      list.push_back({{"Chan", c}, {"RF1", rd.rf1}, {"RF2", rd.rf2}, {"Stat", rd.stat}});
    }
    r["Len"] = len;
    r["Status"] = list;
  } else if (f.fnum == 4) {
    auto aux = channel_of(f).aux_values();
    for (std::size_t k = 0; k + 1 < aux.size(); ++k) {
      if (const auto v = rig_.faults().aux_voltage(k, wall_now)) aux[k] = *v;
    }
    r["Len"] = aux.size();
    r["AuxValues"] = aux;
  } else if (f.fnum == 7) {
    const auto rd = channel_of(f).readings();
    macnet::visit_fields(rd, [&](const char* key, const auto& value) { r[key] = value; });
    r["TesterTime"] = tester_time(rig_.clock_s());
  } else {
    return false;
  }
  return true;
}

int MacNetService::start_test(SimChannel& ch, const Json& p, double now_s, WallClock::time_point wall_now) {
  // Start a test with a procedure from the tester's folder (uploaded here
  // with "hilstand.sim" Upload): a procedure of steps is executed step
  // by step, a one-step FastWave procedure plays its waveform.
  auto name = p.find("TestName");
  auto proc = p.find("ProcName");
  if (name == p.end() || !name->is_string()) throw ParamError{invalid("Missing key TestName (a string)")};
  if (proc == p.end() || !proc->is_string()) throw ParamError{invalid("Missing key ProcName (a string)")};
  const auto* rows = find_procedure(proc->get<std::string>());
  if (const auto steps = step_procedures_.find(proc->get<std::string>()); steps != step_procedures_.end()) {
    for (const auto& [step, entry] : rig_.faults().ignored_ends(wall_now)) ch.ignore_end(step, entry);
    return ch.start_procedure(steps->second, name->get<std::string>(), now_s);
  }
  return rows ? ch.start_waveform(*rows, name->get<std::string>(), now_s) : macnet::procedure_result::kNoProcedure;
}

bool MacNetService::control_function(const macnet::Function& f, const Json& p, Json& r, WallClock::time_point wall_now) {
  SimChannel& ch = channel_of(f);
  const double now_s = rig_.clock_s();
  switch (f.fnum) {
    case 2: r["Result"] = start_test(ch, p, now_s, wall_now); break;
    case 3: r["Result"] = ch.suspend(now_s); break;
    case 4: r["Result"] = ch.resume(now_s); break;
    case 5: r["Result"] = ch.reset(); break;
    case 7: {
      auto name = p.find("TestName");
      if (name == p.end() || !name->is_string()) throw ParamError{invalid("Missing key TestName (a string)")};
      r["Result"] = ch.start_direct(setpoint(p), name->get<std::string>(), now_s);
      break;
    }
    case 8: {
      const DirectSetpoint sp = setpoint(p);
      if (rig_.faults().cycler_misbehaves(FaultKind::kThrottle, wall_now)) {
        r["Result"] = direct_result::kTooFast;
      } else if (rig_.faults().cycler_misbehaves(FaultKind::kIgnoreSetpoint, wall_now)) {
        // Taken as far as the wire says, but the output keeps the old set point.
        DirectSetpoint kept = ch.setpoint();
        kept.mode = sp.mode;
        r["Result"] = ch.set_direct(kept, now_s);
      } else {
        r["Result"] = ch.set_direct(sp, now_s);
      }
      break;
    }
    case 9: {
      const double var = required_number(p, "VarNum");
      required_number(p, "Value");
      r["Result"] = (var >= 1 && var <= 15) ? 0 : 2;  // VARs are taken and have no effect here
      break;
    }
    case 10: {
      SafetyLimits l;
      const double absent = -1;  // a negative value keeps the previous limit
      macnet::visit_fields(l, [&](const char* key, double& value) { value = number(p, key, absent); });
      const SafetyLimits took = ch.set_safety(l);
      macnet::visit_fields(took, [&](const char* key, double value) { r[key] = value; });
      break;
    }
    default: return false;
  }
  return true;
}

Reply MacNetService::macnet(const macnet::Request& request, WallClock::time_point wall_now) {
  const auto parsed = macnet::parse_function(request.params);
  if (!parsed.ok()) return {request.id, std::nullopt, parsed.error};
  const macnet::Function f = *parsed.value;
  Json r = header(f);
  bool known = false;
  switch (f.fclass) {
    case 1: known = system_function(f, r); break;
    case 4: known = reading_function(f, request.params, r, wall_now); break;
    case 6: known = control_function(f, request.params, r, wall_now); break;
    default: return {request.id, std::nullopt, invalid(fmt::format("Invalid FClass {}", f.fclass))};
  }
  if (!known) {
    return Reply{request.id, std::nullopt, invalid(fmt::format("Invalid FNum {} for FClass {}", f.fnum, f.fclass))};
  }
  return {request.id, r, std::nullopt};
}

Reply MacNetService::sim(const macnet::Request& request, WallClock::time_point wall_now) {
  const Json& p = request.params;
  if (!p.is_object()) throw ParamError{invalid("hilstand.sim params must be an object")};
  for (auto it = p.begin(); it != p.end(); ++it) {
    if (it.key() != "Advance_s" && it.key() != "Fault" && it.key() != "Upload" && it.key() != "Brief" &&
        it.key() != "Renew") {
      throw ParamError{invalid(
          fmt::format("Unknown key {} (hilstand.sim takes Advance_s, Fault, Upload, Renew and Brief)", it.key()))};
    }
  }
  auto brief = p.find("Brief");
  if (brief != p.end() && !brief->is_boolean()) throw ParamError{invalid("Invalid Brief: must be true or false")};
  const bool brief_reply = brief != p.end() && brief->get<bool>();
  if (p.contains("Upload")) {
    Json state = sim_state(wall_now);
    state["Uploaded"] = upload(p["Upload"]);
    return {request.id, state, std::nullopt};
  }
  if (p.contains("Renew")) {
    // A channel made as a fresh simulator with that seed has it (SimRig::renew_channel).
    const Json& rj = p["Renew"];
    if (!rj.is_object()) throw ParamError{invalid("Renew must be an object: {\"Chan\": 0, \"Seed\": 1}")};
    const double chan = required_number(rj, "Chan");
    const double seed = required_number(rj, "Seed");
    if (!(chan >= 0 && chan < static_cast<double>(rig_.channel_count())) || chan != std::floor(chan)) {
      throw ParamError{invalid(fmt::format("Invalid Renew.Chan {}: the rig has channels 0..{}", chan,
                                           rig_.channel_count() - 1))};
    }
    if (!(seed >= 0 && seed <= 9007199254740992.0) || seed != std::floor(seed)) {
      throw ParamError{invalid(fmt::format("Invalid Renew.Seed {}: a non-negative integer", seed))};
    }
    if (!rig_.renew_channel(static_cast<std::size_t>(chan), static_cast<std::uint64_t>(seed))) {
      throw ParamError{invalid(fmt::format("Renew.Chan {}: a test is active on the channel; stop it first", chan))};
    }
  }
  if (p.contains("Advance_s")) {
    if (!options_.virtual_time) {
      throw ParamError{invalid("Advance_s needs virtual time: start hilstand-sim with --virtual-time")};
    }
    const double dt = number(p, "Advance_s", 0);
    if (!(dt >= 0) || dt > kMaxAdvanceS) {
      throw ParamError{invalid(fmt::format("Invalid Advance_s {}: must be within 0..{} s", dt, kMaxAdvanceS))};
    }
    rig_.advance_to(rig_.time_s() + dt, wall_now);
  }
  if (p.contains("Fault")) {
    const Json& fj = p["Fault"];
    if (!fj.is_object()) throw ParamError{invalid("Fault must be an object")};
    FaultConfig fault;
    const std::string kind = fj.value("Kind", std::string());
    const auto k = parse_fault_kind(kind);
    if (!k) {
      throw ParamError{invalid(fmt::format(
          "Invalid Fault.Kind \"{}\": one of drop, stall, delay, garbage, stick_relay, ignore_setpoint, throttle, "
          "aux_voltage, foreign_id, ignore_end, ignore_eload",
          kind))};
    }
    fault.kind = *k;
    const std::string target = fj.value("Target", std::string(*k == FaultKind::kStickRelay ? "relay" : "cycler"));
    if (target != "cycler" && target != "relay") {
      throw ParamError{invalid("Invalid Fault.Target: \"cycler\" or \"relay\"")};
    }
    fault.target = target == "relay" ? FaultTarget::kRelay : FaultTarget::kCycler;
    // At_s is relative to now: "in 2 s" is what a test wants to say.
    fault.at = std::chrono::duration<double>(rig_.clock_s() + number(fj, "At_s", 0));
    fault.duration = std::chrono::duration<double>(number(fj, "Duration_s", 0));
    fault.delay = std::chrono::duration<double>(number(fj, "Delay_s", 0));
    if (fault.kind == FaultKind::kStickRelay) {
      fault.relay = static_cast<int>(number(fj, "Relay", 0));
      if (!rig_.relays().count(fault.relay)) {
        throw ParamError{invalid(fmt::format("Invalid Fault.Relay {}: not a relay of this rig", fault.relay))};
      }
      fault.stuck_closed = fj.value("State", std::string()) == "closed";
    }
    if (fault.kind == FaultKind::kAuxVoltage) {
      fault.pack = static_cast<int>(number(fj, "Pack", 0));
      const std::size_t packs = rig_.channel_count() ? rig_.channel(0).battery().size() : 0;
      if (fault.pack < 1 || static_cast<std::size_t>(fault.pack) > packs) {
        throw ParamError{invalid(fmt::format("Invalid Fault.Pack {}: the strings have packs 1..{}", fault.pack, packs))};
      }
      fault.voltage_v = required_number(fj, "Voltage_V");
    }
    if (fault.kind == FaultKind::kIgnoreEnd) {
      fault.step = static_cast<int>(required_number(fj, "Step"));
      fault.entry = static_cast<int>(required_number(fj, "Entry"));
      if (fault.step < 1 || fault.entry < 1) throw ParamError{invalid("Fault.Step and Fault.Entry are 1-based")};
    }
    if (fault.at.count() < 0 || fault.duration.count() < 0 || fault.delay.count() < 0) {
      throw ParamError{invalid("Fault times cannot be negative")};
    }
    rig_.faults().add(fault);
    rig_.faults().update(rig_.clock_s(), wall_now);
  }
  return {request.id, sim_state(wall_now, brief_reply), std::nullopt};
}

std::string MacNetService::take_procedure(const std::string& name, const std::string& text) {
  maccor::ReadProcedure read = maccor::parse_procedure(name + ".000", text);
  if (!read.ok()) return fmt::format("procedure {} refused: {}", name, read.problems.front().format());
  const bool only_a_waveform = std::all_of(read.procedure->steps.begin(), read.procedure->steps.end(), [](const auto& s) {
    return s.type == maccor::StepType::kFastWave || s.type == maccor::StepType::kEnd;
  });
  if (only_a_waveform) {
    if (macnet::procedure_waveform(text).empty()) return fmt::format("procedure {}: its FastWave step names no waveform", name);
    procedures_[name] = text;
    return {};
  }
  maccor::ExecutionOptions options;
  options.capacity_ah = 1;  // a C-rate is taken in the channel's own capacity when the test starts
  if (const auto refused = maccor::unsupported(*read.procedure, options); !refused.empty()) {
    return fmt::format("procedure {} cannot be executed by this simulator: {}", name, refused.front());
  }
  step_procedures_[name] = std::make_shared<const maccor::ProcedureFile>(std::move(*read.procedure));
  return {};
}

const std::vector<macnet::WaveformRow>* MacNetService::find_procedure(const std::string& name) {
  auto read = [](const std::filesystem::path& path, std::string& text) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return false;
    std::ostringstream s;
    s << in.rdbuf();
    text = s.str();
    return true;
  };
  if (!procedures_.count(name) && !step_procedures_.count(name) && !options_.maccor_dir.empty()) {
    // As a tester does: the procedure and the waveform it names, from its folders.
    const std::filesystem::path root(options_.maccor_dir);
    std::string proc, mwf;
    // A procedure the simulator cannot run is not found, as on a tester.
    if (read(root / "Procedur" / (name + ".000"), proc) && take_procedure(name, proc).empty() &&
        procedures_.count(name)) {
      const std::string wave = macnet::procedure_waveform(proc);
      macnet::ParsedWaveform parsed;
      if (read(root / "WAVEFORM" / (wave + ".MWF"), mwf)) parsed = macnet::parse_waveform(mwf);
      if (!parsed.ok() || parsed.rows.empty()) {  // a tester refuses a waveform it cannot read
        procedures_.erase(name);
        return nullptr;
      }
      waveforms_[wave] = std::move(parsed.rows);
    }
  }
  const auto found = procedures_.find(name);
  if (found == procedures_.end()) return nullptr;
  const auto wave = waveforms_.find(macnet::procedure_waveform(found->second));
  return wave == waveforms_.end() ? nullptr : &wave->second;
}

Json MacNetService::upload(const Json& u) {
  // A file put in the simulated tester's folder: a waveform (.MWF) or a procedure (.000).
  if (!u.is_object()) throw ParamError{invalid("Upload must be an object: {Kind, Name, Text}")};
  const std::string kind = u.value("Kind", std::string());
  const std::string name = u.value("Name", std::string());
  if (!u.contains("Text") || !u["Text"].is_string()) throw ParamError{invalid("Upload.Text must be a string")};
  const macnet::WaveformLimits limits;
  if (name.empty() || name.size() > limits.max_name_chars) {
    throw ParamError{invalid(fmt::format("Invalid Upload.Name \"{}\": 1 to {} characters", name, limits.max_name_chars))};
  }
  // A file comes in parts that fit a request: Offset is where this part goes
  // (0 starts the file anew), Final ends it.
  const double offset = number(u, "Offset", 0);
  const bool final = u.value("Final", true);
  std::string& pending = partial_[kind + "/" + name];
  if (offset == 0) pending.clear();
  if (offset != static_cast<double>(pending.size())) {
    throw ParamError{invalid(fmt::format("Upload {} {}: part at Offset {}, but {} bytes have arrived", kind, name,
                                         offset, pending.size()))};
  }
  pending += u["Text"].get<std::string>();
  if (pending.size() > kMaxUploadBytes) {
    partial_.erase(kind + "/" + name);
    throw ParamError{invalid(fmt::format("Upload {} {}: larger than {} bytes", kind, name, kMaxUploadBytes))};
  }
  if (!final) return {{"Kind", kind}, {"Name", name}, {"Bytes", pending.size()}, {"Final", false}};
  const std::string text = std::move(pending);
  partial_.erase(kind + "/" + name);
  if (kind == "procedure") {
    if (const std::string refused = take_procedure(name, text); !refused.empty()) throw ParamError{invalid(refused)};
  } else if (kind == "waveform") {
    macnet::ParsedWaveform w = macnet::parse_waveform(text);
    if (w.ok()) {
      if (auto problems = macnet::check_waveform(w.rows, name, limits); !problems.empty()) w.errors = problems;
    }
    if (!w.ok()) {
      std::string all;
      for (const auto& e : w.errors) {
        if (!all.empty()) all += "; ";
        all += e;
      }
      throw ParamError{invalid(fmt::format("waveform {} refused: {}", name, all))};
    }
    waveforms_[name] = std::move(w.rows);
  } else {
    throw ParamError{invalid(fmt::format("Invalid Upload.Kind \"{}\": \"waveform\" or \"procedure\"", kind))};
  }
  return {{"Kind", kind}, {"Name", name}, {"Bytes", text.size()}, {"Final", true}};
}

Json MacNetService::sim_state(WallClock::time_point wall_now, bool brief) const {
  Json state = {{"Time_s", rig_.clock_s()}, {"VirtualTime", options_.virtual_time}, {"Faults", rig_.faults().size()}};
  if (!options_.virtual_time) {
    // Only in real time, where they mean something (and so virtual-time replies stay as they were).
    state["LateTicks"] = rig_.late_ticks();
    state["MaxLag_ms"] = rig_.max_lag_s() * 1000.0;
  }
  if (brief) return state;  // a controller stepping many channels needs only the clock
  Json channels = Json::array();
  for (std::size_t c = 0; c < rig_.channel_count(); ++c) {
    const SimChannel& ch = rig_.channel(c);
    Json soc = Json::array(), v = Json::array();
    for (std::size_t k = 0; k < ch.battery().size(); ++k) {
      soc.push_back(ch.battery().pack_soc(k));
      v.push_back(ch.battery().pack_voltage_v(k));
    }
    const double r_p = rig_.parasitic_resistance_ohm(c, wall_now);
    channels.push_back({{"Chan", c},
                        {"Soc", soc},
                        {"PackVoltage_V", v},
                        {"LoadCurrent_A", ch.load_current_a()},
                        {"ParasiticResistance_ohm", std::isfinite(r_p) ? Json(r_p) : Json(nullptr)}});
  }
  Json relays = Json::array();
  for (const auto& [relay, state] : rig_.relays()) {
    relays.push_back({{"Relay", relay},
                      {"Chan", state.channel},
                      {"Resistance_ohm", state.resistance_ohm},
                      {"Commanded", state.commanded_closed},
                      {"Closed", rig_.relay_closed(relay, wall_now)}});
  }
  state["Channels"] = std::move(channels);
  state["Relays"] = std::move(relays);
  return state;
}

}  // namespace hilstand::sim
