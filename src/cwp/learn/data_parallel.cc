#include "cwp/learn/data_parallel.h"

#include <torch/autograd.h>

#include <chrono>
#include <string>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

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

void DataParallelGroup::CheckSameAsRankZero(const std::string& what,
                                            const std::string& value) const {
  std::string key = "cwp/same/";
  key += what;
  if (rank_ == 0) {
    store_->set(key, std::vector<uint8_t>(value.begin(), value.end()));
    return;
  }
  const std::vector<uint8_t> zero = store_->get(key);
  CWP_THROW_IF(std::string(zero.begin(), zero.end()) != value, "data parallel: rank ", rank_, "'s ",
               what, " differs from rank 0's (every process must train on the same)");
}

void DataParallelGroup::Post(const std::string& key, const std::string& value) const {
  store_->set(key, std::vector<uint8_t>(value.begin(), value.end()));
}

std::string DataParallelGroup::Await(const std::string& key, double timeout_s) const {
  try {
    store_->wait({key}, Millis(timeout_s));
  } catch (const std::exception& e) {
    std::string what = e.what();
    throw Error("data parallel: rank " + std::to_string(rank_) + " waited " +
                std::to_string(static_cast<long>(timeout_s)) + " s for '" + key +
                "' from the job (" + what.substr(0, what.find('\n')) + ")");
  }
  const std::vector<uint8_t> v = store_->get(key);
  return std::string(v.begin(), v.end());
}

bool DataParallelGroup::Has(const std::string& key) const { return store_->check({key}); }

std::string DataParallelGroup::Get(const std::string& key) const {
  const std::vector<uint8_t> v = store_->get(key);
  return std::string(v.begin(), v.end());
}

void DataParallelGroup::SumInPlace(const std::vector<torch::Tensor>& tensors) const {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> parts;
  for (const torch::Tensor& t : tensors) parts.push_back(t.reshape({-1}));
  torch::Tensor flat = torch::cat(parts);
  AllReduceSum(flat);
  long offset = 0;
  for (const torch::Tensor& t : tensors) {
    const long n = t.numel();
    const_cast<torch::Tensor&>(t).copy_(flat.narrow(0, offset, n).view_as(t));
    offset += n;
  }
}

void DataParallelGroup::SumGradients(const std::vector<torch::Tensor>& params) const {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> grads;
  for (const torch::Tensor& p : params) {
    if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
    grads.push_back(p.grad());
  }
  if (!grads.empty()) SumInPlace(grads);
}

void DataParallelGroup::Barrier() const { group_->barrier()->wait(); }

}  // namespace cwp

namespace cwp {
namespace {

// y = (x - mu) / sqrt(var + eps) * w + b with mu, var over the whole batch.
// Saved: xhat, 1 / sqrt(var + eps), w, the batch's element count per channel.
struct SyncBatchNormFunction : public torch::autograd::Function<SyncBatchNormFunction> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x,
                               const torch::Tensor& weight, const torch::Tensor& bias,
                               const torch::Tensor& mean, const torch::Tensor& invstd, double count,
                               const DataParallelGroup* group) {
    const auto shape = std::vector<int64_t>{1, x.size(1), 1, 1};
    const torch::Tensor xhat = (x - mean.view(shape)) * invstd.view(shape);
    ctx->save_for_backward({xhat, invstd, weight});
    ctx->saved_data["count"] = count;
    ctx->saved_data["group"] = reinterpret_cast<int64_t>(group);
    return xhat * weight.view(shape) + bias.view(shape);
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor& xhat = saved[0];
    const torch::Tensor& invstd = saved[1];
    const torch::Tensor& weight = saved[2];
    const double count = ctx->saved_data["count"].toDouble();
    const auto* group =
        reinterpret_cast<const DataParallelGroup*>(ctx->saved_data["group"].toInt());
    const torch::Tensor dy = grads[0];
    // This shard's sums: the parameters' gradients (summed over the processes
    // with the others, SumGradients), and with every shard's, dx's terms.
    const torch::Tensor db = dy.sum({0, 2, 3});
    const torch::Tensor dw = (dy * xhat).sum({0, 2, 3});
    torch::Tensor sum_dy = db.clone(), sum_dy_xhat = dw.clone();
    group->SumInPlace({sum_dy, sum_dy_xhat});
    const auto shape = std::vector<int64_t>{1, xhat.size(1), 1, 1};
    const torch::Tensor dx =
        (weight * invstd).view(shape) *
        (dy - (sum_dy / count).view(shape) - xhat * (sum_dy_xhat / count).view(shape));
    return {dx, dw, db, torch::Tensor(), torch::Tensor(), torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

torch::Tensor SyncBatchNorm(const torch::Tensor& x, torch::nn::BatchNorm2dImpl& bn,
                            const DataParallelGroup& group) {
  CWP_THROW_IF(x.dim() != 4, "sync batch norm: input must be (N, C, H, W)");
  torch::Tensor mean, var;
  double count = 0;
  {
    torch::NoGradGuard no_grad;
    // Sums per channel over this shard, then over every shard (in double: the
    // variance as E[x^2] - E[x]^2 cancels).
    const torch::Tensor xd = x.detach().to(torch::kFloat64);
    torch::Tensor sums =
        torch::cat({xd.sum({0, 2, 3}), (xd * xd).sum({0, 2, 3}),
                    torch::full({1}, static_cast<double>(x.numel() / x.size(1)), torch::kFloat64)});
    group.SumInPlace({sums});
    const long c = x.size(1);
    count = sums[2 * c].item<double>();
    const torch::Tensor m = sums.narrow(0, 0, c) / count;
    const torch::Tensor v = (sums.narrow(0, c, c) / count - m * m).clamp_min(0.0);
    // Running statistics as BatchNorm keeps them (unbiased variance).
    const double momentum = bn.options.momentum().value_or(0.1);
    bn.running_mean.mul_(1 - momentum).add_(m.to(bn.running_mean.dtype()), momentum);
    bn.running_var.mul_(1 - momentum)
        .add_((v * (count / std::max(count - 1, 1.0))).to(bn.running_var.dtype()), momentum);
    bn.num_batches_tracked.add_(1);
    mean = m.to(x.dtype());
    var = v.to(x.dtype());
  }
  const torch::Tensor invstd = torch::rsqrt(var + bn.options.eps());
  return SyncBatchNormFunction::apply(x, bn.weight, bn.bias, mean, invstd, count, &group);
}

}  // namespace cwp
