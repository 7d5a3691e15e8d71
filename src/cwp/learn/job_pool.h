#pragma once
// A pool of threads for independent training jobs (the pipeline's baselines
// stage: every algorithm x seed), each thread on one libtorch thread.
// Torch-free.
#include <functional>
#include <string>
#include <vector>

namespace cwp {

/// One job of RunJobPool.
struct PoolJob {
  std::string name;    ///< named in errors and progress
  bool first = false;  ///< on worker 0 only, before its other jobs, in order
  std::function<void()> run;
};

struct JobPoolOptions {
  int workers = 1;  ///< threads, the calling thread included (< 1: one)
  /// Asked before each job starts: a non-empty reason stops the pool
  /// ("REASON; stopped before JOB"). An error it throws stops the pool too.
  std::function<std::string()> stop_reason;
  /// Called (under the pool's lock) after each job that finished, with the
  /// count finished so far and the seconds since the pool started.
  std::function<void(const PoolJob&, int done, double elapsed_s)> on_done;
};

/// Runs `jobs` on options.workers threads; the jobs flagged `first` run on the
/// calling thread (worker 0) before anything else there (D-learning: its
/// semidefinite programs run one at a time). Once a job fails or `stop_reason`
/// gives one, no further job starts; after every thread has stopped, throws
/// cwp::Error with the first failure, naming its job. No exception escapes a
/// thread (whatever its type), so a failure never terminates the process.
void RunJobPool(const std::vector<PoolJob>& jobs, const JobPoolOptions& options);

}  // namespace cwp
