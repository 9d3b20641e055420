// hilstand merge A.db B.db ... -o lab.db | -o postgresql://...: every campaign
// and run of the inputs copied into one database, keyed on their UUIDs, by the
// copy the forwarder uses (src/store/run_copy.h): a run already there is
// skipped, so merging again adds nothing.

#include <sys/stat.h>

#include <fmt/format.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "commands.h"
#include "common/error.h"
#include "pg/pg_connection.h"
#include "pg/pg_run_target.h"
#include "store/merge.h"
#include "store/results_store.h"

namespace hilstand::cli {
namespace {

namespace fs = std::filesystem;

// Whether the two paths name one file (by device and inode, so a hard link or symlink counts).
bool same_file(const std::string& a, const std::string& b) {
  struct stat sa {}, sb {};
  if (::stat(a.c_str(), &sa) != 0 || ::stat(b.c_str(), &sb) != 0) return false;
  return sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

void print_counts(const std::string& in, const std::string& out, const store::MergeCounts& c) {
  fmt::print("{}: {} run(s) added, {} already in {}; {} campaign(s) added, {} already there ({} rows)\n", in,
             c.runs_added, c.runs_present, out, c.campaigns_added, c.campaigns_present, c.rows_added);
}

int run_merge(const std::vector<std::string>& inputs, const std::string& out_path) {
  const bool lab_store = pg::is_postgres_url(out_path);
  for (const std::string& in : inputs) {
    std::error_code ec;
    if (!fs::is_regular_file(in, ec)) {
      throw InputError(in, 0, "no such results database (give the files to merge, then -o OUT)");
    }
    if (!lab_store && same_file(in, out_path)) {
      throw InputError(in, 0, fmt::format("is the output too (-o {}): give another output file", out_path));
    }
  }
  if (lab_store) {
    for (const std::string& in : inputs) {
      print_counts(in, pg::url_without_password(out_path), pg::merge_into_server(out_path, in));
    }
    return kExitOk;
  }
  store::ResultsStore out(out_path);
  for (const std::string& in : inputs) print_counts(in, out_path, store::merge_into(out, in));
  return kExitOk;
}

}  // namespace

void add_merge(CLI::App& app, int& exit_code) {
  struct Args {
    std::vector<std::string> inputs;
    std::string out;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "merge", "Copy the campaigns and runs of results databases into one (created if missing); runs already there, "
               "by UUID, are skipped");
  cmd->add_option("DB", a->inputs, "Results databases to merge")->required();
  cmd->add_option("-o,--out", a->out,
                  "The database to merge into: a results file, or the lab store's postgresql:// URL")
      ->required();
  cmd->callback([a, &exit_code] { exit_code = run_merge(a->inputs, a->out); });
}

}  // namespace hilstand::cli
