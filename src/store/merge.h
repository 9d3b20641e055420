#pragma once
// hilstand merge: the campaigns and runs of several results databases copied
// into one (a lab's), keyed on their UUIDs (schema version 7), so that
// merging again, or a database already merged, adds nothing. The copy is
// store/run_copy.h's, the forwarder's; into the lab store it is
// pg::merge_into_server (drivers/pg/pg_run_target.h).

#include <cstdint>
#include <string>
#include <vector>

#include "store/results_store.h"

namespace hilstand::store {

struct MergeCounts {
  std::int64_t campaigns_added = 0, campaigns_present = 0;
  std::int64_t runs_added = 0, runs_present = 0;  // present: a run with its UUID was already there
  std::int64_t rows_added = 0;                    // every row of the runs added, analyses and inputs included
};

// Copies every campaign and run of the database at `source_path` into `out`
// (its writer, so the writer lock and schema checks are the normal ones):
// each run with its analyses and all their rows (samples, events, estimates,
// predictions, parasitic_estimates, steps, run_inputs, input_files), its
// campaign and analysis ids remapped, rows in their order. A run whose UUID
// the output has is skipped; with a different experiment (sha256) that is a
// StoreError naming both runs. A run still `running` in the source is refused
// while its writer is alive; one whose writer died is copied as interrupted.
// An older source is migrated on read (open_for_reading). One transaction for
// the source, so a failure leaves the output as it was.
MergeCounts merge_into(ResultsStore& out, const std::string& source_path);

}  // namespace hilstand::store
