#include "store/results_store.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include <fmt/format.h>

#include <cmath>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <utility>

#include "store/row_writer.h"
#include "store/schema.h"
#include "store/sha256.h"

namespace hilstand::store {

std::string format_utc(std::chrono::system_clock::time_point t) {
  using namespace std::chrono;
  const auto ms = duration_cast<milliseconds>(t.time_since_epoch()).count();
  std::time_t secs = static_cast<std::time_t>(ms / 1000);
  long rem = static_cast<long>(ms % 1000);
  if (rem < 0) {
    rem += 1000;
    --secs;
  }
  std::tm tm{};
  gmtime_r(&secs, &tm);
  return fmt::format("{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:03}Z", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                     tm.tm_hour, tm.tm_min, tm.tm_sec, rem);
}

namespace {

// The writer lock is an open-file-description lock on one byte of the
// database file itself, so it holds for the file (the inode), whatever path
// (a hard link, a symlink) reaches it. The byte is far beyond SQLite's own
// lock bytes (classic POSIX locks at 1 GiB .. 1 GiB + 510); on Linux OFD and
// POSIX locks conflict only where their ranges overlap, so SQLite never sees
// it. Locks beyond the end of a file are allowed and do not grow it.
constexpr off_t kWriterLockByte = off_t{1} << 62;

struct flock writer_lock_range(short type) {
  struct flock lock {};
  lock.l_type = type;
  lock.l_whence = SEEK_SET;
  lock.l_start = kWriterLockByte;
  lock.l_len = 1;
  return lock;
}

// Whether the writer byte of the open file `fd` is locked by another open file description.
bool lock_held_elsewhere(int fd) {
  struct flock lock = writer_lock_range(F_WRLCK);
  return ::fcntl(fd, F_OFD_GETLK, &lock) == 0 && lock.l_type != F_UNLCK;
}

// /proc/locks lists every lock with the inode it is on. Reading it tests the
// lock without opening the database file: closing any descriptor of a file
// drops every classic POSIX lock the process holds on it, SQLite's included,
// so a probe that opened and closed the file beside a live connection (the
// writer's own process reads its runs back) could let another process's
// connection think it is the last and remove the WAL. nullopt when
// /proc/locks cannot be read.
std::optional<bool> writer_lock_in_proc_locks(ino_t inode) {
  std::FILE* f = std::fopen("/proc/locks", "re");
  if (!f) return std::nullopt;
  // "1: OFDLCK ADVISORY  WRITE -1 fe:00:10953475 4611686018427387904 4611686018427387904"
  // The device is not compared: some file systems (btrfs subvolumes) print
  // another device number than stat gives; inode and byte are enough.
  bool found = false;
  char line[256];
  while (!found && std::fgets(line, sizeof line, f)) {
    char kind[16] = {}, mode[16] = {}, dev_ino[64] = {}, start[32] = {};
    if (std::sscanf(line, "%*s %15s %*s %15s %*s %63s %31s", kind, mode, dev_ino, start) != 4) continue;
    if (std::strcmp(kind, "OFDLCK") != 0 || std::strcmp(mode, "WRITE") != 0) continue;
    const char* ino_text = std::strrchr(dev_ino, ':');
    if (!ino_text) continue;
    found = std::strtoull(ino_text + 1, nullptr, 10) == static_cast<unsigned long long>(inode) &&
            std::strtoll(start, nullptr, 10) == static_cast<long long>(kWriterLockByte);
  }
  std::fclose(f);
  return found;
}

}  // namespace

bool writer_active(const std::string& db_path) {
  struct stat st {};
  if (::stat(db_path.c_str(), &st) != 0) return false;
  if (const auto found = writer_lock_in_proc_locks(st.st_ino)) return *found;
  // No /proc: ask the kernel on a descriptor of our own (see above for why this is the fallback).
  const UniqueFd fd(::open(db_path.c_str(), O_RDONLY | O_CLOEXEC));
  if (!fd) return false;
  return lock_held_elsewhere(fd.get());
}

std::string creation_temp_prefix(const std::string& db_path) {
  const std::filesystem::path p(db_path);
  return (p.parent_path() / fmt::format(".{}.creating-", p.filename().string())).string();
}

// The rows waiting for the next commit, with the statements that write them (prepared once, at open).
struct ResultsStore::Buffer : RowWriter {
  explicit Buffer(Database& db) : RowWriter(db) {}


