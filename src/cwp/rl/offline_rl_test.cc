#include "cwp/rl/offline_rl.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "cwp/core/error.h"
#include "cwp/core/test_temp.h"
#include "cwp/rl/rl_losses.h"

namespace cwp {
namespace {

constexpr double kDt = 0.1;  // [s]

// Golden system: the scalar integrator x_{k+1} = x_k + u_k dt, flown by u = -x
// plus exploration uniform in [-1.5, 1.5] (a replay buffer that covers the
// actions, so that the offline critic is defined where the actor looks).
Dataset IntegratorData(int trajectories, int steps, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> start(-1.0, 1.0);
  std::uniform_real_distribution<double> noise(-1.5, 1.5);
  Dataset d;
  d.n = 1;
  d.m = 1;
  for (int j = 0; j < trajectories; ++j) {
    Trajectory tr;
    tr.label = std::string("t").append(std::to_string(j));
    tr.t.resize(steps);
    tr.x.resize(steps, 1);
    tr.u.resize(steps, 1);
    double x = start(rng);
    for (int k = 0; k < steps; ++k) {
      const double u = -x + noise(rng);
      tr.t(k) = k * kDt;
      tr.x(k, 0) = x;
      tr.u(k, 0) = u;
      x += u * kDt;
    }
    d.trajectories.push_back(tr);
  }
  return d;
}

// The discounted LQR gain for sum gamma^k (q x^2 + r u^2), x' = x + u dt.
double LqrGain(double q, double r, double gamma) {
  double P = q;
  for (int i = 0; i < 10000; ++i)
    P = q + gamma * P - std::pow(gamma * kDt * P, 2) / (r + gamma * kDt * kDt * P);
  return gamma * kDt * P / (r + gamma * kDt * kDt * P);
}

RlOptions SmallOptions(RlAlgorithm a = RlAlgorithm::kDdpg) {
  RlOptions o = RlOptions::Defaults(a);
  o.hidden = 32;
  o.steps = 4000;
  o.action_weight = 0.5;
  o.gamma = 0.95;
  o.seed = 4;
  o.num_threads = 1;
  return o;
}

double Gain(const Policy& p, double x) { return -p.Act(Eigen::VectorXd::Constant(1, x))(0) / x; }

// Closed loop of the actor on the true integrator from x = 0.9.
double FinalState(const Policy& p) {
  double x = 0.9;
  for (int k = 0; k < 300; ++k) x += p.Act(Eigen::VectorXd::Constant(1, x))(0) * kDt;
  return x;
}

TEST(OfflineRl, DdpgActorApproachesTheDiscountedLqrGainAndStabilizes) {
  const Dataset d = IntegratorData(40, 40, 11);
  const RlOptions o = SmallOptions();
  RlTrainer t(d, o);
  t.Train(o.steps);
  EXPECT_EQ(t.num_transitions(), 40 * 39);
  ASSERT_EQ(t.history().size(), 100u);
  EXPECT_LT(t.history().back().critic_loss, t.history().front().critic_loss);
  const double K = LqrGain(1.0 / t.state_scale2(), o.action_weight / t.action_scale2(), o.gamma);
  ASSERT_GT(K, 0.3);
  // The actor's slope at moderate |x| is near the LQR gain, and it pushes towards 0.
  const Policy p = t.actor();
  for (double x : {-0.5, -0.3, 0.3, 0.5})
    EXPECT_NEAR(Gain(p, x), K, 0.35 * K) << "x=" << x << " LQR " << K;
  EXPECT_LT(std::abs(FinalState(p)), 0.1);
}

TEST(OfflineRl, BehaviourCloningRecoversTheLoggingGain) {
  // The data's actions are u = -x + zero-mean noise: the clone's gain is 1.
  const Dataset d = IntegratorData(40, 40, 11);
  RlOptions o = SmallOptions(RlAlgorithm::kBc);
  o.steps = 1500;
  RlTrainer t(d, o);
  t.Train(o.steps);
  EXPECT_FALSE(t.has_critic());
  EXPECT_THROW(t.Q(Eigen::MatrixXd::Zero(1, 1), Eigen::MatrixXd::Zero(1, 1)), Error);
  for (double x : {-0.5, -0.3, 0.3, 0.5}) EXPECT_NEAR(Gain(t.actor(), x), 1.0, 0.15) << "x=" << x;
}

// TD3+BC, IQL and CQL regularize towards the data (gain 1): each lands between
// the behaviour (1) and the optimum K, closer to K than cloning, and stabilizes.
TEST(OfflineRl, RegularizedMethodsImproveOnTheBehaviourTowardsTheLqrGain) {
  const Dataset d = IntegratorData(40, 40, 11);
  for (RlAlgorithm a : {RlAlgorithm::kTd3Bc, RlAlgorithm::kIql, RlAlgorithm::kCql}) {
    RlOptions o = SmallOptions(a);
    o.steps = a == RlAlgorithm::kCql ? 1500 : 2500;
    o.batch_size = a == RlAlgorithm::kCql ? 64 : 128;
    const auto t0 = std::chrono::steady_clock::now();
    RlTrainer t(d, o);
    t.Train(o.steps);
    const double K = LqrGain(1.0 / t.state_scale2(), o.action_weight / t.action_scale2(), o.gamma);
    ASSERT_GT(K, 1.3) << "the test needs an optimum away from the behaviour";
    const Policy p = t.actor();
    for (double x : {-0.5, 0.5}) {
      const double g = Gain(p, x);
      EXPECT_GT(g, 1.1) << ToString(a) << " x=" << x << " K=" << K;
      EXPECT_LT(g, 1.25 * K) << ToString(a) << " x=" << x << " K=" << K;
    }
    EXPECT_LT(std::abs(FinalState(p)), 0.1) << ToString(a);
    std::printf("%s: gain %.3f %.3f, LQR %.3f (%.1f s)\n", ToString(a), Gain(p, -0.5), Gain(p, 0.5),
                K, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
}

TEST(OfflineRlLosses, TdTargetsAndTargetSmoothingMatchAHandComputation) {
  const auto r = torch::tensor({-1.0, -0.5}, torch::kFloat64);
  const auto q = torch::tensor({-2.0, -4.0}, torch::kFloat64);
  const auto y = rl::TdTarget(r, 0.9, q);
  EXPECT_DOUBLE_EQ(y[0].item<double>(), -1.0 - 1.8);
  EXPECT_DOUBLE_EQ(y[1].item<double>(), -0.5 - 3.6);
  // a + clip(noise, +-0.5), then clip to [-1, 1].
  const auto a = torch::tensor({0.2, 0.9, -0.3}, torch::kFloat64);
  const auto noise = torch::tensor({0.1, 0.4, -0.8}, torch::kFloat64);
  const auto s = rl::SmoothedTargetAction(a, noise, 0.5);
  EXPECT_NEAR(s[0].item<double>(), 0.3, 1e-15);
  EXPECT_DOUBLE_EQ(s[1].item<double>(), 1.0);
  EXPECT_NEAR(s[2].item<double>(), -0.8, 1e-15);
}

// The expectile of a discrete distribution y_j solves
// tau sum_{y > v} (y - v) = (1 - tau) sum_{y < v} (v - y).
double Expectile(const std::vector<double>& y, double tau) {
  double lo = -10, hi = 10;
  for (int i = 0; i < 200; ++i) {
    const double v = 0.5 * (lo + hi);
    double g = 0;
    for (double yj : y) g += yj > v ? tau * (yj - v) : -(1 - tau) * (v - yj);
    (g > 0 ? lo : hi) = v;
  }
  return 0.5 * (lo + hi);
}

TEST(OfflineRlLosses, ExpectileLossIsMinimizedAtTheTabularExpectile) {
  // Hand value: d = [1, -2], tau 0.7: (0.7 * 1 + 0.3 * 4) / 2 = 0.95.
  EXPECT_NEAR(rl::ExpectileLoss(torch::tensor({1.0, -2.0}, torch::kFloat64), 0.7).item<double>(),
              0.95, 1e-15);
  // One state, five returns: gradient descent on V reaches the 0.7-expectile
  // (above the mean 0.4; tau 0.5 gives the mean).
  const std::vector<double> y = {-1.0, 0.0, 0.5, 1.0, 1.5};
  const auto yt = torch::tensor(y, torch::kFloat64);
  for (double tau : {0.5, 0.7, 0.9}) {
    auto v = torch::zeros({1}, torch::kFloat64).set_requires_grad(true);
    torch::optim::SGD opt({v}, torch::optim::SGDOptions(0.5));
    for (int i = 0; i < 2000; ++i) {
      const auto loss = rl::ExpectileLoss(yt - v, tau);
      opt.zero_grad();
      loss.backward();
      opt.step();
    }
    EXPECT_NEAR(v.item<double>(), Expectile(y, tau), 1e-9) << "tau " << tau;
  }
  EXPECT_NEAR(Expectile(y, 0.5), 0.4, 1e-12);
  EXPECT_GT(Expectile(y, 0.7), 0.4);
}

TEST(OfflineRlLosses, AdvantageWeightsAndCqlPenaltyMatchAHandComputation) {
  const auto w = rl::AdvantageWeights(torch::tensor({0.0, 1.0, 10.0}, torch::kFloat64), 3.0, 100.0);
  EXPECT_DOUBLE_EQ(w[0].item<double>(), 1.0);
  EXPECT_NEAR(w[1].item<double>(), std::exp(3.0), 1e-12);
  EXPECT_DOUBLE_EQ(w[2].item<double>(), 100.0);
  // logsumexp([0, ln 3]) = ln 4; the data's Q 0.5: penalty ln 4 - 0.5. With
  // temperature 2: 2 ln(e^0 + e^{ln 3 / 2}) - 0.5.
  const auto ood = torch::tensor({0.0, std::log(3.0)}, torch::kFloat64).view({1, 2});
  const auto data = torch::tensor({0.5}, torch::kFloat64);
  EXPECT_NEAR(rl::CqlPenalty(ood, data, 1.0).item<double>(), std::log(4.0) - 0.5, 1e-14);
  EXPECT_NEAR(rl::CqlPenalty(ood, data, 2.0).item<double>(), 2 * std::log(1 + std::sqrt(3.0)) - 0.5,
              1e-14);
}

TEST(OfflineRlLosses, TanhGaussianLogProbIntegratesToOne) {
  // The density of a = tanh(pre) on (-1, 1) integrates to 1 (midpoint rule).
  const auto mean = torch::tensor({0.3}, torch::kFloat64).view({1, 1});
  const auto log_std = torch::tensor({std::log(0.7)}, torch::kFloat64).view({1, 1});
  const int N = 200000;
  double integral = 0;
  for (int i = 0; i < N; i += 1000) {
    std::vector<double> a;
    for (int j = i; j < i + 1000; ++j) a.push_back(-1.0 + (j + 0.5) * 2.0 / N);
    const auto at = torch::tensor(a, torch::kFloat64).view({-1, 1});
    const auto pre = torch::atanh(at);
    integral +=
        torch::exp(rl::TanhGaussianLogProb(pre, mean, log_std)).sum().item<double>() * 2.0 / N;
  }
  EXPECT_NEAR(integral, 1.0, 1e-4);
}

TEST(OfflineRl, SameSeedSameActorAndOnlineDataAppends) {
  const Dataset d = IntegratorData(10, 20, 5);
  for (RlAlgorithm a : {RlAlgorithm::kBc, RlAlgorithm::kDdpg, RlAlgorithm::kTd3Bc,
                        RlAlgorithm::kIql, RlAlgorithm::kCql}) {
    RlOptions o = SmallOptions(a);
    o.steps = 60;
    RlTrainer t1(d, o), t2(d, o);
    t1.Train(o.steps);
    t2.Train(o.steps);
    const Eigen::VectorXd x = Eigen::VectorXd::Constant(1, 0.37);
    EXPECT_EQ(t1.actor().Act(x)(0), t2.actor().Act(x)(0)) << ToString(a);
    o.seed = 5;
    RlTrainer t3(d, o);
    t3.Train(o.steps);
    EXPECT_NE(t3.actor().Act(x)(0), t1.actor().Act(x)(0)) << ToString(a);
    t1.AddData(IntegratorData(2, 6, 9));
    EXPECT_EQ(t1.num_transitions(), 10 * 19 + 2 * 5);
    t1.Train(5);
    EXPECT_EQ(t1.history().back().step, 65);
  }
}

TEST(OfflineRl, SavedActorLoadsAsAPolicy) {
  const Dataset d = IntegratorData(10, 20, 5);
  RlOptions o = SmallOptions(RlAlgorithm::kTd3Bc);
  RlTrainer t(d, o);
  t.Train(50);
  const auto dir = cwp::testing_util::TestTempPath("rl_test_save");
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  t.Save(dir);
  EXPECT_TRUE(std::filesystem::exists(dir / "critic.pt"));
  EXPECT_TRUE(std::filesystem::exists(dir / "critic2.pt"));
  const Policy p = Policy::Load(dir);
  const Eigen::VectorXd x = Eigen::VectorXd::Constant(1, -0.61);
  EXPECT_DOUBLE_EQ(p.Act(x)(0), t.actor().Act(x)(0));
  std::filesystem::remove_all(dir);
}

TEST(OfflineRl, RefusesBadOptionsAndDataAndNamesHelp) {
  RlOptions o = SmallOptions();
  o.gamma = 1.0;
  EXPECT_THROW(o.Validate(), Error);
  o = SmallOptions();
  o.tau = 0.0;
  EXPECT_THROW(o.Validate(), Error);
  o = SmallOptions(RlAlgorithm::kIql);
  o.iql_expectile = 1.0;
  EXPECT_THROW(o.Validate(), Error);
  EXPECT_THROW(ParseRlAlgorithm("sac"), Error);
  EXPECT_EQ(ParseRlAlgorithm("td3bc"), RlAlgorithm::kTd3Bc);
  EXPECT_DOUBLE_EQ(RlOptions::Defaults(RlAlgorithm::kCql).actor_learning_rate, 1e-4);
  EXPECT_TRUE(SmallOptions().Help().empty());
  o = SmallOptions();
  o.clip_targets = true;
  o.behaviour_clone_steps = 100;
  EXPECT_EQ(o.Help().size(), 2u);
  Dataset d = IntegratorData(2, 1, 1);  // one sample per trajectory: no transitions
  EXPECT_THROW(RlTrainer(d, SmallOptions()), Error);
  d = IntegratorData(3, 5, 1);
  d.m = 0;
  for (auto& tr : d.trajectories) tr.u.resize(tr.size(), 0);
  EXPECT_THROW(RlTrainer(d, SmallOptions()), Error);
}

TEST(RlOptionsTable, ReadsTheConfigKeysAndRecordsOnlyTheAlgorithmsOwn) {
  RlOptions o = RlOptions::Defaults(RlAlgorithm::kCql);
  o = RlOptionsTable().Read(nlohmann::json::parse(R"({"steps": 500, "cql_samples": 4,
                                                      "threads": 1})"),
                            "run.json", "baselines", o);
  EXPECT_EQ(o.steps, 500);
  EXPECT_EQ(o.cql_samples, 4);
  EXPECT_EQ(o.num_threads, 1);
  EXPECT_EQ(o.actor_learning_rate, 1e-4);  // CQL's published default stays
  const nlohmann::json j = RlOptionsJson(o);
  EXPECT_EQ(j["algorithm"], "cql");
  EXPECT_EQ(j["cql_samples"], 4);
  EXPECT_EQ(j["num_threads"], 1);
  EXPECT_FALSE(j.contains("td3_alpha"));  // another algorithm's
  EXPECT_FALSE(j.contains("threads"));
  for (const char* bad :
       {R"({"stesp": 5})", R"({"steps": 2.5})", R"({"tau": 2})", R"({"clip_targets": 1})"}) {
    SCOPED_TRACE(bad);
    try {
      RlOptionsTable().Read(nlohmann::json::parse(bad), "run.json", "baselines");
      ADD_FAILURE() << "accepted";
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_EQ(what.rfind("run.json: ", 0), 0u) << what;
      EXPECT_NE(what.find("baselines."), std::string::npos) << what;
    }
  }
}

}  // namespace
}  // namespace cwp
