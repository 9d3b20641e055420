// The campaign reader (experiment.h): read_plan, load_plan, and scheduling a
// campaign onto channels (schedule_on_channels, parse_channel_list).

#include <fmt/format.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>

#include "common/error.h"
#include "experiments/experiment.h"
#include "experiments/reader.h"

namespace hilstand::experiments {
namespace fs = std::filesystem;
namespace {

using detail::Reader;
using detail::read_text;

std::string join_diagnostics(const std::vector<Diagnostic>& ds) {
  std::string s;
  for (const auto& d : ds) {
    if (!s.empty()) s += '\n';
    s += d.format();
  }
  return s;
}


std::string number_text(double v) { return fmt::format("{}", v); }

std::string canonical_text(const std::string& path) {
  std::error_code ec;
  const auto c = fs::weakly_canonical(path, ec);
  return ec ? fs::path(path).lexically_normal().string() : c.string();
}

// [campaign] parallel, channels and rig: where and how the experiments run.
void read_scheduling(TomlReader& r, Reader& rd, const toml::table& t, Campaign& c) {
  c.parallel = r.boolean(t, "parallel", false).value_or(false);
  if (t.contains("rig")) {
    if (auto rig = rd.file(t, "rig", "rig file")) {
      c.rig_path = *rig;
      for (auto& e : c.experiments) {
        e.stand = StandSpec{};
        e.stand.kind = StandSpec::Kind::kSimulatedRig;
        e.stand.rig_path = c.rig_path;
      }
    }
  }
  if (t.contains("channels")) {
    const toml::node* n = r.node(t, "channels");
    const toml::array* list = n->as_array();
    if (!list || list->empty()) {
      r.error(n, "'channels' must be a non-empty list of channel numbers (1-based), e.g. [1, 2, 3, 4]");
      return;
    }
    for (const auto& item : *list) {
      const auto* v = item.as_integer();
      if (!v || v->get() < 1 || v->get() > 4096) {
        r.error(&item, "each entry of 'channels' must be a channel number from 1 (the rig's or the cycler's, 1-based)");
        return;
      }
      const int ch = static_cast<int>(v->get());
      if (std::find(c.channels.begin(), c.channels.end(), ch) != c.channels.end()) {
        r.error(&item, fmt::format("channel {} is listed twice in 'channels'", ch));
        return;
      }
      c.channels.push_back(ch);
    }
    for (std::size_t k = 0; k < c.experiments.size(); ++k) {
      c.experiments[k].stand.channel = c.channels[k % c.channels.size()];
    }
  } else if (c.parallel) {
    // Each on its own channel: two on one cannot run at once.
    for (std::size_t a = 0; a < c.experiments.size(); ++a) {
      for (std::size_t b = a + 1; b < c.experiments.size(); ++b) {
        const StandSpec& x = c.experiments[a].stand;
        const StandSpec& y = c.experiments[b].stand;
        const bool same_stand = x.kind == y.kind && (x.kind == StandSpec::Kind::kSimulatedRig
                                                         ? canonical_text(x.rig_path) == canonical_text(y.rig_path)
                                                         : x.cycler_uri == y.cycler_uri);
        if (same_stand && x.channel == y.channel) {
          r.error(&t, fmt::format("parallel = true: {} and {} both run on channel {} of {}; give the campaign a "
                                  "'channels' list to schedule them onto, or give them different channels",
                                  c.experiments[a].name, c.experiments[b].name, x.channel,
                                  x.kind == StandSpec::Kind::kSimulatedRig ? x.rig_path : x.cycler_uri));
          return;
        }
      }
    }
  }
}

// A campaign names experiments only: one that names itself, or another
// campaign (which could name it back), is reported with the chain of files.
bool includes_campaign(TomlReader& r, const toml::node* where, const std::string& campaign_path,
                       const std::string& file) {
  const std::string self = canonical_text(campaign_path);
  const std::string other = canonical_text(file);
  if (self == other) {
    r.error(where, fmt::format("{} includes {}: a campaign cannot list itself; name experiment files here", self,
                               other));
    return true;
  }
  TomlReader peek(file);
  if (peek.ok() && peek.root().contains("campaign")) {
    r.error(where, fmt::format("{} includes {}, which is a campaign: campaigns do not nest; name its experiment "
                               "files here instead",
                               self, other));
    return true;
  }
  return false;
}

// One run per value of the single varied setting, derived from the base experiment.
void read_variations(TomlReader& r, const toml::table& vary, const Experiment& base, Campaign& c) {
  r.check_keys(vary, {"parasitic_resistance", "parasitic_at", "parasitic_until", "initial_soc", "seed"},
               "[campaign.vary]");
  const char* lists[] = {"parasitic_resistance", "initial_soc", "seed"};
  int given = 0;
  for (const char* k : lists) given += vary.contains(k) ? 1 : 0;
  if (given != 1) {
    r.error(vary.source(), "[campaign.vary] needs exactly one of: parasitic_resistance, initial_soc, seed (a list of "
                           "values, one run each)");
    return;
  }
  auto values = [&](const char* key) -> const toml::array* {
    const toml::node* n = r.node(vary, key);
    if (!n) return nullptr;
    const toml::array* a = n->as_array();
    if (!a || a->empty()) {
      r.error(n, fmt::format("'{}' must be a non-empty list of values, one run each", key));
      return nullptr;
    }
    return a;
  };
  if (const toml::array* a = values("parasitic_resistance")) {
    const auto at = r.quantity(vary, "parasitic_at", Dimension::kTime, true);
    const auto until = r.quantity(vary, "parasitic_until", Dimension::kTime, false);
    if (at && (*at < 0 || *at >= planned_duration_s(base))) {
      r.error(r.node(vary, "parasitic_at"), fmt::format("'parasitic_at' = {} s must be within the base experiment's "
                                                        "{}, 0 to {} s",
                                                        *at, base.procedure ? "procedure" : "profile",
                                                        planned_duration_s(base)));
      return;
    }
    if (until && at && *until <= *at) {
      r.error(r.node(vary, "parasitic_until"), "'parasitic_until' must be after 'parasitic_at'");
      return;
    }
    for (const auto& n : *a) {
      Experiment e = base;
      e.parasitic.clear();
      if (n.is_string() && n.as_string()->get() == "none") {
        e.name = base.name + "-no-rp";
        e.variation = "parasitic_resistance = none";
      } else if (const toml::table* q = n.as_table()) {
        toml::table holder;
        holder.insert("v", *q);
        const auto ohm = r.quantity(holder, "v", Dimension::kResistance, true);
        if (!ohm) {
          r.error(&n, "each value must be \"none\" or { value = <number>, unit = \"ohm\" }");
          continue;
        }
        if (*ohm <= 0) {
          r.error(&n, fmt::format("resistance {} ohm is out of range: expected a positive resistance", *ohm));
          continue;
        }
        if (!at) continue;
        e.parasitic.push_back({*at, *ohm, until});
        e.name = fmt::format("{}-rp{}", base.name, number_text(*ohm));
        e.variation = fmt::format("parasitic_resistance = {} ohm at {} s", number_text(*ohm), number_text(*at));
      } else {
        r.error(&n, "each value must be \"none\" or { value = <number>, unit = \"ohm\" }");
        continue;
      }
      c.experiments.push_back(std::move(e));
    }
  } else if (const toml::array* a2 = values("initial_soc")) {
    for (const auto& n : *a2) {
      const auto v = n.value<double>();
      if (!v || !(*v > 0 && *v <= 1)) {
        r.error(&n, "each initial_soc must be a number, 0 < initial_soc <= 1");
        continue;
      }
      Experiment e = base;
      e.battery.initial_soc = *v;
      e.name = fmt::format("{}-soc{}", base.name, number_text(*v));
      e.variation = fmt::format("initial_soc = {}", number_text(*v));
      c.experiments.push_back(std::move(e));
    }
  } else if (const toml::array* a3 = values("seed")) {
    for (const auto& n : *a3) {
      const auto v = n.value_exact<std::int64_t>();
      if (!v || *v < 0) {
        r.error(&n, "each seed must be an integer >= 0");
        continue;
      }
      Experiment e = base;
      e.seed = static_cast<std::uint64_t>(*v);
      e.name = fmt::format("{}-seed{}", base.name, *v);
      e.variation = fmt::format("seed = {}", *v);
      c.experiments.push_back(std::move(e));
    }
  }
}

}  // namespace

Loaded<Campaign> read_plan(const std::string& path) {
  Loaded<Campaign> out;
  const auto text = read_text(path);
  if (!text) {
    out.diagnostics.push_back({path, 0, 0, "cannot open the file for reading"});
    return out;
  }
  TomlReader r(path, *text);
  if (!r.ok()) {
    out.diagnostics = r.diagnostics();
    return out;
  }
  const toml::table& root = r.root();
  if (!root.contains("campaign")) {
    if (!root.contains("experiment")) {
      out.diagnostics.push_back(
          {path, 1, 1, "neither an experiment ([experiment] table) nor a campaign ([campaign] table)"});
      return out;
    }
    auto e = parse_experiment(path, *text);
    out.diagnostics = std::move(e.diagnostics);
    if (!e.partial) return out;
    Campaign c;
    c.path = path;
    c.text = *text;
    c.name = e.partial->name;
    c.description = e.partial->description;
    c.single_experiment = true;
    c.experiments.push_back(std::move(*e.partial));
    if (out.diagnostics.empty()) out.value = c;
    out.partial = std::move(c);
    return out;
  }
  Reader rd(r, path);
  Campaign c;
  c.path = path;
  c.text = *text;
  r.check_keys(root, {"campaign"}, "the campaign file");
  std::vector<Diagnostic> nested;
  if (const auto* t = r.table(root, "campaign")) {
    r.check_keys(*t, {"name", "description", "experiments", "base", "vary", "parallel", "channels", "rig"},
                 "[campaign]");
    c.name = r.string(*t, "name").value_or("");
    c.description = r.string(*t, "description", false).value_or("");
    const bool listed = t->contains("experiments");
    const bool based = t->contains("base") || t->contains("vary");
    if (listed == based) {
      r.error(t->source(), "give either 'experiments' (a list of experiment files) or 'base' and [campaign.vary] "
                           "(one experiment and the values to vary)");
    } else if (listed) {
      const toml::node* n = r.node(*t, "experiments");
      const toml::array* list = n->as_array();
      if (!list || list->empty()) {
        r.error(n, "'experiments' must be a non-empty list of experiment file paths");
      } else {
        for (const auto& item : *list) {
          if (!item.is_string()) {
            r.error(&item, "each entry of 'experiments' must be a path (a string)");
            continue;
          }
          const std::string file = rd.resolve(item.as_string()->get());
          std::error_code ec;
          if (!fs::is_regular_file(file, ec)) {
            r.error(&item, fmt::format("experiment file '{}' does not exist (resolved to {})",
                                       excerpt(item.as_string()->get()), excerpt(file, 200)));
            continue;
          }
          if (includes_campaign(r, &item, path, file)) continue;
          auto e = read_experiment(file);
          nested.insert(nested.end(), e.diagnostics.begin(), e.diagnostics.end());
          if (e.partial) c.experiments.push_back(std::move(*e.partial));
        }
      }
    } else {
      const auto base_path = rd.file(*t, "base", "base experiment");
      const auto* vary = r.table(*t, "vary");
      if (base_path && !includes_campaign(r, r.node(*t, "base"), path, *base_path)) {
        auto base = read_experiment(*base_path);
        nested.insert(nested.end(), base.diagnostics.begin(), base.diagnostics.end());
        if (base.value && vary) {
          read_variations(r, *vary, *base.value, c);
        } else if (base.partial) {
          c.experiments.push_back(std::move(*base.partial));  // its stand is checked as far as it was read
        }
      }
    }
  }
  if (const auto* t = r.table(root, "campaign")) read_scheduling(r, rd, *t, c);
  out.diagnostics = r.diagnostics();
  out.diagnostics.insert(out.diagnostics.end(), nested.begin(), nested.end());
  if (out.diagnostics.empty()) out.value = c;
  out.partial = std::move(c);
  return out;
}

void schedule_on_channels(Campaign& c, const std::vector<int>& channels) {
  if (channels.empty()) throw InputError(c.path, 0, "no channels to run on");
  for (std::size_t a = 0; a < channels.size(); ++a) {
    if (channels[a] < 1) throw InputError(c.path, 0, fmt::format("channel {}: channels are numbered from 1", channels[a]));
    for (std::size_t b = a + 1; b < channels.size(); ++b) {
      if (channels[a] == channels[b]) throw InputError(c.path, 0, fmt::format("channel {} is listed twice", channels[a]));
    }
  }
  if (c.single_experiment) {
    // The one experiment on every channel at once: a campaign of it.
    const Experiment one = c.experiments.front();
    c.experiments.clear();
    for (int ch : channels) {
      Experiment e = one;
      e.stand.channel = ch;
      e.variation = fmt::format("channel {}", ch);
      c.experiments.push_back(std::move(e));
    }
    c.single_experiment = false;
    c.parallel = true;
  }
  c.channels = channels;
  for (std::size_t k = 0; k < c.experiments.size(); ++k) c.experiments[k].stand.channel = channels[k % channels.size()];
}

std::vector<int> parse_channel_list(std::string_view text, std::string_view what) {
  std::vector<int> out;
  auto bad = [&](std::string_view why) {
    return InputError(fmt::format("{} '{}': {} (e.g. 1-4 or 1,3,5-8)", what, excerpt(std::string(text)), why));
  };
  auto number = [&](std::string_view s) {
    if (s.empty() || s.size() > 4 || s.find_first_not_of("0123456789") != std::string_view::npos) {
      throw bad(fmt::format("'{}' is not a channel number", excerpt(std::string(s))));
    }
    const int v = std::stoi(std::string(s));
    if (v < 1) throw bad("channels are numbered from 1");
    return v;
  };
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    const std::string_view part = text.substr(start, comma - start);
    const std::size_t dash = part.find('-');
    if (dash == std::string_view::npos) {
      out.push_back(number(part));
    } else {
      const int lo = number(part.substr(0, dash)), hi = number(part.substr(dash + 1));
      if (hi < lo) throw bad(fmt::format("the range {}-{} goes backwards", lo, hi));
      for (int v = lo; v <= hi; ++v) out.push_back(v);
    }
    start = comma + 1;
  }
  for (std::size_t a = 0; a < out.size(); ++a) {
    for (std::size_t b = a + 1; b < out.size(); ++b) {
      if (out[a] == out[b]) throw bad(fmt::format("channel {} is listed twice", out[a]));
    }
  }
  return out;
}

Campaign load_plan(const std::string& path) {
  auto loaded = read_plan(path);
  if (!loaded.ok()) throw InputError(join_diagnostics(loaded.diagnostics));
  return std::move(*loaded.value);
}

}  // namespace hilstand::experiments
