#pragma once
// The stands of experiments, opened over MacNet and the relay board: for a
// simulated rig, hilstand-sim is started on free loopback ports (in virtual
// time unless real time is asked for) and stopped at close; for hardware, the
// cycler and relay-board URIs of the experiment are used. The orchestration
// (src/campaign) sees only the StandProvider interface.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "campaign/stand_provider.h"
#include "experiments/experiment.h"
#include "stand/guarded_load.h"

namespace hilstand {

struct MacNetStandOptions {
  std::string sim_executable;  // hilstand-sim, for experiments on a simulated rig
  bool real_time = false;      // a simulated rig runs in virtual time unless this is set
  // A guardian per stand whose parasitic load would outlive the controller
  // (drivers/guard): started at connect, told "done" at close.
  GuardianOptions guardian;
};

class MacNetStandProvider : public StandProvider {
 public:
  explicit MacNetStandProvider(MacNetStandOptions options) : options_(std::move(options)) {}
  // Throws for a rig file that does not load, a channel the rig does not have,
  // or a simulator that does not start; nothing is connected yet.
  std::unique_ptr<OpenStand> open(const experiments::Experiment& e) override;

 private:
  MacNetStandOptions options_;
};

// Stands for runs in parallel. Experiments on one simulated rig share one
// hilstand-sim (started at the first, stopped when the provider goes) and one
// MacNet connection; before each run its channel is renewed with the
// experiment's seed ("hilstand.sim" Renew), so it reads what it would on a
// simulator of its own. Experiments on one cycler URI share its connection.
// Each run has its own relay-board link (one per run; a board on a serial
// port cannot be shared, so two runs naming one are refused). A channel is
// one run's until its stand is closed. The electronic load is not offered
// here yet (refused, saying so).
class MacNetParallelStands : public ParallelStandProvider {
 public:
  explicit MacNetParallelStands(MacNetStandOptions options);
  ~MacNetParallelStands() override;
  std::unique_ptr<OpenStand> open(const experiments::Experiment& e) override;
  Pacer& pacer() override;
  // Hardware is paced on the wall clock, and so is a simulated rig with
  // MacNetStandOptions::real_time; the first stand opened decides, and a stand
  // that would be paced otherwise is refused (one pacer ticks them all).
  bool real_time() const override { return real_time_.value_or(options_.real_time); }

  struct Group;  // one simulator or cycler, its connection and its channels in use

 private:
  MacNetStandOptions options_;
  std::optional<bool> real_time_;
  std::vector<std::unique_ptr<Group>> groups_;
  class SharedPacer;
  std::unique_ptr<SharedPacer> pacer_;
};

}  // namespace hilstand
