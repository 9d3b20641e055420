#include "store/merge.h"

#include <fmt/format.h>

#include <map>
#include <optional>
#include <type_traits>
#include <variant>

#include "store/results_reader.h"
#include "store/sqlite.h"

namespace hilstand::store {
namespace {

void bind_value(Statement& s, int index, const Value& v) {
  std::visit(
      [&](const auto& x) {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_same_v<T, std::monostate>) {
          s.bind_null(index);
        } else {
          s.bind(index, x);
        }
      },
      v);
}

// One table's rows of a run, copied in rowid order with run_id (and
// analysis_id) replaced. Columns as the source has them: open_for_reading has
// brought it to this hilstand's schema, the output's.
std::int64_t copy_rows(Database& src, Database& dst, const std::string& table, std::int64_t src_run,
                       std::int64_t dst_run, const std::map<std::int64_t, std::int64_t>& analyses) {
  Statement read(src, fmt::format("SELECT * FROM {} WHERE run_id = ? ORDER BY rowid", table),
                 fmt::format("reading {}", table));
  read.bind(1, src_run);
  const int n = read.column_count();
  std::string columns, params;
  int run_col = -1, analysis_col = -1;
  for (int i = 0; i < n; ++i) {
    const std::string name = read.column_name(i);
    if (name == "run_id") run_col = i;
    if (name == "analysis_id") analysis_col = i;
    columns += fmt::format("{}{}", i ? ", " : "", name);
    params += i ? ", ?" : "?";
  }
  Statement write(dst, fmt::format("INSERT INTO {} ({}) VALUES ({})", table, columns, params),
                  fmt::format("writing {}", table));
  std::int64_t rows = 0;
  while (read.step()) {
    for (int i = 0; i < n; ++i) {
      if (i == run_col) {
        write.bind(i + 1, dst_run);
      } else if (i == analysis_col && !read.is_null(i)) {
        const auto it = analyses.find(read.column_int(i));
        if (it == analyses.end()) {
          throw StoreError(src.path(), fmt::format("merging {}", table), 0,
                           fmt::format("a row of run {} names analysis {}, which is not one of the run's",
                                       src_run, read.column_int(i)));
        }
        write.bind(i + 1, it->second);
      } else {
        bind_value(write, i + 1, read.column_value(i));
      }
    }
    write.run();
    ++rows;
  }
  return rows;
}

std::optional<std::int64_t> id_by_uuid(Database& db, const std::string& table, const std::string& uuid) {
  Statement s(db, fmt::format("SELECT id FROM {} WHERE uuid = ?", table), "finding by UUID");
  s.bind(1, uuid);
  if (!s.step()) return std::nullopt;
  return s.column_int(0);
}

// The campaigns of the source: each one the output lacks copied; source id -> output id.
std::map<std::int64_t, std::int64_t> merge_campaigns(Database& src, Database& dst, MergeCounts& counts) {
  std::map<std::int64_t, std::int64_t> ids;
  Statement read(src,
                 "SELECT id, uuid, name, file_path, file_text, file_sha256, created_at_utc, notes FROM campaigns "
                 "ORDER BY id",
                 "reading the campaigns");
  while (read.step()) {
    const std::int64_t id = read.column_int(0);
    const std::string uuid = read.column_text(1);
    if (auto present = id_by_uuid(dst, "campaigns", uuid)) {
      ids[id] = *present;
      ++counts.campaigns_present;
      continue;
    }
    Transaction tx(dst, fmt::format("merging campaign {} ({})", id, uuid));
    Statement write(dst,
                    "INSERT INTO campaigns (uuid, name, file_path, file_text, file_sha256, created_at_utc, notes) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?)",
                    "writing a campaign");
    for (int i = 1; i <= 7; ++i) bind_value(write, i, read.column_value(i));
    write.run();
    ids[id] = dst.last_insert_rowid();
    tx.commit();
    ++counts.campaigns_added;
  }
  return ids;
}

constexpr const char* kRunColumns =
    "campaign_position, experiment_name, experiment_path, experiment_text, experiment_sha256, hilstand_version, "
    "stand_identity, started_at_utc, ended_at_utc, outcome, reason, settings_json, seed, uuid, stand_host, "
    "cycler_serial, channel";
constexpr int kRunColumnCount = 17;

}  // namespace

