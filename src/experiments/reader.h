#pragma once
// The experiment reader's internals (src/experiments only): the Reader every
// section reader shares, the file helpers, and the section readers, each
// declared with the file that defines it.

#include <fmt/format.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "common/error.h"
#include "common/toml_reader.h"
#include "experiments/experiment.h"

namespace hilstand::experiments::detail {

// The file's text, or nothing when it cannot be opened.
inline std::optional<std::string> read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

// The file's bytes, or InputError(path, `cannot_open`) as the loaders say it
// (and `not_a_file` for a directory or a device, when given).
inline std::string read_bytes(const std::string& path, std::string_view cannot_open,
                              std::string_view not_a_file = {}) {
  std::error_code ec;
  if (!not_a_file.empty() && std::filesystem::exists(path, ec) && !std::filesystem::is_regular_file(path, ec)) {
    throw InputError(path, 0, std::string(not_a_file));
  }
  auto text = read_text(path);
  if (!text) throw InputError(path, 0, std::string(cannot_open));
  return std::move(*text);
}

// A loader's message indented under the key that named the file.
inline std::string indent(const std::string& text) {
  std::string out = "  ";
  for (char c : text) {
    out += c;
    if (c == '\n') out += "  ";
  }
  return out;
}

// What every section reader shares: the TOML reader that collects problems,
// the directory paths are relative to, and problems found in other files.
class Reader {
 public:
  Reader(TomlReader& r, const std::string& path) : r_(r), dir_(std::filesystem::path(path).parent_path()) {}

  TomlReader& toml() { return r_; }
  std::vector<Diagnostic>& extra() { return extra_; }

  std::string resolve(const std::string& relative) const {
    const std::filesystem::path p(relative);
    return (p.is_absolute() ? p : dir_ / p).lexically_normal().string();
  }

  // A path key: resolved, and reported when the file does not exist.
  std::optional<std::string> file(const toml::table& t, std::string_view key, std::string_view what,
                                  bool required = true) {
    const auto rel = r_.string(t, key, required);
    if (!rel) return std::nullopt;
    const std::string path = resolve(*rel);
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      r_.error(r_.node(t, key), fmt::format("'{}': {} '{}' does not exist (resolved to {}; paths are relative to "
                                            "the directory of the file that names them)",
                                            key, what, excerpt(*rel), excerpt(path, 200)));
      return std::nullopt;
    }
    return path;
  }

  // A quantity that must satisfy `in_range`, described by `expected` in the message.
  std::optional<double> quantity(const toml::table& t, std::string_view key, Dimension d, bool required,
                                 const std::function<bool(double)>& in_range, std::string_view expected,
                                 std::string_view si_unit) {
    const auto v = r_.quantity(t, key, d, required);
    if (v && !in_range(*v)) {
      r_.error(r_.node(t, key), fmt::format("'{}' = {} {} is out of range: expected {}", key, *v, si_unit, expected));
      return std::nullopt;
    }
    return v;
  }

  std::optional<double> number(const toml::table& t, std::string_view key, bool required,
                               const std::function<bool(double)>& in_range, std::string_view expected) {
    const auto v = r_.number(t, key, required);
    if (v && !in_range(*v)) {
      r_.error(r_.node(t, key), fmt::format("'{}' = {} is out of range: expected {}", key, *v, expected));
      return std::nullopt;
    }
    return v;
  }

 private:
  TomlReader& r_;
  std::filesystem::path dir_;
  std::vector<Diagnostic> extra_;
};

// The experiment file's sections (experiment_sections.cc), each read into e
// with its problems reported; parse_experiment calls them in the order that
// fixes the order of the diagnostics.
void read_header(Reader& rd, const toml::table& root, Experiment& e);
void read_stand(Reader& rd, const toml::table& root, Experiment& e);
void read_battery(Reader& rd, const toml::table& root, Experiment& e);
void read_flight_plan(Reader& rd, const toml::table& root, Experiment& e);
void read_safety(Reader& rd, const toml::table& root, Experiment& e);
void read_prognoser(Reader& rd, const toml::table& root, Experiment& e);
void read_metadata(Reader& rd, const toml::table& root, Experiment& e);
// Each pack's parameters, with its overrides, a physical battery at the
// largest current the run may draw (run after [safety] and the profile).
void check_battery_validity(Reader& rd, const toml::table& root, const Experiment& e);

// The [profile] and [[parasitic]] sections (profile_reader.cc). `profile_ok`:
// the profile (or the procedure) was read without a problem, so the run's
// length is known and the parasitic schedule is checked against it.
void read_profile(Reader& rd, const toml::table& root, Experiment& e, bool& profile_ok);
void read_parasitic(Reader& rd, const toml::table& root, Experiment& e, bool profile_ok);
// The profile's samples against the [safety] current limits; only when profile_ok.
void check_profile_limits(Reader& rd, const toml::table& root, const Experiment& e);

// [profile] procedure, a Maccor procedure the cycler runs on its own
// (maccor_procedure_reader.cc): read_cycler_procedure reads and parses the
// file; check_cycler_procedure, after [battery] and [safety], checks it as
// the tester would and dry-runs it on the packs' model, which gives the run
// its expected length (profile_ok then).
void read_cycler_procedure(Reader& rd, const toml::table& profile, Experiment& e);
void check_cycler_procedure(Reader& rd, const toml::table& root, Experiment& e, bool& profile_ok);

// The [procedure] table (procedure_reader.cc): its steps unrolled into
// e.procedure, each checked against e.safety (read first). `ok`: it was read
// without a problem.
void read_procedure(Reader& rd, const toml::table& root, Experiment& e, bool& ok);

// What the experiment asks of the packs and the cycler that no single key
// shows (physical_check.cc): limits that are not physical for the packs named,
// voltage limits the packs at their initial state already violate, a replayed
// profile that starts before 0 s or steps faster than the cycler's tick.
// Run after everything else is read; `profile_ok`: [profile] current loaded.
void check_physical(Reader& rd, const toml::table& root, const Experiment& e, bool profile_ok);

}  // namespace hilstand::experiments::detail
