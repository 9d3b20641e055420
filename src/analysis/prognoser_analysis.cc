#include "analysis/prognoser_analysis.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <thread>

namespace hilstand::analysis {
namespace {

double or_no_value(double v) { return std::isfinite(v) ? v : kNoValue; }

}  // namespace

PrognoserAnalysis::PrognoserAnalysis(std::vector<BatteryParams> packs, const PowerDemand& demand,
                                     PrognoserSettings settings, bool real_time, PredictionPool* pool)
    : prognoser_(std::move(packs), demand, [&] {
        settings.predict_inline = !real_time;
        return settings;
      }()),
      real_time_(real_time) {
  voltages_.resize(prognoser_.pack_count());
  if (real_time_) {
    worker_predictor_.emplace(prognoser_.make_mission_predictor());
    if (!pool) {
      own_pool_ = std::make_unique<PredictionPool>(1);
      pool = own_pool_.get();
    }
    pool_ = pool;
  }
}

PrognoserAnalysis::~PrognoserAnalysis() {
  // A prediction still in the pool refers to this analysis: it runs (or goes
  // stale) first. A pool of its own is then joined.
  std::unique_lock lock(mutex_);
  wake_.wait(lock, [this] { return !busy_; });
}

int PrognoserAnalysis::predictions_stale() const {
  std::lock_guard lock(mutex_);
  return stale_;
}

void PrognoserAnalysis::predict_on_worker(std::shared_ptr<const PrognoserSnapshot> snapshot) {
  pool_->submit(
      [this, snapshot] {
        PrognosisReport report = worker_predictor_->predict(*snapshot);
        std::lock_guard lock(mutex_);
        finished_ = std::move(report);
        busy_ = false;
        wake_.notify_all();
      },
      [this] {
        std::lock_guard lock(mutex_);
        ++stale_;  // it waited too long for a worker: dropped, and counted
        busy_ = false;
        wake_.notify_all();
      });
}

void PrognoserAnalysis::add_prediction(const PrognosisReport& r, AnalysisOutput& out) {
  PredictionRow row;
  row.time_s = r.time_s;
  row.soc_eom_min = r.bounds.soc_at_end.min;
  row.soc_eom_median = r.bounds.soc_at_end.median;
  row.soc_eom_max = r.bounds.soc_at_end.max;
  row.eod_time_min_s = r.bounds.end_time_s.min;
  row.eod_time_median_s = r.bounds.end_time_s.median;
  row.eod_time_max_s = r.bounds.end_time_s.max;
  row.verdict = r.bounds.verdict;
  row.probability_complete = or_no_value(r.probability);
  out.predictions.push_back(row);
  status_ = fmt::format("SOC at end {:.0f}..{:.0f} %, {}{}", 100 * r.bounds.soc_at_end.min,
                        100 * r.bounds.soc_at_end.max, to_string(row.verdict),
                        std::isfinite(r.probability) ? fmt::format(", P(complete) {:.0f} %", 100 * r.probability) : "");
}

std::string PrognoserAnalysis::status_line() const {
  if (episode_ == 0) return status_;
  const std::string rp = std::isfinite(episode_R_p_ohm_) ? fmt::format(", R_p {:.2f} ohm", episode_R_p_ohm_) : "";
  return episode_open_ ? fmt::format("{}; load detected at {:.1f} s{}", status_, onset_s_, rp)
                       : fmt::format("{}; load ended (episode {}){}", status_, episode_, rp);
}

void PrognoserAnalysis::take_finished(AnalysisOutput& out) {
  std::optional<PrognosisReport> done;
  {
    std::lock_guard lock(mutex_);
    done.swap(finished_);
  }
  if (done) add_prediction(*done, out);
}

AnalysisOutput PrognoserAnalysis::on_sample(const SampleRow& s) {
  AnalysisOutput out;
  std::copy_n(s.pack_voltage_v.begin(), std::min(voltages_.size(), s.pack_voltage_v.size()), voltages_.begin());
  PrognoserInput in;
  in.time_s = s.time_s;
  in.battery_current_a = s.battery_current_a;
  in.motor_current_a = s.cycler_current_a;
  in.pack_voltage_v = voltages_;
  const PrognoserOutput& r = prognoser_.update(in);

  for (std::size_t p = 0; p < r.packs.size(); ++p) {
    const PackEstimate& e = r.packs[p];
    EstimateRow row;
    row.time_s = s.time_s;
    row.pack = static_cast<int>(p + 1);
    row.soc = e.soc;
    row.soc_std = e.soc_std;
    row.voltage_est_v = e.voltage_est_v;
    row.innovation_v = e.fused ? e.innovation_v : kNoValue;
    row.nis = e.fused ? e.nis : kNoValue;
    out.estimates.push_back(row);
  }
  const DiagnosisSample& d = r.diagnosis;
  if (d.detected && d.episode != episode_) {
    episode_ = d.episode;
    out.events.push_back({s.time_s, EventKind::kDetection,
                          fmt::format("parasitic load detected (episode {}, onset {:.1f} s, residual {:.2f} A)",
                                      d.episode, d.onset_time_s.value_or(s.time_s), d.residual_a)});
  }
  if (!d.detected && episode_open_) {
    // A detection too (the end detector's), so it belongs to this analysis like the start.
    out.events.push_back({s.time_s, EventKind::kDetection,
                          fmt::format("parasitic load ended (episode {}, residual below the threshold from {:.1f} s; "
                                      "R_p {:.3f} ohm)",
                                      episode_, d.end_time_s.value_or(s.time_s), episode_R_p_ohm_)});
  }
  episode_open_ = d.detected;
  if (d.detected) {
    episode_R_p_ohm_ = d.R_p_median_ohm;
    onset_s_ = d.onset_time_s.value_or(s.time_s);
    ParasiticRow row{s.time_s, d.i_p_a, or_no_value(d.R_p_ohm), or_no_value(d.R_p_median_ohm)};
    row.episode = d.episode;  // the predictor is fed this episode's median only, and none between episodes
    out.parasitic = row;
  }
  if (r.prediction) {
    add_prediction(*r.prediction, out);
  }
  if (real_time_) {
    take_finished(out);
    if (r.prediction_due) {
      bool submit = false;
      {
        std::lock_guard lock(mutex_);
        if (busy_) {
          ++skipped_;  // the previous prediction is still queued or running: this one is dropped, and counted
        } else {
          busy_ = submit = true;
        }
      }
      if (submit) predict_on_worker(std::make_shared<const PrognoserSnapshot>(prognoser_.snapshot()));
    }
  }
  return out;
}

bool PrognoserAnalysis::predicting() const {
  if (!real_time_) return false;
  std::lock_guard lock(mutex_);
  return busy_;
}

AnalysisOutput PrognoserAnalysis::finish() {
  AnalysisOutput out;
  if (real_time_) {
    std::unique_lock lock(mutex_);
    wake_.wait(lock, [this] { return !busy_; });
    lock.unlock();
    take_finished(out);
  }
  if (skipped_ > 0) {
    out.events.push_back({0, EventKind::kInfo,
                          fmt::format("{} prediction(s) skipped: the previous one was still running", skipped_)});
  }
  if (const int stale = predictions_stale(); stale > 0) {
    out.events.push_back({0, EventKind::kInfo,
                          fmt::format("{} prediction(s) dropped: they waited more than {} ms for a worker", stale,
                                      pool_->max_wait().count())});
  }
  return out;
}

}  // namespace hilstand::analysis
