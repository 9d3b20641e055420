#include "model/mwf_profile.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "common/error.h"
#include "model/battery_string.h"

namespace hilstand {
namespace {

constexpr double kEpsilonS = 1e-9;  // as the simulated cycler's row clock

void widen(double v, bool& first, double& lo, double& hi) {
  lo = first ? v : std::min(lo, v);
  hi = first ? v : std::max(hi, v);
  first = false;
}

}  // namespace

WaveformSummary summarize_waveform(const std::vector<mwf::WaveformRow>& rows, double tick_s) {
  WaveformSummary s;
  s.rows = rows.size();
  bool first_i = true, first_p = true;
  double t = 0;
  for (const auto& r : rows) {
    (r.state == 'C' ? s.charge_rows : r.state == 'D' ? s.discharge_rows : s.rest_rows)++;
    t += r.duration_s;
    const double ticks = t / tick_s;
    if (std::abs(ticks - std::round(ticks)) > 1e-6) ++s.off_tick_rows;
    if (r.limit_mode == 'I' || r.limit_mode == 'P' || r.limit_mode == 'R') ++s.limited_rows;
    if (r.end_mode != mwf::kEmpty) ++s.end_rows;
    if (r.control == 'P') {
      ++s.power_rows;
      widen(r.signed_value(), first_p, s.min_power_w, s.max_power_w);
    } else {
      ++s.current_rows;
      widen(r.signed_value(), first_i, s.min_current_a, s.max_current_a);
    }
  }
  s.duration_s = t;
  return s;
}

WaveformProfile waveform_profile(const std::string& path, std::vector<mwf::WaveformRow> rows,
                                 const std::vector<BatteryParams>& packs, double soc0, double tick_s) {
  WaveformProfile out;
  out.summary = summarize_waveform(rows, tick_s);
  if (rows.empty()) throw InputError(path, 0, "the waveform has no rows");
  std::vector<double> row_end_s;
  double t_end = 0;
  for (const auto& r : rows) row_end_s.push_back(t_end += r.duration_s);
  if (!(t_end / tick_s <= 1e8)) {
    throw InputError(path, 0, fmt::format("the waveform lasts {:g} s: more than 10^8 ticks of {:g} s to replay", t_end,
                                          tick_s));
  }
  const long n = std::max(1L, std::lround(t_end / tick_s));
  BatteryString string(packs, soc0);
  LoadProfile& p = out.profile;
  p.path = path;
  p.kind = LoadProfile::Kind::kCurrent;
  p.time_s.reserve(static_cast<std::size_t>(n) + 1);
  p.value.reserve(static_cast<std::size_t>(n) + 1);
  std::size_t row = 0;
  for (long k = 0; k <= n; ++k) {
    const double t = static_cast<double>(k) * tick_s;
    // The row in force at the tick's start, as the simulated cycler seeks it.
    while (row + 1 < rows.size() && t + kEpsilonS >= row_end_s[row]) ++row;
    const mwf::WaveformRow& r = rows[row];
    const double v = string.voltage_v();
    const double i_a = r.current_a(v);
    if (std::abs(i_a - r.signed_value()) > 1e-12 && r.control == 'I') ++out.converted_ticks;
    if (r.control == 'P' && r.state != 'R') ++out.converted_ticks;
    p.time_s.push_back(t);
    p.value.push_back(i_a);
    out.min_current_a = k == 0 ? i_a : std::min(out.min_current_a, i_a);
    out.max_current_a = k == 0 ? i_a : std::max(out.max_current_a, i_a);
    if (k < n) string.step(i_a, BatteryString::kOpen, tick_s);
  }
  const WaveformSummary& s = out.summary;
  std::string how = fmt::format("{} rows, {:.1f} s, replayed in direct mode as a current every {:g} s", s.rows,
                                s.duration_s, tick_s);
  if (s.power_rows > 0 || s.limited_rows > 0) {
    how += fmt::format("; {} power row{} and {} row{} with a current, power or resistance limit are converted to "
                       "current along the modelled string ({} pack{} from SOC {:g}, i = P / V_string at each tick's "
                       "start): {} of {} ticks differ from the rows' own values",
                       s.power_rows, s.power_rows == 1 ? "" : "s", s.limited_rows, s.limited_rows == 1 ? "" : "s",
                       packs.size(), packs.size() == 1 ? "" : "s", soc0, out.converted_ticks, n + 1);
  }
  if (s.off_tick_rows > 0) {
    how += fmt::format("; {} row{} end between ticks (each tick holds the row in force at its start)", s.off_tick_rows,
                       s.off_tick_rows == 1 ? "" : "s");
  }
  if (s.end_rows > 0) how += "; the rows' voltage end conditions are the experiment's [safety] cut-offs in direct mode";
  out.conversion = how;
  p.waveform_conversion = how;
  p.waveform = std::move(rows);
  return out;
}

WaveformProfile load_waveform_profile(const std::string& path, std::string_view text,
                                      const std::vector<BatteryParams>& packs, double soc0, double tick_s) {
  mwf::ParsedWaveform w = mwf::parse_waveform(text);
  if (!w.ok()) {
    std::string message = fmt::format("{}: a Maccor waveform hilstand cannot play ({} problem{}):", path,
                                      w.errors.size(), w.errors.size() == 1 ? "" : "s");
    for (std::size_t i = 0; i < w.errors.size() && i < 10; ++i) message += "\n  " + path + ": " + w.errors[i];
    if (w.errors.size() > 10) message += fmt::format("\n  ... and {} more", w.errors.size() - 10);
    throw InputError(message);
  }
  return waveform_profile(path, std::move(w.rows), packs, soc0, tick_s);
}

}  // namespace hilstand
