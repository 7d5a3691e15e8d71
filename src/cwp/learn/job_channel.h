#pragma once
// One process's connection to the other processes of a distributed job
// (DistributedOptions: libtorch's c10d, a TCPStore at rank 0 and a Gloo group),
// for work that exchanges bytes rather than tensors: the evaluation's rollouts
// split across processes, the pipeline's hand-offs between rank 0 and the
// others (docs/distributed.md). Torch-free; the training layers reach the Gloo
// group behind it through learn/data_parallel.h.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "cwp/core/distributed_options.h"

namespace cwp {

class DataParallelGroup;

class JobChannel {
 public:
  /// Joins the job (rank 0 serves the store): throws cwp::Error naming the
  /// master when the rendezvous fails or times out. options.enabled() required.
  explicit JobChannel(const DistributedOptions& options);
  ~JobChannel();
  JobChannel(const JobChannel&) = delete;
  JobChannel& operator=(const JobChannel&) = delete;

  int rank() const;
  int size() const;
  const DistributedOptions& options() const { return options_; }

  /// Every process's `mine` at rank 0, in rank order; the others get {}. Every
  /// process calls the gathers of a job in the same order. A process that
  /// cannot deliver calls Fail instead, and rank 0 throws cwp::Error naming it
  /// and its message rather than waiting for it; so it does for a process whose
  /// heartbeat (posted while it works on a Step) has been silent for
  /// options.silence_s.
  /// Rank 0 waits at most `wait_s` for each process (< 0: the collectives'
  /// timeout).
  std::vector<std::string> GatherToRankZero(const std::string& mine, double wait_s = -1);
  /// In place of this process's next GatherToRankZero: tells rank 0 why.
  void Fail(const std::string& message);

  /// Ends a step of the job on every process: rank 0 passes its failure ("" on
  /// success), the others wait for it (the collectives' timeout) and throw
  /// cwp::Error with it, so no process ends successfully in a failed job.
  void Conclude(const std::string& rank_zero_failure, double wait_s = -1);

  /// One step of the job, failures included: every process computes its
  /// `part`; rank 0 gets all of them in rank order and `merge`s them (may be
  /// empty); then every process learns rank 0's outcome. An exception in any
  /// process's part or in the merge ends the step with cwp::Error on every
  /// process (the failing one rethrows its own), none waiting for a timeout.
  /// A process that finishes its part first waits at most `wait_s` for the
  /// others' (< 0: the collectives' timeout; parts of unequal length, such as
  /// the pipeline's training jobs, take hours at paper scale).
  void Step(const std::function<std::string()>& part,
            const std::function<void(const std::vector<std::string>&)>& merge, double wait_s = -1);
  /// Within a Step's part on a process other than rank 0: whether rank 0 has
  /// already ended the step with a failure (its own part threw), so that a
  /// long part can stop between its jobs instead of finishing work nobody will
  /// use. Does not wait; false on rank 0 and outside a step.
  bool RankZeroFailedThisStep() const;
  /// A step that checks `value` against rank 0's (CheckSameAsRankZero) before
  /// any process starts the work it guards.
  void Agree(const std::string& what, const std::string& value);

  /// Rank 0 posts `value` under `key` (once per key); the others wait for it up
  /// to `timeout_s` (a stage of the pipeline may take hours: the wait is not
  /// the collectives' timeout) and get it. Throws cwp::Error on timeout.
  std::string Broadcast(const std::string& key, const std::string& value, double timeout_s);

  /// Throws cwp::Error on every rank but 0 whose `value` differs from rank 0's
  /// (`what` names it). Every process calls the checks in the same order.
  void CheckSameAsRankZero(const std::string& what, const std::string& value);

  /// The group, for the training layers' collectives.
  const DataParallelGroup& group() const { return *group_; }

 private:
  double Wait(double wait_s) const;  ///< wait_s, or the collectives' timeout when < 0
  /// Rank 0: rank r's message under `key`, watching r's heartbeat meanwhile.
  std::string AwaitPart(const std::string& key, int r, double wait_s) const;
  DistributedOptions options_;
  std::unique_ptr<DataParallelGroup> group_;
  int gathers_ = 0, checks_ = 0, conclusions_ = 0;
  bool in_step_ = false;  ///< a Step's part is running
};

}  // namespace cwp
