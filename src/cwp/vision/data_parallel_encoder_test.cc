// The encoder's data-parallel step (train_encoder.cc) against one process: psi on
// each rank's shard with BatchNorm over the whole batch (SyncBatchNorm), the
// metric loss on every row, psi's gradients summed.
#include <gtest/gtest.h>

#include <string>
#include <thread>
#include <torch/csrc/distributed/c10d/HashStore.hpp>
#include <vector>

#include "cwp/learn/data_parallel.h"
#include "cwp/vision/encoder_nets.h"

namespace cwp {
namespace {

// `to` gets `from`'s parameters and buffers (BatchNorm's running statistics).
void CopyNetwork(ResNetEncoder& to, const ResNetEncoder& from) {
  torch::NoGradGuard no_grad;
  const auto p = from->parameters(), q = to->parameters();
  for (size_t k = 0; k < p.size(); ++k) q[k].copy_(p[k]);
  const auto b = from->buffers(), c = to->buffers();
  for (size_t k = 0; k < b.size(); ++k) c[k].copy_(b[k]);
}

TEST(DataParallelEncoder, ShardedStepEqualsTheOneProcessStep) {
  torch::manual_seed(3);
  ResNetEncoder reference(0.25, 8);
  const torch::Tensor x = torch::randn({10, 1, 24, 32});
  const torch::Tensor phi = torch::randn({10, 8});
  const torch::Tensor r = torch::randn({10, 3});
  ResNetEncoder start(0.25, 8);
  CopyNetwork(start, reference);
  reference->train();
  MetricLoss(reference->forward(x), phi, r).total().backward();
  std::vector<torch::Tensor> want;
  for (const auto& p : reference->parameters()) want.push_back(p.grad().clone());
  const auto want_buffers = reference->buffers();

  for (int world : {2, 3}) {
    SCOPED_TRACE(testing::Message() << world << " ranks");
    std::vector<ResNetEncoder> nets;
    for (int k = 0; k < world; ++k) {
      nets.emplace_back(0.25, 8);
      CopyNetwork(nets.back(), start);
      nets.back()->train();
    }
    auto store = c10::make_intrusive<c10d::HashStore>();
    std::vector<std::string> errors(world);
    std::vector<std::thread> threads;
    for (int k = 0; k < world; ++k)
      threads.emplace_back([&, k] {
        try {
          const DataParallelGroup g(store, k, world, 60.0);
          ResNetEncoder& net = nets[k];
          net->SetBatchNormGroup(&g);
          const auto [b, e] = g.Shard(x.size(0));
          const torch::Tensor y = g.GatherRows(net->forward(x.narrow(0, b, e - b)), x.size(0));
          MetricLoss(y, phi, r).total().backward();
          g.SumGradients(net->parameters());
          net->SetBatchNormGroup(nullptr);
        } catch (const std::exception& ex) {
          errors[k] = ex.what();
        }
      });
    for (auto& t : threads) t.join();
    for (int k = 0; k < world; ++k) {
      ASSERT_EQ(errors[k], "") << "rank " << k;
      const auto params = nets[k]->parameters();
      for (size_t i = 0; i < params.size(); ++i) {
        const double scale = 1e-6 + want[i].abs().max().item<double>();
        EXPECT_LT((params[i].grad() - want[i]).abs().max().item<double>(), 1e-4 * scale)
            << "rank " << k << " parameter " << i;
      }
      const auto buffers = nets[k]->buffers();  // running statistics of the whole batch
      for (size_t i = 0; i < buffers.size(); ++i)
        EXPECT_LT((buffers[i].to(torch::kFloat64) - want_buffers[i].to(torch::kFloat64))
                      .abs()
                      .max()
                      .item<double>(),
                  1e-5)
            << "rank " << k << " buffer " << i;
    }
  }
}

}  // namespace
}  // namespace cwp