  std::size_t size() const {
    return samples.size() + estimates.size() + predictions.size() + parasitic.size() + events.size() + steps.size();
  }
  void clear() {
    samples.clear();
    estimates.clear();
    predictions.clear();
    parasitic.clear();
    events.clear();
    steps.clear();
    batch_start_s.reset();
  }

  // A row with its run and analysis (nullopt: NULL, e.g. a run's own event).
  template <typename Row>
  struct Keyed {
    std::int64_t run_id;
    std::optional<std::int64_t> analysis_id;
    Row row;
  };

  std::vector<std::pair<std::int64_t, SampleRow>> samples;
  std::vector<Keyed<EstimateRow>> estimates;
  std::vector<Keyed<PredictionRow>> predictions;
  std::vector<Keyed<ParasiticRow>> parasitic;
  std::vector<Keyed<EventRow>> events;
  std::vector<std::pair<std::int64_t, StepRow>> steps;
  std::optional<double> batch_start_s;  // run time of the oldest buffered row
};

namespace {

std::string errno_text(int err) { return std::strerror(err); }

// Takes the writer lock on `fd`, a descriptor of the database file.
void lock_or_throw(const UniqueFd& fd, const std::string& db_path) {
  struct flock lock = writer_lock_range(F_WRLCK);
  if (::fcntl(fd.get(), F_OFD_SETLK, &lock) == 0) return;
  const int err = errno;
  if (err == EAGAIN || err == EACCES) {
    throw StoreError(db_path, "taking the writer lock", 0,
                     "another hilstand process is writing to this database (through this path or another name "
                     "of the same file); wait for its run to end or choose another --db");
  }
  throw StoreError(db_path, "taking the writer lock", 0, "locking the file: " + errno_text(err));
}

// Removes what a creation killed before it finished left beside `db_path`
// (the temporary file and its journal): readers never look at these names,
// and a creation still in progress holds its writer lock, so it is left alone.
void remove_stale_creations(const std::string& db_path) {
  const std::filesystem::path prefix(creation_temp_prefix(db_path));
  const std::filesystem::path dir = prefix.parent_path().empty() ? std::filesystem::path(".") : prefix.parent_path();
  const std::string name_prefix = prefix.filename().string();
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(name_prefix, 0) != 0 || name.find('-', name_prefix.size()) != std::string::npos) continue;
    const std::string temp = (dir / name).string();
    if (writer_active(temp)) continue;
    for (const char* suffix : {"-journal", "-wal", "-shm", ""}) std::filesystem::remove(temp + suffix, ec);
  }
}

