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
  /// Asked before each job starts, from any of the pool's threads at once: a
  /// non-empty reason stops the pool ("REASON; stopped before JOB"); an error
  /// it throws stops the pool too ("stopped before JOB: the check whether to
  /// stop failed: ...").
  std::function<std::string()> stop_reason;
  /// Called under the pool's lock after each job that finished, with the count
  /// finished so far (1, 2, ... in order) and the seconds since the pool
  /// started. An error it throws fails the pool like the job's own.
  std::function<void(const PoolJob&, int done, double elapsed_s)> on_done;
};

/// Runs `jobs` on options.workers threads; the jobs flagged `first` run on the
/// calling thread (worker 0) before anything else there (D-learning: its
/// semidefinite programs run one at a time). Once a job has failed or
/// `stop_reason` has given one, no job starts that has not already passed its
/// check; after every thread has stopped, throws cwp::Error with the first
/// failure ("JOB: message" for a job's). An exception of any type from a job
/// or a callback is such a failure: none leaves a thread of the pool, so none
/// terminates the process.
void RunJobPool(const std::vector<PoolJob>& jobs, const JobPoolOptions& options);

}  // namespace cwp
