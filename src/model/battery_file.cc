#include "model/battery_file.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <fstream>
#include <iterator>

#include "common/error.h"
#include "common/toml_reader.h"

namespace hilstand {
namespace {

struct ParamKey {
  std::string_view key;
  Dimension dimension;
  double BatteryParams::*field;
};

constexpr ParamKey kParamKeys[] = {
    {"q_max", Dimension::kCharge, &BatteryParams::q_max_c},
    {"C_max", Dimension::kCharge, &BatteryParams::C_max_c},
    {"C_b0", Dimension::kCapacitance, &BatteryParams::C_b0_f},
    {"C_b1", Dimension::kCapacitance, &BatteryParams::C_b1_f},
    {"C_b2", Dimension::kCapacitance, &BatteryParams::C_b2_f},
    {"C_b3", Dimension::kCapacitance, &BatteryParams::C_b3_f},
    {"R_s", Dimension::kResistance, &BatteryParams::R_s_ohm},
    {"C_s", Dimension::kCapacitance, &BatteryParams::C_s_f},
    {"R_cp0", Dimension::kResistance, &BatteryParams::R_cp0_ohm},
    {"R_cp1", Dimension::kResistance, &BatteryParams::R_cp1_ohm},
    {"R_cp2", Dimension::kDimensionless, &BatteryParams::R_cp2},
    {"C_cp0", Dimension::kCapacitance, &BatteryParams::C_cp0_f},
    {"C_cp1", Dimension::kCapacitance, &BatteryParams::C_cp1_f},
    {"C_cp2", Dimension::kDimensionless, &BatteryParams::C_cp2},
    {"R_self", Dimension::kResistance, &BatteryParams::R_self_ohm},
};

std::string param_key_list() {
  std::string s;
  for (const auto& k : kParamKeys) {
    if (!s.empty()) s += ", ";
    s += k.key;
  }
  return s;
}

const ParamKey* find_param_key(std::string_view key) {
  for (const auto& k : kParamKeys) {
    if (k.key == key) return &k;
  }
  return nullptr;
}

// Reads [parameters] (all keys required) or [overrides] (any subset).
void read_params(TomlReader& r, const toml::table& t, bool all_required, BatteryParams& out,
                 std::string_view table_name) {
  for (auto&& [k, v] : t) {
    if (!find_param_key(k.str())) {
      r.error(k.source(), fmt::format("unknown key '{}' in [{}] (expected one of: {})", excerpt(k.str()), table_name,
                                      param_key_list()));
    }
  }
  for (const auto& k : kParamKeys) {
    if (auto value = r.quantity(t, k.key, k.dimension, all_required)) out.*(k.field) = *value;
  }
}

// Where in the file a parameter was set, so a physical check can point at it.
const toml::node* param_node(const toml::table& root, std::string_view key) {
  for (std::string_view table : {"overrides", "parameters"}) {
    if (const auto* t = root.get_as<toml::table>(table)) {
      if (const auto* n = t->get(key)) return n;
    }
  }
  return nullptr;
}

bool is_sha256_hex(std::string_view s) {
  return s.size() == 64 && std::all_of(s.begin(), s.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
}

// "YYYY-MM-DDTHH:MM:SSZ", UTC.
bool is_utc_date(std::string_view s) {
  constexpr std::string_view kPattern = "dddd-dd-ddTdd:dd:ddZ";
  if (s.size() != kPattern.size()) return false;
  for (std::size_t k = 0; k < s.size(); ++k) {
    if (kPattern[k] == 'd' ? !(s[k] >= '0' && s[k] <= '9') : s[k] != kPattern[k]) return false;
  }
  return true;
}

std::optional<Provenance> read_provenance(TomlReader& r, const toml::table& root) {
  const auto* t = r.table(root, "provenance", false);
  if (!t) return std::nullopt;
  r.check_keys(*t, {"tool", "hilstand_version", "date_utc", "start", "free", "rmse", "solver", "iterations",
                    "termination", "source"},
               "[provenance]");
  Provenance p;
  p.tool = r.string(*t, "tool").value_or("");
  p.hilstand_version = r.string(*t, "hilstand_version").value_or("");
  p.date_utc = r.string(*t, "date_utc").value_or("");
  if (r.node(*t, "date_utc") && t->get_as<std::string>("date_utc") && !is_utc_date(p.date_utc)) {
    r.error(r.node(*t, "date_utc"), fmt::format("date_utc must be UTC as YYYY-MM-DDTHH:MM:SSZ, not \"{}\"",
                                                excerpt(p.date_utc)));
  }
  p.start = r.string(*t, "start", false).value_or("");
  p.solver = r.string(*t, "solver").value_or("");
  p.termination = r.string(*t, "termination").value_or("");
  if (auto it = r.integer(*t, "iterations")) {
    if (*it < 0) r.error(r.node(*t, "iterations"), "iterations must not be negative");
    p.iterations = *it;
  }
  if (auto rmse = r.quantity(*t, "rmse", Dimension::kVoltage)) {
    if (!(*rmse >= 0)) r.error(r.node(*t, "rmse"), "rmse must not be negative");
    p.rmse_v = *rmse;
  }
  if (const toml::node* free = t->get("free")) {
    const toml::array* list = free->as_array();
    if (!list) r.error(free, "free must be an array of parameter names, e.g. [\"q_max\", \"R_s\"]");
    for (std::size_t k = 0; list && k < list->size(); ++k) {
      const auto* name = (*list)[k].as_string();
      if (!name || !find_param_key(name->get())) {
        r.error(&(*list)[k], fmt::format("free[{}] must be a parameter name (one of: {})", k, param_key_list()));
      } else {
        p.free.push_back(name->get());
      }
    }
  } else {
    r.error(t->source(), "[provenance] is missing 'free' (the parameters the fit changed)");
  }
  const toml::node* sources = t->get("source");
  const toml::array* list = sources ? sources->as_array() : nullptr;
  if (!list || list->empty()) {
    const std::string message = "[provenance] needs at least one [[provenance.source]] (name, source, sha256, rows, rmse)";
    if (sources) {
      r.error(sources, message);
    } else {
      r.error(t->source(), message);
    }
  }
  for (std::size_t k = 0; list && k < list->size(); ++k) {
    const toml::table* s = (*list)[k].as_table();
    if (!s) {
      r.error(&(*list)[k], "each [[provenance.source]] must be a table");
      continue;
    }
    r.check_keys(*s, {"name", "source", "sha256", "rows", "rmse", "initial_soc"}, "[[provenance.source]]");
    ProvenanceSource src;
    src.name = r.string(*s, "name").value_or("");
    src.source = r.string(*s, "source").value_or("");
    src.sha256 = r.string(*s, "sha256").value_or("");
    if (s->get_as<std::string>("sha256") && !is_sha256_hex(src.sha256)) {
      r.error(r.node(*s, "sha256"), fmt::format("sha256 must be 64 lowercase hex digits, not \"{}\"",
                                                excerpt(src.sha256)));
    }
    if (auto rows = r.integer(*s, "rows")) {
      if (*rows < 1) r.error(r.node(*s, "rows"), "rows must be at least 1");
      src.rows = *rows;
    }
    if (auto rmse = r.quantity(*s, "rmse", Dimension::kVoltage)) {
      if (!(*rmse >= 0)) r.error(r.node(*s, "rmse"), "rmse must not be negative");
      src.rmse_v = *rmse;
    }
    if (auto soc = r.number(*s, "initial_soc", false)) {
      if (!(*soc >= 0 && *soc <= 1)) r.error(r.node(*s, "initial_soc"), "initial_soc must be within 0..1");
      src.initial_soc = *soc;
    }
    p.sources.push_back(std::move(src));
  }
  return p;
}

// A TOML basic string.
std::string toml_string(std::string_view s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (c < 0x20 || c == 0x7f) {
          out += fmt::format("\\u{:04X}", c);
        } else {
          out += static_cast<char>(c);
        }
    }
  }
  return out + "\"";
}

// The shortest text that reads back to the same double, always with a '.' or
// an exponent so TOML reads it as a float.
std::string toml_float(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

std::string_view unit_of(Dimension d) {
  switch (d) {
    case Dimension::kCharge: return "C";
    case Dimension::kCapacitance: return "F";
    case Dimension::kResistance: return "ohm";
    default: return "";
  }
}

}  // namespace

std::string format_battery_file(const BatteryFile& file) {
  std::string out;
  out += "[battery]\n";
  out += "name = " + toml_string(file.name) + "\n";
  out += "source = " + toml_string(file.source) + "\n";
  if (!file.kind.empty()) out += "kind = " + toml_string(file.kind) + "\n";
  out += "\n[parameters]\n";
  for (const auto& k : kParamKeys) {
    const double v = file.params.*(k.field);
    if (k.dimension == Dimension::kDimensionless) {
      out += fmt::format("{:<6} = {}\n", k.key, toml_float(v));
    } else {
      out += fmt::format("{:<6} = {{ value = {}, unit = \"{}\" }}\n", k.key, toml_float(v), unit_of(k.dimension));
    }
  }
  if (file.provenance) {
    const Provenance& p = *file.provenance;
    out += "\n# How these parameters were identified (src/model/README.md, \"Provenance\").\n";
    out += "[provenance]\n";
    out += "tool = " + toml_string(p.tool) + "\n";
    out += "hilstand_version = " + toml_string(p.hilstand_version) + "\n";
    out += "date_utc = " + toml_string(p.date_utc) + "\n";
    if (!p.start.empty()) out += "start = " + toml_string(p.start) + "\n";
    out += "free = [";
    for (std::size_t k = 0; k < p.free.size(); ++k) out += (k ? ", " : "") + toml_string(p.free[k]);
    out += "]\n";
    out += fmt::format("rmse = {{ value = {}, unit = \"V\" }}\n", toml_float(p.rmse_v));
    out += "solver = " + toml_string(p.solver) + "\n";
    out += fmt::format("iterations = {}\n", p.iterations);
    out += "termination = " + toml_string(p.termination) + "\n";
    for (const auto& s : p.sources) {
      out += "\n[[provenance.source]]\n";
      out += "name = " + toml_string(s.name) + "\n";
      out += "source = " + toml_string(s.source) + "\n";
      out += "sha256 = " + toml_string(s.sha256) + "\n";
      out += fmt::format("rows = {}\n", s.rows);
      out += fmt::format("rmse = {{ value = {}, unit = \"V\" }}\n", toml_float(s.rmse_v));
      if (s.initial_soc) out += fmt::format("initial_soc = {}\n", toml_float(*s.initial_soc));
    }
  }
  return out;
}

std::vector<std::string> check_params(const BatteryParams& p) {
  std::vector<std::string> problems;
  auto positive = [&](std::string_view key, double v) {
    if (!(v > 0)) problems.push_back(fmt::format("{}: must be positive, is {}", key, v));
  };
  positive("q_max", p.q_max_c);
  positive("C_max", p.C_max_c);
  positive("R_s", p.R_s_ohm);
  positive("C_s", p.C_s_f);
  positive("R_cp0", p.R_cp0_ohm);
  positive("R_self", p.R_self_ohm);
  if (p.C_max_c > p.q_max_c) {
    problems.push_back(fmt::format("C_max: {} C exceeds q_max {} C (q_b would go negative before SOC 0)",
                                   p.C_max_c, p.q_max_c));
  }
  const BatteryModel model(p);
  // Sample SOC 0..1 finely: a cubic and two exponentials cannot hide a sign
  // change between samples 1/1000 apart for any plausible parameter set.
  bool cb_bad = false, ccp_bad = false, rcp_bad = false;
  for (int i = 0; i <= 1000; ++i) {
    const double soc = i / 1000.0;
    if (!cb_bad && !(model.C_b(soc) > 0)) {
      problems.push_back(fmt::format("C_b0..C_b3: C_b must be positive over SOC 0..1, is {} F at SOC {}",
                                     model.C_b(soc), soc));
      cb_bad = true;
    }
    if (!ccp_bad && !(model.C_cp(soc) > 0)) {
      problems.push_back(fmt::format("C_cp0..C_cp2: C_cp must be positive over SOC 0..1, is {} F at SOC {}",
                                     model.C_cp(soc), soc));
      ccp_bad = true;
    }
    if (!rcp_bad && !(model.R_cp(soc) > 0)) {
      problems.push_back(fmt::format("R_cp0..R_cp2: R_cp must be positive over SOC 0..1, is {} ohm at SOC {}",
                                     model.R_cp(soc), soc));
      rcp_bad = true;
    }
  }
  return problems;
}

BatteryParams scale_cell_to_pack(const BatteryParams& cell, double series, double parallel) {
  BatteryParams p = cell;
  const double q = parallel;            // charges add in parallel
  const double c = parallel / series;   // C = q / V
  const double r = series / parallel;   // resistances add in series
  p.q_max_c *= q;
  p.C_max_c *= q;
  p.C_b0_f *= c;
  p.C_b1_f *= c;
  p.C_b2_f *= c;
  p.C_b3_f *= c;
  p.C_s_f *= c;
  p.C_cp0_f *= c;
  p.C_cp1_f *= c;
  p.R_s_ohm *= r;
  p.R_cp0_ohm *= r;
  p.R_cp1_ohm *= r;
  p.R_self_ohm *= r;
  return p;
}

BatteryParams apply_overrides(BatteryParams p, const PackOverrides& o) {
  if (o.q_max_c) p.q_max_c = *o.q_max_c;
  if (o.R_s_ohm) p.R_s_ohm = *o.R_s_ohm;
  return p;
}

namespace {

// The canonical paths of the files being loaded, outermost first: a topology
// cell that names a file already on it would recurse until the stack overflows.
using IncludeChain = std::vector<std::string>;
// Where an included cell file's bytes come from: the disk when null.
using ReadCell = std::function<std::string(const std::string&)>;

BatteryFile parse_battery_file_in(const std::string& path, std::string_view text, IncludeChain& chain,
                                  const ReadCell* read);

std::string canonical_text(const std::string& path) {
  std::error_code ec;
  const auto c = std::filesystem::weakly_canonical(path, ec);
  return ec ? std::filesystem::path(path).lexically_normal().string() : c.string();
}

BatteryFile load_battery_file_in(const std::string& path, IncludeChain& chain, const ReadCell* read) {
  const std::string canonical = canonical_text(path);
  if (std::find(chain.begin(), chain.end(), canonical) != chain.end()) {
    std::string cycle;
    for (const auto& p : chain) cycle += p + " includes ";
    throw InputError(path, 0, fmt::format("the battery files include each other: {}{}; a [topology] cell must be a "
                                          "file with [parameters] or one further down the chain",
                                          cycle, canonical));
  }
  std::string text;
  if (read != nullptr) {
    text = (*read)(path);
  } else {
    // A directory opens, then throws std::ios_base::failure on the first read
    // (cell = "" names the file's own directory); a FIFO would block.
    std::error_code ec;
    if (std::filesystem::exists(path, ec) && !std::filesystem::is_regular_file(path, ec)) {
      throw InputError(path, 0, "is a directory or a device, not a battery file");
    }
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, 0, "cannot open battery file for reading");
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  chain.push_back(canonical);
  BatteryFile file = parse_battery_file_in(path, text, chain, read);
  chain.pop_back();
  return file;
}

BatteryFile parse_battery_file_in(const std::string& path, std::string_view text, IncludeChain& chain,
                                  const ReadCell* read) {
  TomlReader r(path, text);
  r.throw_if_errors();
  BatteryFile file;
  file.path = path;
  file.files_read.emplace_back(path, std::string(text));
  const toml::table& root = r.root();
  r.check_keys(root, {"battery", "parameters", "topology", "overrides", "provenance"}, "the battery file");
  if (const auto* meta = r.table(root, "battery")) {
    r.check_keys(*meta, {"name", "source", "kind"}, "[battery]");
    file.name = r.string(*meta, "name").value_or("");
    file.source = r.string(*meta, "source").value_or("");
    if (auto kind = r.string(*meta, "kind", false); kind && *kind != "cell" && *kind != "pack") {
      r.error(r.node(*meta, "kind"), fmt::format("kind must be \"cell\" or \"pack\", not \"{}\"", excerpt(*kind)));
    } else if (kind) {
      file.kind = *kind;
    }
  }
  const auto* params = root.get_as<toml::table>("parameters");
  const auto* topology = root.get_as<toml::table>("topology");
  if (params && topology) {
    r.error(topology->source(), "give either [parameters] or [topology], not both");
  } else if (params) {
    read_params(r, *params, true, file.params, "parameters");
  } else if (topology) {
    r.check_keys(*topology, {"cell", "series", "parallel"}, "[topology]");
    const auto cell = r.string(*topology, "cell");
    const auto series = r.integer(*topology, "series");
    const auto parallel = r.integer(*topology, "parallel");
    if (series && *series < 1) r.error(r.node(*topology, "series"), "series must be at least 1");
    if (parallel && *parallel < 1) r.error(r.node(*topology, "parallel"), "parallel must be at least 1");
    if (cell && series && parallel && *series >= 1 && *parallel >= 1) {
      const auto cell_path = (std::filesystem::path(path).parent_path() / *cell).string();
      try {
        const BatteryFile cell_file = load_battery_file_in(cell_path, chain, read);
        file.files_read.insert(file.files_read.end(), cell_file.files_read.begin(), cell_file.files_read.end());
        file.params = scale_cell_to_pack(cell_file.params, static_cast<double>(*series),
                                         static_cast<double>(*parallel));
      } catch (const InputError& e) {
        r.error(r.node(*topology, "cell"),
                fmt::format("cell file '{}' could not be loaded:\n{}", excerpt(cell_path, 200), e.what()));
      }
    }
  } else {
    r.error_at_file("missing [parameters] (a full parameter set) or [topology] (a cell file times series/parallel)");
  }
  if (const auto* overrides = r.table(root, "overrides", false)) {
    read_params(r, *overrides, false, file.params, "overrides");
  }
  file.provenance = read_provenance(r, root);
  if (r.ok()) {
    for (const std::string& problem : check_params(file.params)) {
      const std::string key = problem.substr(0, problem.find_first_of(":."));
      r.error(param_node(root, key), problem);
    }
  }
  r.throw_if_errors();
  return file;
}

}  // namespace

BatteryFile parse_battery_file(const std::string& path, std::string_view text) {
  IncludeChain chain{canonical_text(path)};
  return parse_battery_file_in(path, text, chain, nullptr);
}

BatteryFile parse_battery_file(const std::string& path, std::string_view text,
                               const std::function<std::string(const std::string& cell_path)>& read_cell) {
  IncludeChain chain{canonical_text(path)};
  return parse_battery_file_in(path, text, chain, &read_cell);
}

BatteryFile load_battery_file(const std::string& path) {
  IncludeChain chain;
  return load_battery_file_in(path, chain, nullptr);
}

}  // namespace hilstand
