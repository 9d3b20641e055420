#pragma once
// The median of every value pushed so far, in O(log n) per push and O(1) per
// query, without re-sorting: two heaps split the values at the median (the
// lower half in a max-heap, the upper half in a min-heap, sizes differing by at
// most one). Used for the robust parasitic-resistance estimate, paper Eq. 15.

#include <cstddef>
#include <functional>
#include <queue>
#include <vector>

namespace hilstand {

class RunningMedian {
 public:
  void push(double value);
  // The median (the mean of the two middle values for an even count); NaN when empty.
  double median() const;
  std::size_t size() const { return lower_.size() + upper_.size(); }
  bool empty() const { return size() == 0; }
  void clear();

 private:
  std::priority_queue<double> lower_;                                            // max-heap
  std::priority_queue<double, std::vector<double>, std::greater<double>> upper_;  // min-heap
};

}  // namespace hilstand
