#include "cwp/learn/mlp.h"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <torch/autograd.h>

#include <atomic>
#include <cstdlib>
#include <string>
#include <thread>

#include "cwp/learn/threads.h"

namespace cwp {
namespace {

TEST(Mlp, ShapesAndDeterminism) {
  Mlp a = MakeMlp(3, 16, 2, 4, 7);
  Mlp b = MakeMlp(3, 16, 2, 4, 7);
  Mlp c = MakeMlp(3, 16, 2, 4, 8);
  const auto x = torch::randn({5, 3}, torch::kFloat64);
  const auto ya = a->forward(x);
  EXPECT_EQ(ya.size(0), 5);
  EXPECT_EQ(ya.size(1), 2);
  EXPECT_TRUE(torch::equal(ya, b->forward(x)));  // same seed: bit-identical
  EXPECT_FALSE(torch::equal(ya, c->forward(x)));
  // 4 layers: in->h, h->h, h->h, h->out, so 4 weight matrices and 4 biases.
  EXPECT_EQ(a->parameters().size(), 8u);
}

// Autograd gradients of a scalar function of the network against central finite
// differences in double precision. ReLU kinks make finite differences wrong only
// when a pre-activation crosses zero within +-h; with h = 1e-6 and random inputs
// that has probability ~1e-5 per unit, so the tolerance 1e-6 (relative) holds.
TEST(Mlp, AutogradMatchesCentralFiniteDifferences) {
  Mlp net = MakeMlp(4, 12, 3, 4, 3);
  torch::manual_seed(11);
  auto x = torch::randn({6, 4}, torch::kFloat64).requires_grad_(true);
  const auto w = torch::randn({6, 3}, torch::kFloat64);
  auto f = [&](const torch::Tensor& in) { return (net->forward(in) * w).sum(); };
  auto y = f(x);
  const auto grad = torch::autograd::grad({y}, {x})[0];

  const double h = 1e-6;
  torch::NoGradGuard guard;
  auto xd = x.detach().clone();
  double worst = 0.0;
  for (int64_t i = 0; i < xd.size(0); ++i) {
    for (int64_t j = 0; j < xd.size(1); ++j) {
      auto xp = xd.clone(), xm = xd.clone();
      xp[i][j] += h;
      xm[i][j] -= h;
      const double fd = (f(xp).item<double>() - f(xm).item<double>()) / (2 * h);
      const double ad = grad[i][j].item<double>();
      worst = std::max(worst, std::abs(fd - ad) / std::max(1.0, std::abs(ad)));
    }
  }
  EXPECT_LT(worst, 1e-6);

  // Gradient with respect to the first weight matrix, a few entries.
  torch::GradMode::set_enabled(true);
  auto params = net->parameters();
  net->zero_grad();
  f(xd).backward();
  auto W = params[0];
  const auto gW = W.grad().clone();
  torch::NoGradGuard guard2;
  for (int64_t i = 0; i < 3; ++i) {
    const double old = W[i][0].item<double>();
    W[i][0] = old + h;
    const double fp = f(xd).item<double>();
    W[i][0] = old - h;
    const double fm = f(xd).item<double>();
    W[i][0] = old;
    EXPECT_NEAR((fp - fm) / (2 * h), gW[i][0].item<double>(), 1e-6);
  }
}

// ConfigureThreads sets libtorch's pool within the budget (core/thread_budget.h):
// what is asked for when the budget allows it, the budget when it does not.
// A seeded network is the same whatever other threads build at the time (the
// pipeline's training jobs run side by side): a thread cloning networks and
// loading-style constructions (fresh layers, drawn from libtorch's generator)
// never draws inside MakeMlp's seeded sequence.
TEST(Mlp, SameSeedSameWeightsWhileOtherThreadsBuildNetworks) {
  auto flat = [](const Mlp& net) {
    std::vector<torch::Tensor> p;
    for (const auto& t : net->parameters()) p.push_back(t.detach().flatten());
    return torch::cat(p);
  };
  const torch::Tensor reference = flat(MakeMlp(3, 64, 3, 4, 7));
  std::atomic<bool> stop{false};
  std::thread other([&] {
    const Mlp source = MakeMlp(3, 64, 3, 4, 9);
    while (!stop) {
      CloneMlp(source);
      const auto lock = LockGlobalGenerator();
      Mlp(3, 32, 3, 4);  // as a loader builds its layers before reading the weights
    }
  });
  int differing = 0;
  for (int k = 0; k < 300; ++k)
    differing += !torch::equal(flat(MakeMlp(3, 64, 3, 4, 7)), reference);
  stop = true;
  other.join();
  EXPECT_EQ(differing, 0);
}

TEST(Threads, ConfigureSetsTorchThreadsWithinTheBudget) {
  const char* saved = std::getenv("CWP_MAX_THREADS");
  const std::string keep = saved ? saved : "";
  setenv("CWP_MAX_THREADS", "1", 1);
  EXPECT_EQ(ConfigureThreads(2), 1);
  EXPECT_EQ(ConfigureThreads(0), 1);
  unsetenv("CWP_MAX_THREADS");
  if (std::thread::hardware_concurrency() >= 2) {
    EXPECT_EQ(ConfigureThreads(2), 2);
  }
  if (saved) setenv("CWP_MAX_THREADS", keep.c_str(), 1);
  ConfigureThreads(1);
}

}  // namespace
}  // namespace cwp
