#include "model/battery_file.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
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

}  // namespace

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

BatteryFile parse_battery_file_in(const std::string& path, std::string_view text, IncludeChain& chain);

std::string canonical_text(const std::string& path) {
  std::error_code ec;
  const auto c = std::filesystem::weakly_canonical(path, ec);
  return ec ? std::filesystem::path(path).lexically_normal().string() : c.string();
}

BatteryFile load_battery_file_in(const std::string& path, IncludeChain& chain) {
  const std::string canonical = canonical_text(path);
  if (std::find(chain.begin(), chain.end(), canonical) != chain.end()) {
    std::string cycle;
    for (const auto& p : chain) cycle += p + " includes ";
    throw InputError(path, 0, fmt::format("the battery files include each other: {}{}; a [topology] cell must be a "
                                          "file with [parameters] or one further down the chain",
                                          cycle, canonical));
  }
  // A directory opens, then throws std::ios_base::failure on the first read
  // (cell = "" names the file's own directory); a FIFO would block.
  std::error_code ec;
  if (std::filesystem::exists(path, ec) && !std::filesystem::is_regular_file(path, ec)) {
    throw InputError(path, 0, "is a directory or a device, not a battery file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, "cannot open battery file for reading");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  chain.push_back(canonical);
  BatteryFile file = parse_battery_file_in(path, text, chain);
  chain.pop_back();
  return file;
}

BatteryFile parse_battery_file_in(const std::string& path, std::string_view text, IncludeChain& chain) {
  TomlReader r(path, text);
  r.throw_if_errors();
  BatteryFile file;
  file.path = path;
  const toml::table& root = r.root();
  r.check_keys(root, {"battery", "parameters", "topology", "overrides"}, "the battery file");
  if (const auto* meta = r.table(root, "battery")) {
    r.check_keys(*meta, {"name", "source", "kind"}, "[battery]");
    file.name = r.string(*meta, "name").value_or("");
    file.source = r.string(*meta, "source").value_or("");
    if (auto kind = r.string(*meta, "kind", false); kind && *kind != "cell" && *kind != "pack") {
      r.error(r.node(*meta, "kind"), fmt::format("kind must be \"cell\" or \"pack\", not \"{}\"", excerpt(*kind)));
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
        const BatteryFile cell_file = load_battery_file_in(cell_path, chain);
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
  return parse_battery_file_in(path, text, chain);
}

BatteryFile load_battery_file(const std::string& path) {
  IncludeChain chain;
  return load_battery_file_in(path, chain);
}

}  // namespace hilstand
