#pragma once
// Task<T>: a coroutine returning T, started when it is awaited or when its
// owner calls start(), and resuming whoever awaited it when it ends. An
// exception inside is rethrown to the awaiter.
//
// Awaited, a task is run at once inside the awaiter's await_suspend; if it
// ends there, the awaiter goes on without suspending, so a chain of awaits
// that all complete at once (a single run: every device call answers at once)
// never nests: the stack does not grow with the number of awaits. (Symmetric
// transfer alone would need the compiler to make every transfer a tail call,
// which it does not under AddressSanitizer: a run overflowed its stack after
// about 200 ticks there.) Only a task that suspends and is resumed later, by
// whoever completes what it waits for, resumes its awaiter from its end.
//
// The runner's loop is one (runner.h): its per-tick device calls are awaited,
// so a single run drives its own devices straight through (every await
// completes at once), while the orchestrator drives many runs on one thread,
// resuming each as the replies its calls wait for arrive (orchestrator.h).

#include <coroutine>
#include <exception>
#include <optional>
#include <stdexcept>
#include <utility>

namespace hilstand {

template <typename T = void>
class Task;

namespace task_detail {

struct PromiseBase {
  std::coroutine_handle<> continuation = std::noop_coroutine();
  std::exception_ptr error;
  // Being run inside its awaiter's await_suspend: at its end it returns there
  // rather than resuming the awaiter (which has not suspended).
  bool inline_start = false;

  std::suspend_always initial_suspend() noexcept { return {}; }
  struct FinalAwaiter {
    bool await_ready() noexcept { return false; }
    template <typename Promise>
    std::coroutine_handle<> await_suspend(std::coroutine_handle<Promise> h) noexcept {
      if (h.promise().inline_start) return std::noop_coroutine();
      return h.promise().continuation;
    }
    void await_resume() noexcept {}
  };
  FinalAwaiter final_suspend() noexcept { return {}; }
  void unhandled_exception() { error = std::current_exception(); }
};

template <typename T>
struct Promise : PromiseBase {
  std::optional<T> value;
  Task<T> get_return_object();
  template <typename U>
  void return_value(U&& v) {
    value.emplace(std::forward<U>(v));
  }
  T take() {
    if (error) std::rethrow_exception(error);
    return std::move(*value);
  }
};

template <>
struct Promise<void> : PromiseBase {
  Task<void> get_return_object();
  void return_void() {}
  void take() {
    if (error) std::rethrow_exception(error);
  }
};

}  // namespace task_detail

template <typename T>
class [[nodiscard]] Task {
 public:
  using promise_type = task_detail::Promise<T>;
  using Handle = std::coroutine_handle<promise_type>;

  explicit Task(Handle h) : h_(h) {}
  Task(Task&& other) noexcept : h_(std::exchange(other.h_, {})) {}
  Task& operator=(Task&& other) noexcept {
    if (this != &other) {
      if (h_) h_.destroy();
      h_ = std::exchange(other.h_, {});
    }
    return *this;
  }
  Task(const Task&) = delete;
  Task& operator=(const Task&) = delete;
  ~Task() {
    if (h_) h_.destroy();
  }

  // Awaited from another coroutine: runs it now; the awaiter suspends only if
  // it did not end, and is then resumed by its end.
  bool await_ready() const noexcept { return false; }
  bool await_suspend(std::coroutine_handle<> awaiter) noexcept {
    auto& p = h_.promise();
    p.continuation = awaiter;
    p.inline_start = true;
    h_.resume();
    p.inline_start = false;
    return !h_.done();
  }
  T await_resume() { return h_.promise().take(); }

  // Driven from plain code: start() runs it until it first waits (or ends);
  // whoever completes what it waits for resumes it.
  void start() { h_.resume(); }
  bool done() const { return h_ && h_.done(); }
  // Its value (or its exception) once done().
  T result() {
    if (!done()) throw std::logic_error("Task::result() before the task ended");
    return h_.promise().take();
  }

 private:
  Handle h_;
};

namespace task_detail {
template <typename T>
Task<T> Promise<T>::get_return_object() {
  return Task<T>(std::coroutine_handle<Promise<T>>::from_promise(*this));
}
inline Task<void> Promise<void>::get_return_object() {
  return Task<void>(std::coroutine_handle<Promise<void>>::from_promise(*this));
}
}  // namespace task_detail

// (GCC 12: await a Task or an awaiter held in a named variable, not a
// temporary; a temporary with a destructor in a co_await is destroyed twice.)

// Runs a task whose every await completes at once (a single run on its own
// devices) and returns its value. A task that waits for something is a bug
// here: it is said, not hung on.
template <typename T>
T run_to_end(Task<T> task) {
  task.start();
  if (!task.done()) throw std::logic_error("run_to_end: the task waits for an event nobody will deliver");
  return task.result();
}

}  // namespace hilstand
