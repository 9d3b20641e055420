#include "store/merge.h"

#include <fmt/format.h>

#include <map>
#include <optional>

#include "store/results_reader.h"
#include "store/sqlite.h"
#include "store/tables.h"

namespace hilstand::store {
namespace {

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
        write.bind(i + 1, read.column_value(i));
      }
    }
    write.run();
    ++rows;
  }
  return rows;
}

// "?, ?, ?" for `n` parameters.
std::string placeholders(std::size_t n) {
  std::string s;
  for (std::size_t i = 0; i < n; ++i) s += i ? ", ?" : "?";
  return s;
}

std::optional<std::int64_t> id_by_uuid(Database& db, const std::string& table, const std::string& uuid) {
  Statement s(db, fmt::format("SELECT id FROM {} WHERE uuid = ?", table), "finding by UUID");
  s.bind(1, uuid);
  if (!s.step()) return std::nullopt;
  return s.column_int(0);
}

// The campaigns of the source: each one the output lacks copied; source id -> output id.
std::map<std::int64_t, std::int64_t> merge_campaigns(Database& src, Database& dst, MergeCounts& counts) {
  constexpr std::string_view kId[] = {"id"};
  const Table& campaigns = table("campaigns");
  const std::vector<std::string_view> columns = campaigns.names(kId);  // read after the id
  const int uuid = campaigns.index_of("uuid");  // id is the first column: a row's index is the table's
  std::map<std::int64_t, std::int64_t> ids;
  Statement read(src, fmt::format("SELECT id, {} FROM campaigns ORDER BY id", campaigns.column_list(kId)),
                 "reading the campaigns");
  while (read.step()) {
    const std::int64_t id = read.column_int(0);
    const std::string uuid_text = read.column_text(uuid);
    if (auto present = id_by_uuid(dst, "campaigns", uuid_text)) {
      ids[id] = *present;
      ++counts.campaigns_present;
      continue;
    }
    Transaction tx(dst, fmt::format("merging campaign {} ({})", id, uuid_text));
    Statement write(dst,
                    fmt::format("INSERT INTO campaigns ({}) VALUES ({})", campaigns.column_list(kId),
                                placeholders(columns.size())),
                    "writing a campaign");
    for (std::size_t i = 1; i <= columns.size(); ++i) {
      write.bind(static_cast<int>(i), read.column_value(static_cast<int>(i)));
    }
    write.run();
    ids[id] = dst.last_insert_rowid();
    tx.commit();
    ++counts.campaigns_added;
  }
  return ids;
}

// A run's analyses, in id order: the live one was made with the run (by
// trigger) and takes the source's, the re-analyses are copied. Source id ->
// output id.
std::map<std::int64_t, std::int64_t> merge_analyses(Database& src, Database& dst, std::int64_t src_run,
                                                    std::int64_t dst_run, MergeCounts& counts) {
  std::map<std::int64_t, std::int64_t> analyses;
  constexpr std::string_view kKeys[] = {"id", "run_id"};
  const Table& analysis_table = table("analyses");
  const std::vector<std::string_view> columns = analysis_table.names(kKeys);
  Statement read_analyses(
      src, fmt::format("SELECT id, {} FROM analyses WHERE run_id = ? ORDER BY id", analysis_table.column_list(kKeys)),
      "reading the run's analyses");
  read_analyses.bind(1, src_run);
  std::string live_sets;  // every column but the keys and the kind, which the trigger set
  for (const std::string_view column : columns) {
    if (column != "kind") live_sets += fmt::format("{}{} = ?", live_sets.empty() ? "" : ", ", column);
  }
  const int kind_at = analysis_table.index_of("kind") - 1;  // in a row read after the id: run_id is not read
  while (read_analyses.step()) {
    const std::int64_t src_analysis = read_analyses.column_int(0);
    if (read_analyses.column_text(kind_at) == "live") {
      Statement live(dst, fmt::format("UPDATE analyses SET {} WHERE run_id = ? AND kind = 'live' RETURNING id", live_sets),
                     "copying the live analysis");
      int p = 1;
      for (std::size_t i = 0; i < columns.size(); ++i) {
        if (columns[i] != "kind") live.bind(p++, read_analyses.column_value(static_cast<int>(i) + 1));
      }
      live.bind(p, dst_run);
      if (!live.step()) throw StoreError(dst.path(), "merging a run", 0, "the run's live analysis was not created with it");
      analyses[src_analysis] = live.column_int(0);
      live.reset();
    } else {
      Statement add(dst,
                    fmt::format("INSERT INTO analyses (run_id, {}) VALUES ({})", analysis_table.column_list(kKeys),
                                placeholders(columns.size() + 1)),
                    "copying an analysis");
      add.bind(1, dst_run);
      for (std::size_t i = 0; i < columns.size(); ++i) {
        add.bind(static_cast<int>(i) + 2, read_analyses.column_value(static_cast<int>(i) + 1));
      }
      add.run();
      analyses[src_analysis] = dst.last_insert_rowid();
    }
    ++counts.rows_added;
  }
  return analyses;
}

