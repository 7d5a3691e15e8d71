#include "cwp/learn/job_channel.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "cwp/core/error.h"
#include "cwp/core/test_temp.h"

namespace cwp {
namespace {

using ::testing::HasSubstr;

// Runs body(channel) on `world` threads, each one process of a job over a real
// TCPStore on the loopback; returns each rank's error message ("" if none).
std::vector<std::string> RunJob(int world, const std::function<void(JobChannel&)>& body,
                                double silence_s = 120) {
  const std::string master = "127.0.0.1:" + std::to_string(testing_util::FreeTcpPort());
  std::vector<std::string> errors(world);
  std::vector<std::thread> ranks;
  for (int r = 0; r < world; ++r)
    ranks.emplace_back([&, r] {
      try {
        DistributedOptions o;
        o.world_size = world;
        o.rank = r;
        o.master = master;
        o.timeout_s = 60;
        o.silence_s = silence_s;
        JobChannel job(o);
        body(job);
      } catch (const std::exception& e) {
        errors[r] = e.what();
      }
    });
  for (auto& t : ranks) t.join();
  return errors;
}

TEST(JobChannel, StepGathersEveryPartAtRankZeroInRankOrder) {
  std::vector<std::string> merged;
  const auto errors = RunJob(3, [&](JobChannel& job) {
    for (int step = 0; step < 2; ++step)
      job.Step(
          [&] { return "rank " + std::to_string(job.rank()) + " step " + std::to_string(step); },
          [&](const std::vector<std::string>& all) {
            EXPECT_EQ(job.rank(), 0);
            merged.insert(merged.end(), all.begin(), all.end());
          });
  });
  EXPECT_THAT(errors, ::testing::Each(""));
  EXPECT_EQ(merged, (std::vector<std::string>{"rank 0 step 0", "rank 1 step 0", "rank 2 step 0",
                                              "rank 0 step 1", "rank 1 step 1", "rank 2 step 1"}));
}

TEST(JobChannel, AFailureInAnyProcessFailsTheStepEverywhere) {
  // A worker's part throws: rank 0 fails naming it, the third process fails
  // with rank 0's outcome; none waits for the timeout.
  auto errors = RunJob(3, [](JobChannel& job) {
    job.Step(
        [&] {
          if (job.rank() == 1) throw Error("the camera file is missing");
          return std::string("ok");
        },
        [](const std::vector<std::string>&) {});
  });
  EXPECT_EQ(errors[1], "the camera file is missing");
  EXPECT_THAT(errors[0], HasSubstr("rank 1 failed: the camera file is missing"));
  EXPECT_THAT(errors[2], HasSubstr("rank 0 failed: "));
  // Rank 0's merge throws: every worker learns it.
  errors = RunJob(2, [](JobChannel& job) {
    job.Step([] { return std::string("{"); },
             [](const std::vector<std::string>&) { throw Error("rank 1's runs are not JSON"); });
  });
  EXPECT_EQ(errors[0], "rank 1's runs are not JSON");
  EXPECT_THAT(errors[1], HasSubstr("rank 0 failed: rank 1's runs are not JSON"));
}

TEST(JobChannel, AgreeStopsEveryProcessWhenOneDiffers) {
  const auto same = RunJob(2, [](JobChannel& job) { job.Agree("options", "a"); });
  EXPECT_THAT(same, ::testing::Each(""));
  const auto errors = RunJob(3, [](JobChannel& job) {
    job.Agree("options", job.rank() == 2 ? "b" : "a");
    ADD_FAILURE() << "rank " << job.rank() << " went on";
  });
  EXPECT_THAT(errors[2], HasSubstr("rank 2's options differs from rank 0's"));
  EXPECT_THAT(errors[0], HasSubstr("rank 2 failed"));
  EXPECT_THAT(errors[1], HasSubstr("rank 0 failed"));
}

TEST(JobChannel, APartLongerThanTheSilenceLimitIsWaitedForByItsHeartbeat) {
  // Rank 1 works more than twice the silence limit on its part; its heartbeat
  // keeps rank 0 waiting, and the step succeeds.
  std::vector<std::string> merged;
  const auto errors = RunJob(
      2,
      [&](JobChannel& job) {
        job.Step(
            [&] {
              if (job.rank() == 1) std::this_thread::sleep_for(std::chrono::milliseconds(7000));
              return std::to_string(job.rank());
            },
            [&](const std::vector<std::string>& all) { merged = all; }, 3600);
      },
      /*silence_s=*/3.0);
  EXPECT_THAT(errors, ::testing::Each(""));
  EXPECT_EQ(merged, (std::vector<std::string>{"0", "1"}));
}

TEST(JobChannel, AProcessGoneSilentStopsTheStepNamingIt) {
  // Rank 1 joins and then never works on the step (as a process whose machine
  // stopped would): rank 0 stops after the silence limit, not the step's
  // hour-long wait, naming it.
  std::atomic<bool> rank_zero_done{false};
  const auto errors = RunJob(
      2,
      [&](JobChannel& job) {
        if (job.rank() == 1) {
          while (!rank_zero_done) std::this_thread::sleep_for(std::chrono::milliseconds(10));
          return;
        }
        try {
          job.Step([] { return std::string("0"); }, {}, 3600);
        } catch (...) {
          rank_zero_done = true;
          throw;
        }
        rank_zero_done = true;
      },
      /*silence_s=*/1.0);
  EXPECT_THAT(errors[0], HasSubstr("rank 1 has sent no sign of life for 1 s"));
  EXPECT_EQ(errors[1], "");
}

TEST(JobChannel, AProcessAtWorkLearnsThatRankZeroFailedTheStep) {
  // Rank 0's part fails at once; rank 1, between the jobs of a long part, sees
  // it and stops instead of finishing.
  std::atomic<bool> seen{false};
  const auto errors = RunJob(2, [&](JobChannel& job) {
    EXPECT_FALSE(job.RankZeroFailedThisStep());  // outside a step
    job.Step(
        [&] {
          if (job.rank() == 0) throw Error("the data set is corrupted");
          for (int k = 0; k < 6000 && !seen; ++k) {
            seen = job.RankZeroFailedThisStep();
            std::this_thread::sleep_for(std::chrono::milliseconds(10));
          }
          if (seen) throw Error("stopped: rank 0 failed");
          return std::string("finished");
        },
        {}, 3600);
  });
  EXPECT_TRUE(seen);
  EXPECT_EQ(errors[0], "the data set is corrupted");
  EXPECT_EQ(errors[1], "stopped: rank 0 failed");
}

TEST(JobChannel, AProcessThatLeavesBeforeItsPartStopsTheStepAtOnce) {
  // Rank 1 stops before the step (an error of its own outside any step): its
  // channel leaves the job, and rank 0 says so without waiting for the silence
  // limit (two minutes here).
  const auto errors = RunJob(2, [](JobChannel& job) {
    if (job.rank() == 1) return;
    job.Step([] { return std::string("0"); }, {}, 3600);
  });
  EXPECT_THAT(errors[0], HasSubstr("rank 1 left the job without its part of the step"));
  EXPECT_EQ(errors[1], "");
}

// Rank 0 is a child process that joins the job and dies; rank 1's part then
// fails. Telling rank 0 fails as well (its store went with it), and the part's
// own error is the one rank 1 reports, not the store's.
TEST(JobChannel, APartsErrorIsReportedWhenRankZeroIsGone) {
  DistributedOptions o;
  o.world_size = 2;
  o.master = "127.0.0.1:" + std::to_string(testing_util::FreeTcpPort());
  o.timeout_s = 60;
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // Gone as a crashed process goes: without leaving the job, and without
    // running the destructors of the parent's objects or gtest's output.
    o.rank = 0;
    try {
      new JobChannel(o);  // NOLINT: never destroyed, on purpose
    } catch (...) {
      ::_exit(1);
    }
    ::_exit(0);
  }
  std::string error;
  int status = -1;
  try {
    o.rank = 1;
    JobChannel job(o);
    job.Step(
        [&]() -> std::string {
          EXPECT_EQ(::waitpid(child, &status, 0), child);
          throw Error("the part failed");
        },
        {}, 3600);
  } catch (const std::exception& e) {
    error = e.what();
  }
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(error, "the part failed");
}

}  // namespace
}  // namespace cwp
