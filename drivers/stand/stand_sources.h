#pragma once
// Where a run's stand settings were written, so that each stand problem
// check_stand finds is reported at file:line:column: the experiment's [stand]
// keys and [[parasitic]] entries, or the campaign's when it overrides them
// (its rig, its channels, a [campaign.vary] parasitic_resistance).

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/toml_reader.h"
#include "experiments/experiment.h"

namespace hilstand {

class StandSources {
 public:
  // `fallback`: the file a problem is reported in when no line is found.
  StandSources(const experiments::Experiment& e, const experiments::Campaign* campaign, std::string fallback);

  // `[table] key` of the experiment (`key` empty: the table itself), or of the
  // campaign where it overrides that key.
  Diagnostic at(std::string_view table, std::string_view key, std::string message);
  // The [[parasitic]] entry (or the campaign's vary value) that scheduled `p`.
  Diagnostic at_parasitic(const experiments::ParasiticEvent& p, std::string message);
  // No line: the whole file.
  Diagnostic at_file(std::string message) const { return {fallback_, 0, 0, std::move(message)}; }

 private:
  Diagnostic at_node(TomlReader& r, const toml::node* n, std::string message) const;

  const experiments::Experiment& e_;
  const experiments::Campaign* campaign_;
  std::string fallback_;
  std::optional<TomlReader> experiment_toml_;
  std::optional<TomlReader> campaign_toml_;
};

// The channel's current range against the replayed profile and the current
// limits (channel_range.cc): a profile the cycler cannot follow, or a limit
// the channel can never reach, at the CSV row or the [safety] key. `where`
// names the channel; `run` prefixes each message.
void check_channel_range(const experiments::Experiment& e, double range_a, const std::string& where,
                         StandSources& at, const std::string& run, std::vector<Diagnostic>& out);

}  // namespace hilstand
