#pragma once
// The header of a run a test writes through the store by hand, started at a
// fixed instant so that what it stores is the same on every run of the test.

#include <chrono>
#include <string>

#include "records/records.h"

namespace hilstand::testing {

inline RunHeader test_run_header(const std::string& name) {
  RunHeader h;
  h.experiment_name = name;
  h.hilstand_version = "test";
  h.stand_identity = "test";
  h.started_at = std::chrono::system_clock::time_point(std::chrono::seconds(1'765'000'000));
  return h;
}

}  // namespace hilstand::testing