MergeCounts merge_into(ResultsStore& out, const std::string& source_path) {
  out.flush();
  Database& dst = out.database();
  std::unique_ptr<Database> src_db = open_for_reading(source_path);
  Database& src = *src_db;
  MergeCounts counts;
  const std::map<std::int64_t, std::int64_t> campaigns = merge_campaigns(src, dst, counts);
  const bool source_writer_alive = writer_active(source_path);

  Statement runs(src, fmt::format("SELECT id, campaign_id, {} FROM runs ORDER BY id", kRunColumns), "reading the runs");
  while (runs.step()) {
    const std::int64_t src_run = runs.column_int(0);
    const std::string uuid = runs.column_text(15);
    const std::string sha = runs.column_text(6);
    const std::string name = runs.column_text(3);
    if (auto present = id_by_uuid(dst, "runs", uuid)) {
      Statement other(dst, "SELECT experiment_sha256 FROM runs WHERE id = ?", "reading a merged run");
      other.bind(1, *present);
      other.step();
      if (other.column_text(0) != sha) {
        throw StoreError(dst.path(), fmt::format("merging run {} of {}", src_run, source_path), 0,
                         fmt::format("run {} '{}' of {} has UUID {}, as run {} of {} has, but their experiments "
                                     "differ (sha256 {} and {}): two different runs claim one identity; nothing of "
                                     "it was merged (check where each database came from)",
                                     src_run, name, source_path, uuid, *present, dst.path(), sha,
                                     other.column_text(0)));
      }
      ++counts.runs_present;
      continue;
    }
    const bool open = runs.is_null(10) && runs.column_text(11) == "running";
    if (open && source_writer_alive) {
      throw StoreError(source_path, fmt::format("merging run {}", src_run), 0,
                       fmt::format("run {} '{}' is still running (its writer holds {}); merge once it has ended",
                                   src_run, name, source_path));
    }
    Transaction tx(dst, fmt::format("merging run {} ({}) of {}", src_run, uuid, source_path));
    std::string params;
    for (int i = 0; i < kRunColumnCount; ++i) params += ", ?";
    Statement write(dst, fmt::format("INSERT INTO runs (campaign_id, {}) VALUES (?{})", kRunColumns, params),
                    "writing a run");
    if (runs.is_null(1)) {
      write.bind_null(1);
    } else {
      const auto it = campaigns.find(runs.column_int(1));
      if (it == campaigns.end()) {
        throw StoreError(source_path, fmt::format("merging run {}", src_run), 0,
                         fmt::format("run {} names campaign {}, which is not in the file", src_run,
                                     runs.column_int(1)));
      }
      write.bind(1, it->second);
    }
    for (int i = 0; i < kRunColumnCount; ++i) bind_value(write, i + 2, runs.column_value(i + 2));
    write.run();
    const std::int64_t dst_run = dst.last_insert_rowid();
    ++counts.rows_added;
    if (open) {
      // Its writer died: as the writer opening that file would mark it.
      Statement mark(dst,
                     "UPDATE runs SET outcome = 'interrupted', reason = 'the writing process stopped before the run "
                     "ended (crash, kill or power loss); rows after its last commit are missing' WHERE id = ?",
                     "marking a merged run interrupted");
      mark.bind(1, dst_run);
      mark.run();
    }

    // Its analyses: the live one was made with the run (by trigger) and takes
    // the source's, the re-analyses are copied; in id order.
    std::map<std::int64_t, std::int64_t> analyses;
    Statement read_analyses(src,
                            "SELECT id, name, kind, created_at_utc, settings_json, hilstand_version, notes "
                            "FROM analyses WHERE run_id = ? ORDER BY id",
                            "reading the run's analyses");
    read_analyses.bind(1, src_run);
    while (read_analyses.step()) {
      const std::int64_t src_analysis = read_analyses.column_int(0);
      if (read_analyses.column_text(2) == "live") {
        Statement live(dst,
                       "UPDATE analyses SET name = ?, created_at_utc = ?, settings_json = ?, hilstand_version = ?, "
                       "notes = ? WHERE run_id = ? AND kind = 'live' RETURNING id",
                       "copying the live analysis");
        live.bind(1, read_analyses.column_text(1)).bind(2, read_analyses.column_text(3));
        live.bind(3, read_analyses.column_text(4)).bind(4, read_analyses.column_text(5));
        live.bind(5, read_analyses.column_text(6)).bind(6, dst_run);
        if (!live.step()) {
          throw StoreError(dst.path(), "merging a run", 0, "the run's live analysis was not created with it");
        }
        analyses[src_analysis] = live.column_int(0);
        live.reset();
      } else {
        Statement add(dst,
                      "INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version, "
                      "notes) VALUES (?, ?, ?, ?, ?, ?, ?)",
                      "copying an analysis");
        add.bind(1, dst_run);
        for (int i = 1; i <= 6; ++i) bind_value(add, i + 1, read_analyses.column_value(i));
        add.run();
        analyses[src_analysis] = dst.last_insert_rowid();
      }
      ++counts.rows_added;
    }

    // The files it read: the bytes once (the output may hold them already), then its rows.
    Statement files(src,
                    "SELECT f.sha256, f.size_bytes, f.content FROM input_files f WHERE f.sha256 IN "
                    "(SELECT sha256 FROM run_inputs WHERE run_id = ?)",
                    "reading the run's input files");
    files.bind(1, src_run);
    Statement store_file(dst, "INSERT OR IGNORE INTO input_files (sha256, size_bytes, content) VALUES (?, ?, ?)",
                         "writing an input file");
    while (files.step()) {
      store_file.bind(1, files.column_text(0)).bind(2, files.column_int(1)).bind_blob(3, files.column_blob(2));
      store_file.run();
      counts.rows_added += dst.changes();
    }
    for (const char* table :
         {"samples", "events", "estimates", "predictions", "parasitic_estimates", "steps", "run_inputs"}) {
      counts.rows_added += copy_rows(src, dst, table, src_run, dst_run, analyses);
    }
    tx.commit();
    ++counts.runs_added;
  }
  return counts;
}

}  // namespace hilstand::store
