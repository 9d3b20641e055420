#pragma once
// The safety policy that outlives a run: a stop that could not make its stand
// safe leaves a marker (one file per stand in the state directory), and no
// later run starts on that stand until the operator acknowledges it
// (hilstand run --acknowledge-unsafe).

#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "campaign/campaign.h"
#include "experiments/experiment.h"

namespace hilstand {

// Where hilstand keeps what outlives a run on this machine: the unsafe-stand
// markers and the journals of runs into a lab store. $HILSTAND_STATE_DIR,
// else $XDG_STATE_HOME/hilstand, else ~/.local/state/hilstand, else
// ./.hilstand-state.
std::filesystem::path state_dir();

// "This stand was left unsafe": one file per stand in `dir`.
class UnsafeMarkers {
 public:
  explicit UnsafeMarkers(std::filesystem::path dir = state_dir()) : dir_(std::move(dir)) {}

  // The stand an experiment runs on: its rig file (made absolute) or its
  // cycler's address, and the channel.
  static std::string stand_key(const experiments::Experiment& e);

  // What the marker of `key` says, if there is one.
  std::optional<std::string> find(const std::string& key) const;
  // Writes the marker of `key`; false when it could not be written (the
  // caller says so: the next run would not know).
  bool write(const std::string& key, const std::string& what) const;
  void remove(const std::string& key) const;
  // The marker's file: a stable name for any key.
  std::filesystem::path path(const std::string& key) const;

 private:
  std::filesystem::path dir_;
};

// Before a campaign starts: the stands of its experiments that carry a
// marker. With `acknowledge`, their markers are removed and they are listed as
// acknowledged; without, they are refused and the campaign must not start.
struct UnsafeStands {
  struct Marked {
    std::string key;
    std::string marker;  // what the marker says
    std::filesystem::path file;
  };
  std::vector<Marked> refused;
  std::vector<std::string> acknowledged;  // keys
};
UnsafeStands check_unsafe_stands(const UnsafeMarkers& markers, const std::vector<experiments::Experiment>& experiments,
                                 bool acknowledge);

// After a run that ended unsafe_stop: marks the stand it ran on (its
// experiment in `campaign`, on the channel it ran on). Returns the stand's key,
// and whether the marker was written; nullopt when the run is not unsafe or
// its experiment is not in the campaign.
struct MarkedStand {
  std::string key;
  bool written = false;
};
std::optional<MarkedStand> mark_if_unsafe(const UnsafeMarkers& markers, const experiments::Campaign& campaign,
                                          const CampaignRun& run, const std::string& db);

}  // namespace hilstand
