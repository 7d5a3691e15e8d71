#include "cwp/learn/data_parallel.h"

#include <gtest/gtest.h>
#include <torch/nn/modules/activation.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/linear.h>

#include <thread>
#include <torch/csrc/distributed/c10d/HashStore.hpp>
#include <vector>

#include "cwp/core/distributed_options.h"
#include "cwp/core/error.h"

namespace cwp {
namespace {

// A loss that couples every pair of rows, as the metric-learning loss does:
// sum_jk (|y_j - y_k| - t_jk)^2.
torch::Tensor PairLoss(const torch::Tensor& y, const torch::Tensor& target) {
  const torch::Tensor d = torch::sqrt((y.unsqueeze(1) - y.unsqueeze(0)).pow(2).sum(-1) + 1e-10);
  return (d - target).pow(2).mean();
}

// A copy of `from`'s weights when given (the ranks' threads share libtorch's
// global generator, so each copies the reference instead of seeding it).
torch::nn::Sequential Net(const torch::nn::Sequential* from = nullptr) {
  torch::nn::Sequential net(torch::nn::Linear(4, 16), torch::nn::Tanh(), torch::nn::Linear(16, 3));
  net->to(torch::kFloat64);
  if (from) {
    torch::NoGradGuard no_grad;
    const auto src = (*from)->parameters();
    const auto dst = net->parameters();
    for (size_t k = 0; k < src.size(); ++k) dst[k].copy_(src[k]);
  }
  return net;
}

// Runs `body(group)` on `world` threads, each a rank of one Gloo group over a
// shared in-process store.
template <typename Body>
void OnRanks(int world, Body body) {
  auto store = c10::make_intrusive<c10d::HashStore>();
  std::vector<std::thread> threads;
  std::vector<std::string> errors(world);
  for (int r = 0; r < world; ++r)
    threads.emplace_back([&, r] {
      try {
        const DataParallelGroup group(store, r, world, 60.0);
        body(group);
      } catch (const std::exception& e) {
        errors[r] = e.what();
      }
    });
  for (auto& t : threads) t.join();
  for (int r = 0; r < world; ++r) EXPECT_EQ(errors[r], "") << "rank " << r;
}

TEST(DataParallel, ShardsAreContiguousAndCoverTheBatch) {
  OnRanks(3, [](const DataParallelGroup& g) {
    const auto [b, e] = g.Shard(10);  // 4, 3, 3
    const long want_begin[3] = {0, 4, 7}, want_end[3] = {4, 7, 10};
    EXPECT_EQ(b, want_begin[g.rank()]);
    EXPECT_EQ(e, want_end[g.rank()]);
  });
}

// The gradient summed over the ranks, each running the network on its shard of
// the batch and the loss on every row, equals the one-process gradient; with 2, 3
// and 4 ranks on 7 rows (unequal shards).
TEST(DataParallel, ShardedGradientsSumToTheOneProcessGradient) {
  torch::manual_seed(9);
  const torch::Tensor x = torch::randn({7, 4}, torch::kFloat64);
  const torch::Tensor target = torch::rand({7, 7}, torch::kFloat64);
  torch::manual_seed(5);
  auto reference = Net();
  PairLoss(reference->forward(x), target).backward();
  std::vector<torch::Tensor> want;
  for (const auto& p : reference->parameters()) want.push_back(p.grad().clone());
  for (int world : {2, 3, 4}) {
    SCOPED_TRACE(testing::Message() << world << " ranks");
    OnRanks(world, [&](const DataParallelGroup& g) {
      auto net = Net(&reference);
      const auto [b, e] = g.Shard(x.size(0));
      const torch::Tensor y = g.GatherRows(net->forward(x.narrow(0, b, e - b)), x.size(0));
      PairLoss(y, target).backward();
      g.SumGradients(net->parameters());
      const auto params = net->parameters();
      for (size_t k = 0; k < params.size(); ++k)
        EXPECT_LT((params[k].grad() - want[k]).abs().max().item<double>(), 1e-12)
            << "rank " << g.rank() << " parameter " << k;
    });
  }
}

TEST(DataParallel, SumInPlaceAndRefusals) {
  OnRanks(2, [](const DataParallelGroup& g) {
    torch::Tensor a = torch::full({3}, static_cast<double>(g.rank() + 1), torch::kFloat64);
    torch::Tensor b = torch::full({2}, 4.0 * g.rank(), torch::kFloat64);
    g.SumInPlace({a, b});  // one collective over both
    EXPECT_NEAR(a[0].item<double>(), 3.0, 1e-12);
    EXPECT_NEAR(b[1].item<double>(), 4.0, 1e-12);
    // A shard of the wrong size is refused by name, before any collective.
    EXPECT_THROW(g.GatherRows(torch::zeros({5, 2}), 6), Error);
    g.Barrier();
  });
}

// Inputs that differ from rank 0's stop the other ranks, naming what differs.
TEST(DataParallel, ARankWithOtherInputsIsStopped) {
  auto store = c10::make_intrusive<c10d::HashStore>();
  std::string error;
  std::thread one([&] {
    const DataParallelGroup g(store, 1, 2, 60.0);
    g.CheckSameAsRankZero("options", "{\"epochs\": 12}");  // the same: passes
    try {
      g.CheckSameAsRankZero("data", "sha256 of another file");
    } catch (const Error& e) {
      error = e.what();
    }
  });
  {
    const DataParallelGroup g(store, 0, 2, 60.0);
    g.CheckSameAsRankZero("options", "{\"epochs\": 12}");
    g.CheckSameAsRankZero("data", "sha256 of the file");
  }
  one.join();
  EXPECT_EQ(error,
            "data parallel: rank 1's data differs from rank 0's (every process must train "
            "on the same)");
}

TEST(DistributedOptions, ValidatesAndReadsTheLaunchersEnvironment) {
  DistributedOptions o;
  EXPECT_NO_THROW(o.Validate());
  o.world_size = 2;
  EXPECT_THROW(o.Validate(), Error);  // no master
  o.master = "10.0.0.1:29500";
  EXPECT_NO_THROW(o.Validate());
  EXPECT_EQ(o.host(), "10.0.0.1");
  EXPECT_EQ(o.port(), 29500);
  o.rank = 2;
  EXPECT_THROW(o.Validate(), Error);
  o.rank = 1;
  o.master = "host:99999";
  EXPECT_THROW(o.Validate(), Error);
  o.master = "host";
  EXPECT_THROW(o.Validate(), Error);

  setenv("WORLD_SIZE", "4", 1);
  setenv("RANK", "3", 1);
  setenv("MASTER_ADDR", "127.0.0.1", 1);
  setenv("MASTER_PORT", "29511", 1);
  const DistributedOptions env = DistributedOptions::FromEnvironment();
  EXPECT_EQ(env.world_size, 4);
  EXPECT_EQ(env.rank, 3);
  EXPECT_EQ(env.master, "127.0.0.1:29511");
  setenv("RANK", "4", 1);
  EXPECT_THROW(DistributedOptions::FromEnvironment(), Error);
  setenv("RANK", "1", 1);
  unsetenv("MASTER_PORT");
  EXPECT_THROW(DistributedOptions::FromEnvironment(), Error);
  unsetenv("WORLD_SIZE");
  unsetenv("RANK");
  unsetenv("MASTER_ADDR");
  EXPECT_EQ(DistributedOptions::FromEnvironment().world_size, 1);
}

}  // namespace
}  // namespace cwp
