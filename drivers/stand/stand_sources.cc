#include "stand/stand_sources.h"

#include <limits>

namespace hilstand {

StandSources::StandSources(const experiments::Experiment& e, const experiments::Campaign* campaign,
                           std::string fallback)
    : e_(e), campaign_(campaign), fallback_(std::move(fallback)) {
  if (!e.text.empty()) experiment_toml_.emplace(e.path, e.text);
  if (campaign && !campaign->single_experiment && !campaign->text.empty()) {
    campaign_toml_.emplace(campaign->path, campaign->text);
  }
}

Diagnostic StandSources::at_node(TomlReader& r, const toml::node* n, std::string message) const {
  if (!n || !n->source().begin) return {r.path(), 0, 0, std::move(message)};
  return {r.path(), static_cast<std::int64_t>(n->source().begin.line),
          static_cast<std::int64_t>(n->source().begin.column), std::move(message)};
}

Diagnostic StandSources::at(std::string_view table, std::string_view key, std::string message) {
  if (campaign_toml_ && campaign_toml_->ok() && table == "stand") {
    const bool rig = key == "rig" && !campaign_->rig_path.empty();
    const bool channel = key == "channel" && !campaign_->channels.empty();
    const toml::table* c = campaign_toml_->root().get_as<toml::table>("campaign");
    if (c && (rig || channel)) return at_node(*campaign_toml_, campaign_toml_->node(*c, rig ? "rig" : "channels"), std::move(message));
  }
  if (!experiment_toml_ || !experiment_toml_->ok()) return at_file(std::move(message));
  TomlReader& r = *experiment_toml_;
  const toml::table* t = r.root().get_as<toml::table>(table);
  if (!t) return {r.path(), 0, 0, std::move(message)};
  const toml::node* n = key.empty() ? nullptr : r.node(*t, key);
  return at_node(r, n ? n : t, std::move(message));
}

Diagnostic StandSources::at_parasitic(const experiments::ParasiticEvent& p, std::string message) {
  if (campaign_toml_ && campaign_toml_->ok() && e_.variation.rfind("parasitic_resistance", 0) == 0) {
    const toml::table* c = campaign_toml_->root().get_as<toml::table>("campaign");
    const toml::table* vary = c ? c->get_as<toml::table>("vary") : nullptr;
    const toml::node* values = vary ? campaign_toml_->node(*vary, "parasitic_resistance") : nullptr;
    if (values && values->is_array()) {
      // The value this run was made from.
      for (const auto& v : *values->as_array()) {
        const toml::table* q = v.as_table();
        if (!q) continue;
        toml::table holder;
        holder.insert("v", *q);
        const auto ohm = campaign_toml_->quantity(holder, "v", Dimension::kResistance, false);
        if (ohm && *ohm == p.resistance_ohm) return at_node(*campaign_toml_, &v, std::move(message));
      }
    }
    if (values) return at_node(*campaign_toml_, values, std::move(message));
  }
  if (!experiment_toml_ || !experiment_toml_->ok()) return at_file(std::move(message));
  TomlReader& r = *experiment_toml_;
  const toml::array* entries = r.root().get_as<toml::array>("parasitic");
  if (!entries) return {r.path(), 0, 0, std::move(message)};
  // The entry whose 'at' is the latest at or before the event's: the event
  // itself, or the resistance profile that scheduled it.
  const toml::table* best = nullptr;
  double best_at = -std::numeric_limits<double>::infinity();
  for (const auto& node : *entries) {
    const toml::table* t = node.as_table();
    if (!t) continue;
    const auto at = r.quantity(*t, "at", Dimension::kTime, false);
    if (at && *at <= p.at_s + 1e-9 && *at > best_at) {
      best = t;
      best_at = *at;
    }
  }
  if (!best) return {r.path(), 0, 0, std::move(message)};
  const toml::node* n = r.node(*best, best->contains("resistance") ? "resistance" : "profile");
  return at_node(r, n ? n : best, std::move(message));
}

}  // namespace hilstand
