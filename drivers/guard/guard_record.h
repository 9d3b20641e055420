#pragma once
// What a guardian did when its controller was lost: one small text file per
// event, written by the guardian (write to a temporary name, fsync, rename:
// never half a file) into the records directory beside the results database
// (`<db>.guardian/`), read by `hilstand runs` and by the next `hilstand run`.
// No SQLite: the guardian writes nothing the controller's store could trip on.
//
// The format is `key: value` lines, one per field, e.g.
//   run: 12
//   stand: cycler tcp://10.0.0.5:57570 channel 1
//   lost_at: 2026-12-24T21:04:05.123Z
//   action: relays 1,2,3 commanded open; cycler channel 0 suspended
//   open_ms: 1.8
//   ok: yes

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace hilstand::guard {

struct GuardRecord {
  std::int64_t run_id = 0;  // 0: the run had not begun when the controller was lost
  std::string stand;        // the stand key, as the unsafe-stop markers name it
  std::string lost_at;      // UTC, ISO 8601, when the guardian saw the controller gone
  std::string action;       // what it did, in words
  double open_ms = 0;       // from seeing the controller gone to the last device command sent
  bool ok = false;          // every command went out (relays open, input off, the channel stopped if asked)
  // Set by the reader: the file's name, and whether a `hilstand run` has
  // reported it already (then it is named guardian-*.seen.txt).
  std::string file;
  bool seen = false;
};

std::string format_record(const GuardRecord& r);
// Lines it does not know are ignored; a file without `run:` is not a record.
bool parse_record(const std::string& text, GuardRecord& out);

// Atomically: `path`.tmp written and fsynced, then renamed to `path`.
// Returns false (errno set) when it could not.
bool write_record(const std::filesystem::path& path, const GuardRecord& r);

// Every record in `dir` (files guardian-*.txt), oldest name first; an absent
// directory has none.
std::vector<GuardRecord> read_records(const std::filesystem::path& dir);
// Renames guardian-X.txt to guardian-X.seen.txt (reported by a run; still listed).
void mark_seen(const std::filesystem::path& file);

// The directory of records for a results database (or journal) path.
std::filesystem::path records_dir_for(const std::string& db_path);

// A one-line account for the command line: "run 12: the guardian ... (1.8 ms)".
std::string describe(const GuardRecord& r);

// The current time as an ISO 8601 UTC string with milliseconds.
std::string utc_now_iso();

}  // namespace hilstand::guard
