#pragma once
// Data parallelism over libtorch's c10d: the processes of a job (DistributedOptions)
// each run the same training on their shard of every batch and meet in Gloo
// collectives over TCP. Internal to the torch layers (this header includes torch).
//
// The pattern a training step follows (vision/train_encoder.cc):
//   rows [b, e) = group.Shard(B)            this process's rows of the batch
//   y_local = net(x.slice(0, b, e))         the expensive forward, on the shard
//   y = group.GatherRows(y_local, B)        every row; gradients flow to the local ones
//   loss(y).backward()                      the gradient of the shard's rows
//   group.SumGradients(net->parameters())   the batch's gradient, on every process
// so each step's gradient is the single-process one. Rows interact in the forward
// only through BatchNorm's batch statistics: SyncBatchNorm computes them over the
// whole batch (every shard), so the networks and gradients stay the
// single-process ones to float rounding (docs/distributed.md).
#include <torch/nn/modules/batchnorm.h>
#include <torch/types.h>

#include <memory>
#include <string>
#include <torch/csrc/distributed/c10d/ProcessGroup.hpp>
#include <torch/csrc/distributed/c10d/Store.hpp>
#include <utility>
#include <vector>

#include "cwp/core/distributed_options.h"

namespace cwp {

class DataParallelGroup {
 public:
  /// Connects to the job: rank 0 serves the TCPStore at options.master, every
  /// rank joins the Gloo group. Throws cwp::Error naming the master when the
  /// rendezvous fails or times out.
  explicit DataParallelGroup(const DistributedOptions& options);
  /// A group over an existing store (tests: threads of one process over a
  /// c10d::HashStore).
  DataParallelGroup(const c10::intrusive_ptr<c10d::Store>& store, int rank, int world_size,
                    double timeout_s);
  ~DataParallelGroup();

  int rank() const { return rank_; }
  int size() const { return size_; }
  /// This process's rows [begin, end) of a batch of `rows`: contiguous, the first
  /// rows % size processes one row more.
  std::pair<long, long> Shard(long rows) const;
  /// The (rows x ...) tensor of every process's `local` rows in rank order. The
  /// local rows are `local` itself (autograd flows through them), the others are
  /// constants. `local` must have Shard(rows)'s row count.
  torch::Tensor GatherRows(const torch::Tensor& local, long rows) const;
  /// Sums each parameter's gradient over the processes (one collective over
  /// their concatenation); a parameter without a gradient counts as zeros.
  void SumGradients(const std::vector<torch::Tensor>& params) const;
  void Barrier() const;
  /// Throws cwp::Error on every rank but 0 whose `value` differs from rank 0's
  /// (`what` names it: the data, the options), so processes that would train on
  /// different inputs stop before the first step instead of mixing them.
  void CheckSameAsRankZero(const std::string& what, const std::string& value) const;
  /// Sums each tensor over the processes in place (one collective).
  void SumInPlace(const std::vector<torch::Tensor>& tensors) const;
  /// The job's key-value store (rank 0's TCPStore): sets `key`, and gets it,
  /// waiting at most `timeout_s` for some process to set it (cwp::Error then).
  void Post(const std::string& key, const std::string& value) const;
  std::string Await(const std::string& key, double timeout_s) const;
  /// Whether `key` is set, without waiting; Get reads a set key.
  bool Has(const std::string& key) const;
  std::string Get(const std::string& key) const;

 private:
  void AllReduceSum(torch::Tensor& flat) const;
  int rank_ = 0, size_ = 1;
  c10::intrusive_ptr<c10d::ProcessGroup> group_;
  c10::intrusive_ptr<c10d::Store> store_;
};

/// `bn`'s training-mode forward with the batch statistics of every process's
/// shard (mean and variance per channel over the whole batch), its gradient
/// likewise (the sums over the batch its backward needs are exchanged), and its
/// running statistics updated with the whole batch's, as one process with the
/// whole batch would. x: (N, C, H, W), this process's rows.
torch::Tensor SyncBatchNorm(const torch::Tensor& x, torch::nn::BatchNorm2dImpl& bn,
                            const DataParallelGroup& group);

}  // namespace cwp
