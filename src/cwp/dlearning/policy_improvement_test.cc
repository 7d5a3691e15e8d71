#include "cwp/dlearning/policy_improvement.h"

#include <gtest/gtest.h>
#include <torch/autograd.h>
#include <torch/optim/adam.h>

#include <cmath>
#include <numeric>
#include <random>

#include "cwp/learn/mlp.h"

namespace cwp {
namespace {

constexpr int kN = 3, kM = 2, kRows = 40;

std::shared_ptr<Policy::Impl> RandomPolicy(bool homogeneous, std::uint64_t seed) {
  auto p = std::make_shared<Policy::Impl>();
  p->hidden = 16;
  p->layers = 4;
  p->x_scale = Eigen::Vector3d(0.5, 1.0, 2.0);
  p->u_max = Eigen::Vector2d(1.5, 0.7);
  p->homogeneous = homogeneous;
  p->net = MakeMlp(kN, p->hidden, kM, p->layers, seed);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  p->linear = Eigen::MatrixXd::NullaryExpr(kM, kN, [&] { return 0.5 * normal(rng); });
  p->MakeTensors();
  return p;
}

// States, actions around the policy's own, D's blocks and constants that make
// every branch of the loss active on some rows: shortfalls below the target,
// actions outside the trust region and outside the support band.
ImprovementData RandomData(const Policy::Impl& policy, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  auto gauss = [&](int r, int c) {
    return RowMatrixXd(RowMatrixXd::NullaryExpr(r, c, [&] { return normal(rng); }));
  };
  ImprovementData d;
  d.x = gauss(kRows, kN);
  torch::NoGradGuard no_grad;
  const RowMatrixXd u = TensorToEigen(policy.Forward(EigenToTensor(d.x)));
  d.u_ref = u + 0.05 * gauss(kRows, kM);
  d.u_c0 = u + 0.3 * gauss(kRows, kM);
  d.den = d.x.rowwise().squaredNorm();
  d.radius = (d.x.rowwise().norm() / 1.5).cwiseMin(1.0);
  const Eigen::MatrixXd a = gauss(kN, kN);
  d.Q = -(a * a.transpose()) - Eigen::MatrixXd::Identity(kN, kN);
  d.R = 0.4 * gauss(kN, kM);
  d.q_scale = 0.8;
  d.q_target = 1.2;
  d.trust_region = 0.02;
  d.support = 0.1;
  d.trust_weight = 50.0;
  d.mean_weight = 0.05;
  d.softmin_temperature = 0.3;
  return d;
}

// The same loss through libtorch's autograd: the reference.
torch::Tensor TorchLoss(const Policy::Impl& policy, const ImprovementData& d,
                        const torch::Tensor& idx) {
  const auto x = EigenToTensor(d.x).index_select(0, idx);
  const auto u = policy.Forward(x);
  const auto Q = EigenToTensor(d.Q), R = EigenToTensor(d.R);
  const auto D = (torch::matmul(x, Q) * x).sum(1) + 2.0 * (torch::matmul(x, R) * u).sum(1);
  const auto den = EigenToTensor(d.den).squeeze(1).index_select(0, idx);
  const auto q = -D / den / d.q_scale;
  const auto shortfall = torch::relu(d.q_target - q);
  const double tau = d.softmin_temperature;
  auto loss = (shortfall * shortfall).mean() +
              tau * (torch::logsumexp(-q / tau, 0) - std::log(static_cast<double>(q.size(0)))) -
              d.mean_weight * q.mean();
  const auto rb = EigenToTensor(d.radius).index_select(0, idx);
  auto band = [&](const RowMatrixXd& centre, double width) {
    const auto c = EigenToTensor(centre).index_select(0, idx);
    const auto e = torch::relu((u - c).abs() / policy.u_max_t - width * rb);
    return d.trust_weight * (e * e).mean();
  };
  return loss + band(d.u_ref, d.trust_region) + band(d.u_c0, d.support);
}

Eigen::VectorXd TorchGradient(Policy::Impl& policy, const ImprovementData& d,
                              const torch::Tensor& idx, double* loss) {
  policy.linear_t = policy.linear_t.detach().clone().set_requires_grad(true);
  auto params = policy.net->parameters();
  params.push_back(policy.linear_t);
  for (auto& p : params) p.mutable_grad() = torch::Tensor();
  const auto l = TorchLoss(policy, d, idx);
  l.backward();
  *loss = l.item<double>();
  Eigen::VectorXd g(ImprovementLoss::Flatten(policy).size());
  int64_t at = 0;
  for (const auto& p : params) {
    const auto c = p.grad().contiguous();
    std::copy(c.data_ptr<double>(), c.data_ptr<double>() + c.numel(), g.data() + at);
    at += c.numel();
  }
  policy.linear_t = policy.linear_t.detach();
  return g;
}

std::vector<int64_t> Batch(int len, std::uint64_t seed) {
  std::vector<int64_t> idx(kRows);
  std::iota(idx.begin(), idx.end(), 0);
  std::mt19937_64 rng(seed);
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(len);
  return idx;
}

TEST(ImprovementLoss, EqualsLibtorchsAutogradOfTheSameLoss) {
  for (bool homogeneous : {true, false}) {
    SCOPED_TRACE(homogeneous ? "homogeneous" : "plain");
    auto policy = RandomPolicy(homogeneous, 3);
    const ImprovementData data = RandomData(*policy, 4);
    ImprovementLoss loss(*policy, data);
    const Eigen::VectorXd theta = ImprovementLoss::Flatten(*policy);
    ASSERT_EQ(theta.size(), loss.num_parameters());
    for (int len : {kRows, 17}) {
      const auto idx = Batch(len, 5 + len);
      Eigen::VectorXd grad;
      const double value = loss.Evaluate(theta, idx.data(), len, &grad);
      double expected = 0.0;
      const Eigen::VectorXd want =
          TorchGradient(*policy, data, torch::tensor(std::vector<int64_t>(idx)), &expected);
      EXPECT_NEAR(value, expected, 1e-12 * std::abs(expected));
      EXPECT_GT(want.norm(), 1e-3);
      EXPECT_LT((grad - want).cwiseAbs().maxCoeff(), 1e-11 * want.cwiseAbs().maxCoeff());
    }
  }
}

TEST(ImprovementLoss, GradientMatchesCentralDifferences) {
  auto policy = RandomPolicy(true, 7);
  ImprovementLoss loss(*policy, RandomData(*policy, 8));
  const Eigen::VectorXd theta = ImprovementLoss::Flatten(*policy);
  const auto idx = Batch(kRows, 9);
  Eigen::VectorXd grad, unused;
  loss.Evaluate(theta, idx.data(), kRows, &grad);
  const double h = 1e-6;
  for (int k = 0; k < loss.num_parameters(); k += 7) {
    Eigen::VectorXd plus = theta, minus = theta;
    plus(k) += h;
    minus(k) -= h;
    const double fd = (loss.Evaluate(plus, idx.data(), kRows, &unused) -
                       loss.Evaluate(minus, idx.data(), kRows, &unused)) /
                      (2 * h);
    EXPECT_NEAR(grad(k), fd, 1e-6 * std::max(1.0, std::abs(fd))) << "parameter " << k;
  }
}

TEST(ImprovementLoss, UnflattenRestoresThePolicy) {
  auto policy = RandomPolicy(true, 11);
  const Eigen::VectorXd theta = ImprovementLoss::Flatten(*policy);
  auto other = RandomPolicy(true, 12);
  ImprovementLoss::Unflatten(theta, other.get());
  EXPECT_EQ(ImprovementLoss::Flatten(*other), theta);
  const auto x = torch::randn({5, kN}, torch::kFloat64);
  torch::NoGradGuard no_grad;
  EXPECT_TRUE(torch::equal(policy->Forward(x), other->Forward(x)));
}

TEST(FlatAdam, EqualsTorchOptimAdam) {
  const double lr = 1e-2;
  auto p = torch::randn({23}, torch::kFloat64).set_requires_grad(true);
  Eigen::VectorXd theta(23);
  std::copy(p.data_ptr<double>(), p.data_ptr<double>() + 23, theta.data());
  torch::optim::Adam adam({p}, torch::optim::AdamOptions(lr));
  FlatAdam flat(23, lr);
  for (int step = 0; step < 20; ++step) {
    const auto g = torch::randn({23}, torch::kFloat64) * (step + 1);
    p.mutable_grad() = g.clone();
    adam.step();
    flat.Step(Eigen::Map<const Eigen::VectorXd>(g.data_ptr<double>(), 23), &theta);
  }
  const Eigen::Map<const Eigen::VectorXd> want(p.data_ptr<double>(), 23);
  EXPECT_LT((theta - want).cwiseAbs().maxCoeff(), 1e-15);
}

// A whole improvement, Adam on the hand-written gradient against Adam on
// libtorch's, from the same policy and batches: the trained parameters agree to
// the rounding that the different summation orders leave after 100 steps.
TEST(ImprovementLoss, AdamStepsFollowLibtorchsTrajectory) {
  auto fused = RandomPolicy(true, 21);
  auto reference = fused->Clone();
  const ImprovementData data = RandomData(*fused, 22);
  ImprovementLoss loss(*fused, data);
  Eigen::VectorXd theta = ImprovementLoss::Flatten(*fused), grad;
  FlatAdam flat(loss.num_parameters(), 1e-3);
  reference->linear_t = reference->linear_t.detach().clone().set_requires_grad(true);
  auto params = reference->net->parameters();
  params.push_back(reference->linear_t);
  torch::optim::Adam adam(params, torch::optim::AdamOptions(1e-3));
  for (int step = 0; step < 100; ++step) {
    const auto idx = Batch(16, 100 + step);
    loss.Evaluate(theta, idx.data(), 16, &grad);
    flat.Step(grad, &theta);
    adam.zero_grad();
    TorchLoss(*reference, data, torch::tensor(std::vector<int64_t>(idx))).backward();
    adam.step();
  }
  reference->linear_t = reference->linear_t.detach();
  const Eigen::VectorXd want = ImprovementLoss::Flatten(*reference);
  EXPECT_GT((want - ImprovementLoss::Flatten(*RandomPolicy(true, 21))).norm(), 1e-2);
  EXPECT_LT((theta - want).cwiseAbs().maxCoeff(), 1e-9);
}

}  // namespace
}  // namespace cwp
