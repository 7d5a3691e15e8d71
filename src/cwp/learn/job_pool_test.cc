#include "cwp/learn/job_pool.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <map>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "cwp/core/error.h"

namespace cwp {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::MatchesRegex;

// The message RunJobPool throws, "" if it returns.
std::string ErrorOf(const std::vector<PoolJob>& jobs, const JobPoolOptions& o) {
  try {
    RunJobPool(jobs, o);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Jobs named a, b, ... that append their name to `ran` when they run.
struct Recorder {
  std::mutex mutex;
  std::vector<std::string> ran;

  std::vector<PoolJob> Jobs(int n) {
    std::vector<PoolJob> jobs;
    for (int i = 0; i < n; ++i) {
      const std::string name(1, static_cast<char>('a' + i));
      jobs.push_back({name, false, [this, name] {
                        std::lock_guard<std::mutex> lock(mutex);
                        ran.push_back(name);
                      }});
    }
    return jobs;
  }
};

TEST(JobPool, EveryJobRunsOnceAndPinnedJobsRunFirstOnTheCallingThread) {
  std::mutex mutex;
  std::vector<std::pair<std::string, std::thread::id>> ran;
  std::vector<PoolJob> jobs;
  for (int i = 0; i < 24; ++i) {
    const std::string name = "job" + std::to_string(i);
    jobs.push_back({name, i % 8 == 3, [&, name] {
                      std::lock_guard<std::mutex> lock(mutex);
                      ran.emplace_back(name, std::this_thread::get_id());
                    }});
  }
  std::vector<int> done;
  JobPoolOptions o;
  o.workers = 3;
  o.on_done = [&](const PoolJob&, int d, double elapsed_s) {
    EXPECT_GE(elapsed_s, 0.0);
    done.push_back(d);  // on_done runs under the pool's lock
  };
  RunJobPool(jobs, o);
  ASSERT_EQ(ran.size(), 24u);
  std::map<std::string, int> count;
  for (const auto& r : ran) ++count[r.first];
  for (const auto& j : jobs) EXPECT_EQ(count[j.name], 1) << j.name;
  std::vector<std::string> on_caller;
  for (const auto& r : ran)
    if (r.second == std::this_thread::get_id()) on_caller.push_back(r.first);
  ASSERT_GE(on_caller.size(), 3u);
  EXPECT_THAT(std::vector<std::string>(on_caller.begin(), on_caller.begin() + 3),
              ElementsAre("job3", "job11", "job19"));
  std::vector<int> expected(24);
  for (int i = 0; i < 24; ++i) expected[i] = i + 1;
  EXPECT_EQ(done, expected);
}

TEST(JobPool, AFailingJobIsNamedAndNoFurtherJobStarts) {
  Recorder r;
  auto jobs = r.Jobs(4);
  jobs[1].run = [] { throw std::runtime_error("diverged"); };
  JobPoolOptions o;
  o.workers = 1;
  EXPECT_EQ(ErrorOf(jobs, o), "b: diverged");
  EXPECT_THAT(r.ran, ElementsAre("a"));
}

// A job throwing something that is not a std::exception, on a thread of the
// pool, is an error of the pool, not std::terminate.
TEST(JobPool, AnExceptionOfAnyTypeIsAnErrorNotATermination) {
  std::vector<PoolJob> jobs;
  for (int i = 0; i < 6; ++i) jobs.push_back({"job" + std::to_string(i), false, [] { throw 42; }});
  JobPoolOptions o;
  o.workers = 3;
  EXPECT_THAT(ErrorOf(jobs, o),
              MatchesRegex("job[0-5]: an exception that is not a std::exception"));
}

// A progress callback that throws fails the pool as its job would, and no
// worker count below one leaves the jobs unrun.
TEST(JobPool, AThrowingProgressCallbackIsAFailureAndZeroWorkersIsOne) {
  Recorder r;
  const auto jobs = r.Jobs(3);
  JobPoolOptions o;
  o.workers = 0;
  o.on_done = [](const PoolJob& j, int, double) {
    if (j.name == "b") throw std::runtime_error("stderr closed");
  };
  EXPECT_EQ(ErrorOf(jobs, o), "b: after it finished: stderr closed");
  EXPECT_THAT(r.ran, ElementsAre("a", "b"));
}

TEST(JobPool, AStopReasonStopsThePoolBeforeTheNextJob) {
  Recorder r;
  const auto jobs = r.Jobs(3);
  JobPoolOptions o;
  o.workers = 1;
  o.stop_reason = [&] { return r.ran.empty() ? std::string() : std::string("rank 0 failed"); };
  EXPECT_EQ(ErrorOf(jobs, o), "rank 0 failed; stopped before b");
  EXPECT_THAT(r.ran, ElementsAre("a"));
}

// The stop check of a job of several processes asks rank 0's store, which
// throws once rank 0 is gone: on every thread of the pool, an error, named.
TEST(JobPool, AStopCheckThatThrowsIsAnErrorNotATermination) {
  Recorder r;
  const auto jobs = r.Jobs(8);
  JobPoolOptions o;
  o.workers = 3;
  o.stop_reason = []() -> std::string { throw std::runtime_error("connection reset by peer"); };
  const std::string e = ErrorOf(jobs, o);
  EXPECT_THAT(e, HasSubstr("the check whether to stop failed: connection reset by peer"));
  EXPECT_THAT(e, HasSubstr("stopped before "));
  EXPECT_TRUE(r.ran.empty());
}

}  // namespace
}  // namespace cwp
