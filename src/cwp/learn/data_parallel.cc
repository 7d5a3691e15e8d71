#include "cwp/learn/data_parallel.h"

#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <chrono>
#include <string>

#include "cwp/core/error.h"

namespace cwp {
namespace {

std::chrono::milliseconds Millis(double seconds) {
  return std::chrono::milliseconds(static_cast<long>(seconds * 1000.0));
}

c10::intrusive_ptr<c10d::ProcessGroup> MakeGloo(const c10::intrusive_ptr<c10d::Store>& store,
                                                int rank, int size, double timeout_s,
                                                const std::string& host) {
  auto options = c10d::ProcessGroupGloo::Options::create();
  options->timeout = Millis(timeout_s);
  // Loopback for a job on one machine; otherwise the interface that reaches the
  // master (Gloo's own lookup of this host's name).
  const bool local = host == "127.0.0.1" || host == "localhost";
  options->devices.push_back(local ? c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1")
                                   : c10d::ProcessGroupGloo::createDefaultDevice());
  return c10::make_intrusive<c10d::ProcessGroupGloo>(store, rank, size, options);
}

}  // namespace

DataParallelGroup::DataParallelGroup(const DistributedOptions& o)
    : rank_(o.rank), size_(o.world_size) {
  o.Validate();
  CWP_THROW_IF(!o.enabled(), "data parallel: a group needs at least 2 processes");
  try {
    c10d::TCPStoreOptions so;
    so.port = static_cast<std::uint16_t>(o.port());
    so.isServer = o.rank == 0;
    so.numWorkers = static_cast<std::size_t>(o.world_size);
    so.waitWorkers = true;
    so.timeout = Millis(o.timeout_s);
    store_ = c10::make_intrusive<c10d::TCPStore>(o.host(), so);
    group_ = MakeGloo(store_, rank_, size_, o.timeout_s, o.host());
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    std::string what = e.what();
    throw Error("data parallel: rank " + std::to_string(o.rank) + " of " +
                std::to_string(o.world_size) + " could not join the job at " + o.master + " (" +
                what.substr(0, what.find('\n')) + ")");
  }
}

DataParallelGroup::DataParallelGroup(const c10::intrusive_ptr<c10d::Store>& store, int rank,
                                     int world_size, double timeout_s)
    : rank_(rank), size_(world_size), store_(store) {
  group_ = MakeGloo(store_, rank_, size_, timeout_s, "127.0.0.1");
}

DataParallelGroup::~DataParallelGroup() = default;

std::pair<long, long> DataParallelGroup::Shard(long rows) const {
  const long base = rows / size_, extra = rows % size_;
  const long begin = rank_ * base + std::min<long>(rank_, extra);
  return {begin, begin + base + (rank_ < extra ? 1 : 0)};
}

torch::Tensor DataParallelGroup::GatherRows(const torch::Tensor& local, long rows) const {
  const auto [begin, end] = Shard(rows);
  CWP_THROW_IF(local.size(0) != end - begin, "data parallel: rank ", rank_, " holds ",
               local.size(0), " rows of ", rows, ", its shard is ", end - begin);
  // Gloo's allgather takes equal blocks: each process sends its rows padded to
  // the largest shard.
  const long block = (rows + size_ - 1) / size_;
  std::vector<int64_t> shape = local.sizes().vec();
  shape[0] = block;
  torch::Tensor send = torch::zeros(shape, local.options().requires_grad(false));
  send.narrow(0, 0, end - begin).copy_(local.detach());
  std::vector<std::vector<torch::Tensor>> out(1);
  for (int r = 0; r < size_; ++r) out[0].push_back(torch::empty_like(send));
  std::vector<torch::Tensor> in{send};
  group_->allgather(out, in)->wait();
  std::vector<torch::Tensor> parts;
  for (int r = 0; r < size_; ++r) {
    const long n = rows / size_ + (r < rows % size_ ? 1 : 0);
    parts.push_back(r == rank_ ? local : out[0][r].narrow(0, 0, n));
  }
  return torch::cat(parts, 0);
}

void DataParallelGroup::AllReduceSum(torch::Tensor& flat) const {
  std::vector<torch::Tensor> t{flat};
  c10d::AllreduceOptions opts;
  opts.reduceOp = c10d::ReduceOp::SUM;
  group_->allreduce(t, opts)->wait();
}

void DataParallelGroup::SumGradients(const std::vector<torch::Tensor>& params) const {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> grads;
  for (const torch::Tensor& p : params) {
    if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
    grads.push_back(p.grad().reshape({-1}));
  }
  if (grads.empty()) return;
  torch::Tensor flat = torch::cat(grads);
  AllReduceSum(flat);
  long offset = 0;
  for (const torch::Tensor& p : params) {
    const long n = p.numel();
    p.mutable_grad().copy_(flat.narrow(0, offset, n).view_as(p));
    offset += n;
  }
}

void DataParallelGroup::Average(const std::vector<torch::Tensor>& tensors) const {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> parts;
  for (const torch::Tensor& t : tensors) parts.push_back(t.to(torch::kFloat64).reshape({-1}));
  if (parts.empty()) return;
  torch::Tensor flat = torch::cat(parts);
  AllReduceSum(flat);
  flat /= static_cast<double>(size_);
  long offset = 0;
  for (const torch::Tensor& t : tensors) {
    const long n = t.numel();
    const_cast<torch::Tensor&>(t).copy_(flat.narrow(0, offset, n).view_as(t).to(t.dtype()));
    offset += n;
  }
}

void DataParallelGroup::Barrier() const { group_->barrier()->wait(); }

}  // namespace cwp
