#include "diagnosis/running_median.h"

#include <limits>

namespace hilstand {

void RunningMedian::push(double value) {
  if (lower_.empty() || value <= lower_.top()) {
    lower_.push(value);
  } else {
    upper_.push(value);
  }
  // Rebalance so that lower_ holds ceil(n/2) values: its top is the median or the lower middle.
  if (lower_.size() > upper_.size() + 1) {
    upper_.push(lower_.top());
    lower_.pop();
  } else if (upper_.size() > lower_.size()) {
    lower_.push(upper_.top());
    upper_.pop();
  }
}

double RunningMedian::median() const {
  if (lower_.empty()) return std::numeric_limits<double>::quiet_NaN();
  if (lower_.size() > upper_.size()) return lower_.top();
  // Two middle values; +inf values (see ParasiticLoadDiagnoser) average to +inf, as they should.
  return 0.5 * (lower_.top() + upper_.top());
}

void RunningMedian::clear() {
  lower_ = {};
  upper_ = {};
}

}  // namespace hilstand
