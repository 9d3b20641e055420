// The guardians' records (drivers/guard/guard_record.h) on the command line:
// `hilstand runs` and `show` list them; the next `hilstand run` reports the
// new ones once.

#include <fmt/format.h>

#include <filesystem>

#include "commands.h"
#include "guard/guard_record.h"

namespace hilstand::cli {

void print_guardian_records(const std::string& db, std::int64_t run_id) {
  for (const auto& r : guard::read_records(guard::records_dir_for(db))) {
    if (run_id == 0 || r.run_id == run_id) fmt::print("guardian: {}\n", guard::describe(r));
  }
}

void report_new_guardian_records(const std::string& db) {
  const auto dir = guard::records_dir_for(db);
  for (const auto& r : guard::read_records(dir)) {
    if (r.seen) continue;
    fmt::print(stderr, "hilstand: guardian: {}\n", guard::describe(r));
    guard::mark_seen(dir / r.file);
  }
}

}  // namespace hilstand::cli
