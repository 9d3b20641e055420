#pragma once
// The guardian (drivers/guard) as the stand sees it: the configuration of a
// run's guardian from its stand's links, and the parasitic load role with the
// guardian checked on every tick. A guardian that has gone ends the run like
// a device error, and the runner's stop (output off, every relay open over
// the controller's own links) makes the stand safe.

#include <memory>
#include <string>

#include "experiments/experiment.h"
#include "runner/stand.h"
#include "stand/stand_links.h"

namespace hilstand {

namespace guard {
class GuardianProcess;
}

struct GuardianOptions {
  std::string executable;  // hilstand-guard; empty: no guardian
  std::string records_dir;  // where it writes what it did (beside the results database)
};

// Whether a stand gets a guardian: a parasitic load that outlives the
// controller, i.e. not a simulated rig the controller started itself (it
// stops with the controller).
bool wants_guardian(const StandLinks& links, const GuardianOptions& options);

// Starts the guardian of `e`'s stand and waits for it to hold its links.
// Throws std::runtime_error with what it said when it cannot.
std::unique_ptr<guard::GuardianProcess> start_guardian(const experiments::Experiment& e, const StandLinks& links,
                                                       const GuardianOptions& options, std::int64_t run_id);

class GuardedLoad : public ParasiticLoad {
 public:
  GuardedLoad(ParasiticLoad& inner, guard::GuardianProcess& guardian) : inner_(inner), guardian_(guardian) {}
  void connect(double resistance_ohm) override;
  // Never refused for a lost guardian: this is how the run's stop opens the relays.
  void open_all() override { inner_.open_all(); }
  void keep_alive() override;

 private:
  void check_guardian();
  ParasiticLoad& inner_;
  guard::GuardianProcess& guardian_;
};

}  // namespace hilstand
