#include "store/run_copy.h"

#include <fmt/format.h>

#include <algorithm>
#include <utility>

namespace hilstand::store {

CopyMarks no_marks() {
  CopyMarks marks(kRowTables.size() + 1, 0);
  marks[kStepMark] = -1;
  return marks;
}

RowValues run_header(const Record& run, std::optional<std::int64_t> campaign) {
  RowValues row;
  for (std::size_t i = 0; i < run.table->columns.size(); ++i) {
    const Column& c = run.table->columns[i];
    if (c.primary_key || c.set_at_end) continue;
    row.columns.push_back(c.name);
    if (c.name == "campaign_id" && campaign) {
      row.values.emplace_back(std::in_place_type<std::int64_t>, *campaign);
    } else if (c.name == "campaign_id") {
      row.values.emplace_back(std::in_place_type<std::monostate>);
    } else {
      row.values.push_back(run.values[i]);
    }
  }
  return row;
}

RowValues campaign_row(const Record& campaign) {
  RowValues row;
  for (std::size_t i = 0; i < campaign.table->columns.size(); ++i) {
    if (campaign.table->columns[i].primary_key) continue;
    row.columns.push_back(campaign.table->columns[i].name);
    row.values.push_back(campaign.values[i]);
  }
  return row;
}

struct RunCopier::Run {
  std::int64_t source_id = 0;
  std::string uuid;
  std::int64_t target_id = 0;
  std::map<std::int64_t, std::int64_t> analyses;  // source analysis id -> target's
  CopyMarks marks = no_marks();
  bool end_copied = false;
};

RunCopier::RunCopier(Journal& source, RunTarget& target, CopyOptions options)
    : source_(source), target_(target), options_(std::move(options)) {}

RunCopier::~RunCopier() = default;

std::unique_ptr<RunTarget::Transaction> RunCopier::begin(std::string_view operation) {
  struct InThePass : RunTarget::Transaction {
    void commit() override {}
  };
  if (in_pass_transaction_) return std::make_unique<InThePass>();
  return target_.begin(operation);
}

RunCopier::Run& RunCopier::run_for(const JournalRun& jr, CopyPass& pass) {
  if (auto it = runs_.find(jr.id); it != runs_.end()) return it->second;
  const std::optional<Record> r = source_.record("runs", jr.id);
  if (!r) throw StoreError(source_.path(), "copying runs", 0, fmt::format("run {} vanished", jr.id));
  Run run;
  run.source_id = jr.id;
  run.uuid = r->text("uuid");
  if (run.uuid.empty()) throw StoreError(source_.path(), "copying runs", 0, fmt::format("run {} has no UUID", jr.id));

  std::optional<std::int64_t> campaign;
  if (const auto* source_campaign = std::get_if<std::int64_t>(&r->at("campaign_id"))) {
    if (auto it = campaigns_.find(*source_campaign); it != campaigns_.end()) {
      campaign = it->second;
    } else {
      const std::optional<Record> c = source_.record("campaigns", *source_campaign);
      if (!c || c->text("uuid").empty()) {
        throw StoreError(source_.path(), "copying runs", 0,
                         fmt::format("run {} names campaign {}, which is missing or has no UUID", jr.id,
                                     *source_campaign));
      }
      const auto tx = begin("copying a campaign");
      const auto [id, copied] = target_.campaign(*c);
      tx->commit();
      ++(copied ? pass.campaigns_created : pass.campaigns_present);
      campaigns_[*source_campaign] = id;
      campaign = id;
    }
  }

  const std::optional<RunTarget::FoundRun> found = target_.find_run(run.uuid);
  if (found) {
    if (found->experiment_sha256 != r->text("experiment_sha256") || found->started_at_utc != r->text("started_at_utc")) {
      throw StoreError(source_.path(), "copying runs", 0,
                       fmt::format("run {} '{}' (UUID {}) is in {} with another experiment or start time: two "
                                   "different runs share a UUID; nothing of it was copied (check where each "
                                   "database came from)",
                                   jr.id, r->text("experiment_name"), run.uuid, target_.describe()));
    }
    run.target_id = found->id;
    run.end_copied = found->end_copied;
    run.marks = found->marks;
    if (run.end_copied) ++pass.runs_present;
  }
  if (!run.end_copied && options_.whole_runs && jr.outcome == RunOutcome::kRunning && options_.source_writer_alive) {
    throw StoreError(source_.path(), fmt::format("copying run {}", jr.id), 0,
                     fmt::format("run {} '{}' is still running (its writer holds {}); merge once it has ended", jr.id,
                                 r->text("experiment_name"), source_.path()));
  }
  if (!found) {
    // The run, its inputs and (by the trigger) its live analysis, together.
    const auto tx = begin("copying a run");
    run.target_id = target_.add_run(*r, campaign, source_.inputs(jr.id));
    tx->commit();
    ++pass.runs_created;
  }
  if (options_.on_run) options_.on_run(run.source_id, run.end_copied);
  return runs_.emplace(jr.id, std::move(run)).first->second;
}

void RunCopier::map_analyses(Run& run) {
  for (const AnalysisRecord& a : source_.analyses(run.source_id)) {
    if (run.analyses.count(a.id)) continue;
    const auto tx = begin("copying an analysis");
    run.analyses[a.id] = target_.analysis(run.target_id, a);
    tx->commit();
  }
}

std::int64_t RunCopier::copy_table(Run& run, std::size_t t, std::int64_t budget, CopyMarks& marks) {
  const ExportTable table = kRowTables[t];
  const RowTable& spec = row_table(table);
  const std::unique_ptr<RunTarget::RowSink> sink = target_.rows(table, run.target_id);
  std::int64_t last = marks[t];
  const std::int64_t n = source_.read_rows_after(table, run.source_id, marks[t], budget, [&](const JournalRow& row) {
    last = row.rowid;
    std::optional<std::int64_t> analysis;
    if (spec.analysis_column >= 0 && row.analysis_id) {
      const auto it = run.analyses.find(*row.analysis_id);
      if (it == run.analyses.end()) {
        throw StoreError(source_.path(), "copying runs", 0,
                         fmt::format("a row of {} (rowid {}) names analysis {}, which run {} does not have", spec.name,
                                     row.rowid, *row.analysis_id, run.source_id));
      }
      analysis = it->second;
    }
    sink->add(row, analysis);
  });
  if (n > 0) {
    sink->finish();
    marks[t] = last;
  }
  return n;
}

CopyPass RunCopier::pass() {
  CopyPass pass;
  // One snapshot of the source for the whole pass: a run read as ended here
  // has every one of its rows in the same snapshot (the writer commits a
  // run's end with its last rows).
  const ReadTransaction snapshot = source_.snapshot();
  const bool resumes = target_.resumes();
  const std::unique_ptr<RunTarget::Transaction> whole = resumes ? nullptr : target_.begin("copying runs");
  in_pass_transaction_ = !resumes;
  struct EndOfPass {
    bool& in_transaction;
    ~EndOfPass() { in_transaction = false; }
  } end_of_pass{in_pass_transaction_};
  const std::int64_t max_rows = resumes ? options_.max_rows_per_transaction : std::numeric_limits<std::int64_t>::max();
  const int max_transactions = resumes ? options_.max_transactions_per_pass : std::numeric_limits<int>::max();
  std::vector<JournalRun> pending = source_.runs([&](std::int64_t id) {
    const auto it = runs_.find(id);
    return it == runs_.end() || !it->second.end_copied;
  });
  // Round robin: a pass that stopped at its transaction limit is followed by
  // one that starts where it stopped, so with many busy runs none waits
  // behind the others.
  std::rotate(pending.begin(),
              std::find_if(pending.begin(), pending.end(), [&](const JournalRun& r) { return r.id >= resume_at_; }),
              pending.end());
  std::vector<Run*> runs;
  for (JournalRun& jr : pending) {
    Run& run = run_for(jr, pass);
    if (options_.whole_runs && jr.outcome == RunOutcome::kRunning && !options_.source_writer_alive) {
      // Its writer died: as the writer opening that file would mark it.
      jr.outcome = RunOutcome::kInterrupted;
      jr.end_kind = EndKind::kInterrupted;
      jr.reason = "the writing process stopped before the run ended (crash, kill or power loss); rows after its last "
                  "commit are missing";
    }
    if (!run.end_copied) map_analyses(run);
    runs.push_back(&run);
  }
  // Transactions of up to the row budget each, many runs in one (a commit is
  // an fsync: one per run would not keep up with hundreds of channels); a
  // run's end in the transaction that takes its last rows.
  std::size_t next = 0;
  int transactions = 0;
  while (next < runs.size()) {
    if (transactions++ >= max_transactions) break;
    struct Done {
      Run* run;
      CopyMarks marks;
      bool ends;
    };
    std::vector<Done> done;
    const auto tx = begin("copying rows");
    std::int64_t budget = max_rows;
    while (next < runs.size() && budget > 0) {
      Run& run = *runs[next];
      if (run.end_copied) {
        ++next;
        continue;
      }
      const JournalRun& jr = pending[next];
      CopyMarks marks = run.marks;
      for (std::size_t t = 0; t < kRowTables.size() && budget > 0; ++t) budget -= copy_table(run, t, budget, marks);
      const bool drained = budget > 0;
      bool ends = false;
      if (drained) {
        for (const StepRow& st : source_.steps_after(run.source_id, marks[kStepMark])) {
          target_.add_step(run.target_id, st);
          marks[kStepMark] = st.index;
        }
        ends = jr.outcome != RunOutcome::kRunning;
        if (ends) target_.end_run(run.target_id, jr);
        ++next;
      }
      done.push_back({&run, std::move(marks), ends});
    }
    tx->commit();
    // Only now are the marks the target's.
    for (Done& d : done) {
      d.run->marks = std::move(d.marks);
      if (d.ends) {
        d.run->end_copied = true;
        ++pass.runs_ended;
        if (options_.on_run) options_.on_run(d.run->source_id, true);
      }
    }
    pass.rows += max_rows - budget;
  }
  pass.caught_up = next >= runs.size();
  resume_at_ = pass.caught_up ? 0 : pending[next].id;
  if (whole) whole->commit();
  return pass;
}

std::vector<RunCopyState> RunCopier::state() {
  // The runs and their counts from one snapshot.
  const ReadTransaction snapshot = source_.snapshot();
  std::vector<RunCopyState> out;
  for (const JournalRun& jr : source_.runs()) {
    RunCopyState r;
    r.source_run_id = jr.id;
    r.uuid = jr.uuid;
    r.outcome = jr.outcome;
    const auto it = runs_.find(jr.id);
    r.end_copied = it != runs_.end() && it->second.end_copied;
    for (std::size_t t = 0; t < kRowTables.size(); ++t) {
      r.rows_behind += source_.count_rows_after(kRowTables[t], jr.id, it != runs_.end() ? it->second.marks[t] : 0);
    }
    out.push_back(std::move(r));
  }
  return out;
}

}  // namespace hilstand::store