// Builds a new database for `db_path` (which does not exist) under a temporary
// name in the same directory, with its schema, application id and version
// committed and synced, then moves it into place without replacing anything.
// A reader sees no file or a complete one, whenever the process is killed.
// Returns a descriptor of the new file holding the writer lock (taken before
// the file has its name, so no other writer can slip in), or none when
// another process created the file first.
UniqueFd create_database(const std::string& db_path) {
  std::string temp = creation_temp_prefix(db_path) + "XXXXXX";
  UniqueFd fd(::mkostemp(temp.data(), O_CLOEXEC));
  if (!fd) {
    throw StoreError(db_path, "creating the database", 0,
                     fmt::format("cannot create {}: {} (check that the directory exists and is writable)", temp,
                                 errno_text(errno)));
  }
  auto discard = [&] {
    ::unlink((temp + "-journal").c_str());
    ::unlink(temp.c_str());
    fd.reset();
  };
  try {
    ::fchmod(fd.get(), 0644);  // as SQLite would create it (mkstemp gives 0600)
    struct flock lock = writer_lock_range(F_WRLCK);
    if (::fcntl(fd.get(), F_OFD_SETLK, &lock) != 0) {
      throw StoreError(db_path, "creating the database", 0, "locking " + temp + ": " + errno_text(errno));
    }
    {
      Database db(temp, OpenMode::kReadWrite);
      check_and_migrate(db, true);
    }
    if (::fsync(fd.get()) != 0) {
      throw StoreError(db_path, "creating the database", 0, "syncing " + temp + ": " + errno_text(errno));
    }
    bool published = ::renameat2(AT_FDCWD, temp.c_str(), AT_FDCWD, db_path.c_str(), RENAME_NOREPLACE) == 0;
    if (!published && (errno == EINVAL || errno == ENOSYS)) {
      // A file system without RENAME_NOREPLACE: link(2) does not replace either.
      published = ::link(temp.c_str(), db_path.c_str()) == 0;
      if (published) ::unlink(temp.c_str());
    }
    if (!published) {
      const int err = errno;
      if (err == EEXIST) {
        discard();
        return {};
      }
      throw StoreError(db_path, "creating the database", 0,
                       fmt::format("moving {} into place: {}", temp, errno_text(err)));
    }
  } catch (...) {
    discard();
    throw;
  }
  // The new name is durable once the directory is synced.
  const std::filesystem::path parent = std::filesystem::path(db_path).parent_path();
  const UniqueFd dir(::open(parent.empty() ? "." : parent.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
  if (dir) ::fsync(dir.get());
  return fd;
}

// Opens `db_path` and takes the writer lock on it, creating the database
// first when there is no file. `created` says whether this call created it.
UniqueFd take_writer_lock(const std::string& db_path, bool& created) {
  remove_stale_creations(db_path);
  for (int attempt = 0; attempt < 3; ++attempt) {
    UniqueFd fd(::open(db_path.c_str(), O_RDWR | O_CLOEXEC));
    if (fd) {
      lock_or_throw(fd, db_path);
      return fd;
    }
    if (errno != ENOENT) {
      throw StoreError(db_path, "opening for writing", 0,
                       errno_text(errno) + " (check that the file and its directory exist and are writable)");
    }
    std::error_code ec;
    if (std::filesystem::is_symlink(db_path, ec)) {
      throw StoreError(db_path, "opening for writing", 0,
                       "the path is a symlink to a missing file; point it at a database or remove it");
    }
    UniqueFd created_fd = create_database(db_path);
    if (created_fd) {
      created = true;
      return created_fd;
    }
  }
  throw StoreError(db_path, "creating the database", 0,
                   "the file kept appearing and disappearing while it was being created; is another program "
                   "removing it?");
}

}  // namespace

ResultsStore::ResultsStore(std::string path, StoreOptions options) : options_(options) {
  bool created = false;
  lock_fd_ = take_writer_lock(path, created);
  try {
    // The file exists now (a new one is complete): never let SQLite create an empty one.
    db_ = std::make_unique<Database>(path, OpenMode::kReadWrite, options_.busy_timeout);
    // Identity first: never switch another program's file to WAL.
    const SchemaCheck check = check_and_migrate(*db_, true);
    report_.schema_version_found = created ? 0 : check.found_version;
    report_.created = created || check.created;
    report_.migrated = check.migrated;
    const Value mode = db_->scalar("PRAGMA journal_mode = WAL", "switching to WAL");
    if (!std::holds_alternative<std::string>(mode) || std::get<std::string>(mode) != "wal") {
      throw StoreError(path, "switching to WAL", 0,
                       "the journal mode stayed rollback (is the file on a network file system? keep it local)");
    }
    db_->exec("PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;", "setting durability");
    if (options_.max_size_bytes) {
      const std::int64_t page = db_->scalar_int("PRAGMA page_size", "reading the page size");
      db_->scalar(fmt::format("PRAGMA max_page_count = {}", std::max<std::int64_t>(1, *options_.max_size_bytes / page)),
                  "limiting the database size");
    }
    // We hold the writer lock, so a run still open was left by a writer that died.
    {
      Statement open_runs(*db_, "SELECT id FROM runs WHERE ended_at_utc IS NULL AND outcome = 'running' ORDER BY id",
                          "finding runs left open");
      while (open_runs.step()) report_.interrupted_runs.push_back(open_runs.column_int(0));
    }
    if (report_.interrupted_runs.empty()) {
      report_.quick_check = "not needed";
    } else {
      db_->exec(
          "UPDATE runs SET outcome = 'interrupted', end_kind = 'interrupted', "
          "reason = 'the writing process stopped before the run ended "
          "(crash, kill or power loss); rows after its last commit are missing' "
          "WHERE ended_at_utc IS NULL AND outcome = 'running'",
          "marking runs left open as interrupted");
      const Value result = db_->scalar("PRAGMA quick_check", "checking the database after an unclean stop");
      report_.quick_check = std::holds_alternative<std::string>(result) ? std::get<std::string>(result) : "?";
      if (report_.quick_check != "ok") {
        throw StoreError(path, "checking the database after an unclean stop", 0,
                         "PRAGMA quick_check reports: " + report_.quick_check +
                             " (recover it with `sqlite3 FILE .recover` into a new file)");
      }
    }
    buffer_ = std::make_unique<Buffer>(*db_);
  } catch (...) {
    buffer_.reset();
    db_.reset();
    throw;  // lock_fd_ closes with this half-built store: the writer lock is released
  }
}

ResultsStore::~ResultsStore() {
  try {
    flush();
  } catch (...) {
    // Nothing to do in a destructor; the runner checks write_status() before reporting.
  }
  buffer_.reset();
  db_.reset();
  lock_fd_.reset();  // releases the writer lock, after the database is closed
}

void ResultsStore::record_failure(const StoreError& e) {
  ++status_.failed_commits;
  status_.last_error = e.what();
}

std::int64_t ResultsStore::create_campaign(const CampaignHeader& c) {
  flush();
  try {
    return buffer_->write_campaign(c);  // autocommit: durable when this returns
  } catch (const StoreError& e) {
    record_failure(e);
    throw;
  }
}

std::int64_t ResultsStore::begin_run(const RunHeader& h) {
  flush();  // the previous run's rows first
  try {
    Transaction tx(*db_, "writing the run header");  // the run row and its inputs together
    const std::int64_t id = buffer_->write_run(h);
    tx.commit();  // durable when this returns
    return id;
  } catch (const StoreError& e) {
    record_failure(e);
    throw;
  }
}

void ResultsStore::maybe_flush(double time_s) {
  ++status_.rows_added;
  auto& start = buffer_->batch_start_s;
  if (!start) start = time_s;
  // A time before the batch's start is a new run's clock: commit the old batch.
  if (time_s - *start >= options_.batch_interval_s || time_s < *start || buffer_->size() >= options_.max_batch_rows) {
    flush();
  }
}

void ResultsStore::add_sample(std::int64_t run_id, const SampleRow& row) {
  buffer_->samples.emplace_back(run_id, row);
  maybe_flush(row.time_s);
}

std::optional<std::int64_t> ResultsStore::live_for(std::int64_t run_id) {
  if (auto it = live_analysis_.find(run_id); it != live_analysis_.end()) return it->second;
  const std::optional<std::int64_t> id = buffer_->find_live_analysis(run_id);
  // Not cached when missing: an unknown run's rows then fail on the run_id
  // foreign key at commit, as they always have.
  if (id) live_analysis_.emplace(run_id, *id);
  return id;
}

std::optional<std::int64_t> ResultsStore::live_analysis_id(std::int64_t run_id) { return live_for(run_id); }

void ResultsStore::add_estimate(std::int64_t run_id, const EstimateRow& row) {
  buffer_->estimates.push_back({run_id, live_for(run_id), row});
  maybe_flush(row.time_s);
}

void ResultsStore::add_prediction(std::int64_t run_id, const PredictionRow& row) {
  buffer_->predictions.push_back({run_id, live_for(run_id), row});
  maybe_flush(row.time_s);
}

void ResultsStore::add_parasitic(std::int64_t run_id, const ParasiticRow& row) {
  buffer_->parasitic.push_back({run_id, live_for(run_id), row});
  maybe_flush(row.time_s);
}

void ResultsStore::add_event(std::int64_t run_id, const EventRow& event) {
  const std::optional<std::int64_t> analysis =
      event.kind == EventKind::kDetection ? live_for(run_id) : std::optional<std::int64_t>();
  buffer_->events.push_back({run_id, analysis, event});
  ++status_.rows_added;
  flush();
}

void ResultsStore::add_step(std::int64_t run_id, const StepRow& step) {
  buffer_->steps.push_back({run_id, step});
  ++status_.rows_added;
  flush();
}

std::int64_t ResultsStore::write_analysis(const AnalysisHeader& h, const AnalysisRows& rows) {
  flush();
  const std::string operation = fmt::format("writing analysis '{}' of run {}", h.name, h.run_id);
  std::int64_t id = 0;
  try {
    Transaction tx(*db_, operation);
    {
      Statement exists(*db_, "SELECT ended_at_utc IS NOT NULL FROM runs WHERE id = ?", operation);
      exists.bind(1, h.run_id);
      if (!exists.step()) throw StoreError(path(), operation, 0, fmt::format("there is no run {}", h.run_id));
      if (exists.column_int(0) == 0) {
        throw StoreError(path(), operation, 0,
                         fmt::format("run {} has not ended (still running or interrupted before its end); "
                                     "analyse it once it has ended",
                                     h.run_id));
      }
    }
    {
      Statement taken(*db_, "SELECT id FROM analyses WHERE run_id = ? AND name = ?", operation);
      taken.bind(1, h.run_id).bind(2, h.name);
      if (taken.step()) {
        throw StoreError(path(), operation, 0,
                         fmt::format("run {} already has an analysis named '{}' (id {}); choose another --name",
                                     h.run_id, h.name, taken.column_int(0)));
      }
    }
    Statement& a = buffer_->insert_analysis;
    a.bind(1, h.run_id).bind(2, h.name).bind(3, format_utc(h.created_at)).bind(4, h.settings_json);
    a.bind(5, h.hilstand_version).bind(6, h.notes);
    a.run();
    id = db_->last_insert_rowid();
    Buffer& b = *buffer_;
    for (const auto& r : rows.estimates) b.write_estimate(h.run_id, id, r);
    for (const auto& r : rows.predictions) b.write_prediction(h.run_id, id, r);
    for (const auto& r : rows.parasitic) b.write_parasitic(h.run_id, id, r);
    for (const auto& e : rows.events) b.write_event(h.run_id, id, e);
    tx.commit();
  } catch (const StoreError& e) {
    record_failure(e);
    throw;
  }
  return id;
}

void ResultsStore::write_buffer() {
  Buffer& b = *buffer_;
  for (const auto& [run, r] : b.samples) b.write_sample(run, r);
  for (const auto& k : b.estimates) b.write_estimate(k.run_id, k.analysis_id, k.row);
  for (const auto& k : b.predictions) b.write_prediction(k.run_id, k.analysis_id, k.row);
  for (const auto& k : b.parasitic) b.write_parasitic(k.run_id, k.analysis_id, k.row);
  for (const auto& k : b.events) b.write_event(k.run_id, k.analysis_id, k.row);
  for (const auto& [run, row] : b.steps) b.write_step(run, row);
}

void ResultsStore::flush() {
  const std::size_t n = buffer_->size();
  if (n == 0) return;
  try {
    Transaction tx(*db_, fmt::format("committing {} buffered rows", n));
    write_buffer();
    tx.commit();
  } catch (const StoreError& e) {
    record_failure(e);
    throw;
  }
  status_.rows_committed += static_cast<std::int64_t>(n);
  buffer_->clear();
}

void ResultsStore::end_run(std::int64_t run_id, RunOutcome outcome, const std::string& reason,
                           std::chrono::system_clock::time_point ended_at, const std::string& cycler_serial,
                           EndKind kind) {
  if (outcome == RunOutcome::kRunning) {
    throw StoreError(path(), "writing the run's end", 0, "the outcome of an ended run cannot be 'running'");
  }
  const std::size_t n = buffer_->size();
  try {
    Transaction tx(*db_, fmt::format("ending run {}", run_id));
    write_buffer();
    buffer_->write_end(run_id, outcome, reason, ended_at, cycler_serial, kind);
    tx.commit();
  } catch (const StoreError& e) {
    record_failure(e);
    throw;
  }
  status_.rows_committed += static_cast<std::int64_t>(n);
  buffer_->clear();
}

}  // namespace hilstand::store
