// Task<T> (src/runner/task.h): the coroutine the runner's loop is made of.

#include "runner/task.h"

#include <gtest/gtest.h>

#include <coroutine>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace hilstand {
namespace {

Task<int> forty_two() { co_return 42; }

Task<int> add(int a) {
  Task<int> inner = forty_two();
  const int b = co_await inner;
  co_return a + b;
}

Task<> fails() {
  throw std::runtime_error("inside");
  co_return;
}

Task<std::string> catches() {
  try {
    Task<> f = fails();
    co_await f;
  } catch (const std::runtime_error& e) {
    co_return std::string("caught ") + e.what();
  }
  co_return std::string("not caught");
}

// An event delivered from outside, as the orchestrator resumes a run.
struct Event {
  std::coroutine_handle<> waiting;
  int value = 0;
  bool await_ready() const noexcept { return false; }
  void await_suspend(std::coroutine_handle<> h) noexcept { waiting = h; }
  int await_resume() const noexcept { return value; }
};

Task<int> waits_twice(Event& e) {
  const int a = co_await e;
  const int b = co_await e;
  co_return a * 10 + b;
}

TEST(Task, AValueComesBackThroughNestedAwaits) {
  EXPECT_EQ(run_to_end(add(1)), 43);
}

TEST(Task, AnExceptionReachesTheAwaiter) {
  EXPECT_EQ(run_to_end(catches()), "caught inside");
  EXPECT_THROW(run_to_end(fails()), std::runtime_error);
}

TEST(Task, ATaskWaitsForWhoeverResumesIt) {
  Event e;
  Task<int> t = waits_twice(e);
  t.start();
  ASSERT_FALSE(t.done());
  e.value = 4;
  e.waiting.resume();
  ASSERT_FALSE(t.done());
  e.value = 2;
  e.waiting.resume();
  ASSERT_TRUE(t.done());
  EXPECT_EQ(t.result(), 42);
}

TEST(Task, RunToEndRefusesATaskThatWaits) {
  Event e;
  EXPECT_THROW(run_to_end(waits_twice(e)), std::logic_error);  // its frame is destroyed with the task
}

// Thousands of awaits that complete at once do not grow the stack (symmetric
// transfer): a run of 8 000 ticks awaits three calls each.
Task<long> count_to(long n) {
  long sum = 0;
  for (long k = 0; k < n; ++k) {
    Task<int> one = forty_two();
    sum += co_await one;
  }
  co_return sum;
}

TEST(Task, ManyAwaitsCompletingAtOnceRunStraightThrough) {
  EXPECT_EQ(run_to_end(count_to(200000)), 42L * 200000);
}

}  // namespace
}  // namespace hilstand
