#pragma once
// The stands of experiments, opened over MacNet and the relay board: for a
// simulated rig, hilstand-sim is started on free loopback ports (in virtual
// time unless real time is asked for) and stopped at close; for hardware, the
// cycler and relay-board URIs of the experiment are used. The orchestration
// (src/campaign) sees only the StandProvider interface.

#include <memory>
#include <string>

#include "campaign/stand_provider.h"
#include "experiments/experiment.h"

namespace hilstand {

struct MacNetStandOptions {
  std::string sim_executable;  // hilstand-sim, for experiments on a simulated rig
  bool real_time = false;      // a simulated rig runs in virtual time unless this is set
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

}  // namespace hilstand
