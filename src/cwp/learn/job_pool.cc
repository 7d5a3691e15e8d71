#include "cwp/learn/job_pool.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <exception>
#include <mutex>
#include <thread>

#include "cwp/core/error.h"
#include "cwp/learn/threads.h"

namespace cwp {
namespace {

// The message of the exception being handled, whatever its type.
std::string CurrentMessage() {
  try {
    throw;
  } catch (const std::exception& e) {
    return e.what();
  } catch (...) {
    return "an exception that is not a std::exception";
  }
}

}  // namespace

void RunJobPool(const std::vector<PoolJob>& jobs, const JobPoolOptions& options) {
  std::vector<const PoolJob*> pinned, shared;
  for (const auto& j : jobs) (j.first ? pinned : shared).push_back(&j);
  std::atomic<size_t> next{0};
  // Set when reporting a failure failed too (no memory for its message, a lock
  // that cannot be taken): the pool then stops with a message of its own.
  std::atomic<bool> failed_to_report{false};
  int done = 0;
  std::mutex mutex;
  std::string error;
  const auto t0 = std::chrono::steady_clock::now();
  const auto fail = [&](const std::string& message) {
    std::lock_guard<std::mutex> lock(mutex);
    if (error.empty()) error = message;
  };
  // fail(message()) from a handler; if that fails too, the flag.
  const auto report = [&](const auto& message) noexcept {
    try {
      fail(message());
    } catch (...) {
      failed_to_report = true;
    }
  };
  const auto stopped = [&] {
    std::lock_guard<std::mutex> lock(mutex);
    return !error.empty() || failed_to_report;
  };
  // Runs `j` unless the pool has stopped; throws only while handling a failure.
  auto guarded = [&](const PoolJob& j) {
    if (stopped()) return;
    try {
      const std::string reason = options.stop_reason ? options.stop_reason() : std::string();
      if (!reason.empty()) return fail(reason + "; stopped before " + j.name);
    } catch (...) {
      return fail("stopped before " + j.name +
                  ": the check whether to stop failed: " + CurrentMessage());
    }
    try {
      j.run();
    } catch (...) {
      return fail(j.name + ": " + CurrentMessage());
    }
    try {
      std::lock_guard<std::mutex> lock(mutex);
      ++done;
      if (options.on_done) {
        const std::chrono::duration<double> elapsed = std::chrono::steady_clock::now() - t0;
        options.on_done(j, done, elapsed.count());
      }
    } catch (...) {
      fail(j.name + ": after it finished: " + CurrentMessage());
    }
  };
  auto work = [&](int w) noexcept {
    try {
      ConfigureThreads(1);  // per thread: OpenMP's thread count is per calling thread
      if (w == 0)
        for (const PoolJob* j : pinned) guarded(*j);
      for (size_t i = next++; i < shared.size(); i = next++) guarded(*shared[i]);
    } catch (...) {
      report([&] { return "worker " + std::to_string(w) + ": " + CurrentMessage(); });
    }
  };
  std::vector<std::thread> threads;
  try {
    for (int w = 1; w < std::max(1, options.workers); ++w) threads.emplace_back(work, w);
  } catch (...) {
    report([] { return "starting the pool's threads: " + CurrentMessage(); });
  }
  work(0);  // returns at once after a failure to start the others
  for (auto& t : threads) t.join();
  if (!error.empty()) throw Error(error);
  if (failed_to_report) throw Error("job pool: a failure could not be reported (out of memory?)");
}

}  // namespace cwp