// The bytes of the files a run read, each once (the output may hold them already).
void merge_input_files(Database& src, Database& dst, std::int64_t src_run, MergeCounts& counts) {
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
}

// The runs columns a merge copies as they are (all but the id and the
// campaign, which is the output's), and where the ones it looks at are in a
// row read as SELECT id, campaign_id, <these>.
struct RunColumns {
  static constexpr std::string_view kRenumbered[] = {"id", "campaign_id"};
  const Table& runs = table("runs");
  const std::string list = runs.column_list(kRenumbered);
  const std::size_t count = runs.columns.size() - 2;
  // SELECT id, campaign_id, ... keeps the table's order, so a column's index in the row is its own.
  int at(std::string_view column) const { return runs.index_of(column); }
};

}  // namespace

MergeCounts merge_into(ResultsStore& out, const std::string& source_path) {
  out.flush();
  Database& dst = out.database();
  std::unique_ptr<Database> src_db = open_for_reading(source_path);
  Database& src = *src_db;
  MergeCounts counts;
  const std::map<std::int64_t, std::int64_t> campaigns = merge_campaigns(src, dst, counts);
  const bool source_writer_alive = writer_active(source_path);

  const RunColumns c;
  Statement runs(src, fmt::format("SELECT id, campaign_id, {} FROM runs ORDER BY id", c.list), "reading the runs");
  while (runs.step()) {
    const std::int64_t src_run = runs.column_int(0);
    const std::string uuid = runs.column_text(c.at("uuid"));
    const std::string sha = runs.column_text(c.at("experiment_sha256"));
    const std::string name = runs.column_text(c.at("experiment_name"));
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
    const bool open = runs.is_null(c.at("ended_at_utc")) && runs.column_text(c.at("outcome")) == "running";
    if (open && source_writer_alive) {
      throw StoreError(source_path, fmt::format("merging run {}", src_run), 0,
                       fmt::format("run {} '{}' is still running (its writer holds {}); merge once it has ended",
                                   src_run, name, source_path));
    }
    Transaction tx(dst, fmt::format("merging run {} ({}) of {}", src_run, uuid, source_path));
    Statement write(dst,
                    fmt::format("INSERT INTO runs (campaign_id, {}) VALUES ({})", c.list, placeholders(c.count + 1)),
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
    for (int i = 2; i < static_cast<int>(c.count) + 2; ++i) write.bind(i, runs.column_value(i));
    write.run();
    const std::int64_t dst_run = dst.last_insert_rowid();
    ++counts.rows_added;
    if (open) {
      // Its writer died: as the writer opening that file would mark it.
      Statement mark(dst,
                     "UPDATE runs SET outcome = 'interrupted', end_kind = 'interrupted', "
                     "reason = 'the writing process stopped before the run "
                     "ended (crash, kill or power loss); rows after its last commit are missing' WHERE id = ?",
                     "marking a merged run interrupted");
      mark.bind(1, dst_run);
      mark.run();
    }

    const std::map<std::int64_t, std::int64_t> analyses = merge_analyses(src, dst, src_run, dst_run, counts);
    merge_input_files(src, dst, src_run, counts);
    // Every other table of a run's rows, as described (the journal's forwarding notes stay the journal's).
    for (const Table& t : tables()) {
      if (t.index_of("run_id") < 0 || t.name == "analyses" || t.kind == TableKind::kJournal) continue;
      counts.rows_added += copy_rows(src, dst, std::string(t.name), src_run, dst_run, analyses);
    }
    tx.commit();
    ++counts.runs_added;
  }
  return counts;
}

}  // namespace hilstand::store
