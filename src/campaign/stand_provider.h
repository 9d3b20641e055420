#pragma once
// Where the orchestration gets its stands from. run_campaign knows no
// protocol, socket or process: a StandProvider opens the stand an experiment
// names (drivers/stand does it over MacNet and the relay board, starting
// hilstand-sim for a simulated rig; a test may hand out fakes), and the
// OpenStand it returns gives the runner its device roles (runner/stand.h).

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "experiments/experiment.h"
#include "runner/stand.h"

namespace hilstand {

// What the stand's links counted during a run, for the end-of-run log line.
struct StandLinkCounters {
  std::uint64_t stale_replies_dropped = 0;  // replies that came too late for their request
  // Replies whose id was not the request's but whose function and channel were
  // (a server that does not echo ids), taken as the answer.
  std::uint64_t foreign_id_replies_accepted = 0;
};

// One experiment's stand, from open() until close(). Nothing is energised
// until the runner drives the roles.
class OpenStand {
 public:
  virtual ~OpenStand() = default;

  // Recorded as the run's stand, e.g. "hilstand-sim rigs/x.toml (edge540)".
  virtual const std::string& identity() const = 0;
  // Whether the run is paced on the wall clock (hardware always). Decided
  // once, when the stand is opened; the live analysis is built accordingly.
  virtual bool real_time() const = 0;
  // Brings up what the run needs before the runner starts (the relay link).
  // Returns why it could not, or nothing when the stand is ready; may also
  // throw. cycler(), load() and pacer() are valid once it has succeeded.
  virtual std::optional<std::string> connect() = 0;
  virtual Cycler& cycler() = 0;
  virtual ParasiticLoad& load() = 0;
  virtual Pacer& pacer() = 0;
  // Notes the stand makes for the run record, e.g. the state preparation found
  // the channel in. Set before the runner starts.
  virtual void on_note(std::function<void(const std::string&)> note) = 0;
  virtual StandLinkCounters counters() const = 0;
  // The run's row exists (its id), before connect(): e.g. for the guardian's
  // record of a run whose controller died.
  virtual void run_begun(std::int64_t /*run_id*/) {}
  // After a run that did not complete: the cause behind the symptoms, when the
  // stand knows one (e.g. "hilstand-sim had exited (status 1)").
  virtual std::optional<std::string> post_mortem() = 0;
  // Closes the links and stops whatever open() started. Called once, last.
  virtual void close() = 0;
};

class StandProvider {
 public:
  virtual ~StandProvider() = default;
  // Opens the stand of `e`; throws (with what went wrong) when it is not
  // available. The run's row is written only after this returns.
  virtual std::unique_ptr<OpenStand> open(const experiments::Experiment& e) = 0;
};

// The stands of runs in parallel (a campaign with parallel = true): runs on
// one cycler share its connection, over which their calls of a tick go
// together (Cycler::tick_link), and on a simulated rig its simulator; one
// pacer ticks them all. Several stands of it are open at once.
class ParallelStandProvider : public StandProvider {
 public:
  // The one pacer of every stand it opens (each OpenStand::pacer() is this).
  virtual Pacer& pacer() = 0;
  virtual bool real_time() const = 0;
};

}  // namespace hilstand
