#include "cwp/ddpg/ddpg.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "cwp/core/error.h"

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

DdpgOptions SmallOptions() {
  DdpgOptions o;
  o.hidden = 32;
  o.steps = 4000;
  o.action_weight = 0.5;
  o.gamma = 0.95;
  o.seed = 4;
  o.num_threads = 1;
  return o;
}

TEST(Ddpg, IntegratorActorApproachesTheDiscountedLqrGainAndStabilizes) {
  const Dataset d = IntegratorData(40, 40, 11);
  const DdpgOptions o = SmallOptions();
  const DdpgResult r = TrainDdpg(d, o);
  EXPECT_EQ(r.num_transitions, 40 * 39);
  ASSERT_EQ(r.history.size(), 100u);
  // The critic's fit error falls as training goes on.
  EXPECT_LT(r.history.back().critic_loss, r.history.front().critic_loss);
  const double K = LqrGain(1.0 / r.state_scale2, o.action_weight / r.action_scale2, o.gamma);
  ASSERT_GT(K, 0.3);
  // The actor's slope at moderate |x| is near the LQR gain, and it pushes towards
  // 0. (Near 0 the critic's curvature is small and the actor's gain is less
  // accurate: measured 1.96 against 3.71 at x = -0.2, hence the closed-loop
  // bound below is a neighbourhood, not the origin.)
  for (double x : {-0.5, -0.3, 0.3, 0.5}) {
    const double u = r.actor.Act(Eigen::VectorXd::Constant(1, x))(0);
    EXPECT_LT(u * x, 0.0) << "x=" << x;
    EXPECT_NEAR(-u / x, K, 0.35 * K) << "x=" << x << " LQR gain " << K;
  }
  // Closed loop of the actor on the true integrator: converges.
  double x = 0.9;
  for (int k = 0; k < 300; ++k) x += r.actor.Act(Eigen::VectorXd::Constant(1, x))(0) * kDt;
  EXPECT_LT(std::abs(x), 0.1);
}

TEST(Ddpg, SameSeedSameActor) {
  const Dataset d = IntegratorData(10, 20, 5);
  DdpgOptions o = SmallOptions();
  o.steps = 300;
  const DdpgResult a = TrainDdpg(d, o), b = TrainDdpg(d, o);
  const Eigen::VectorXd x = Eigen::VectorXd::Constant(1, 0.37);
  EXPECT_EQ(a.actor.Act(x)(0), b.actor.Act(x)(0));
  o.seed = 5;
  EXPECT_NE(TrainDdpg(d, o).actor.Act(x)(0), a.actor.Act(x)(0));
}

TEST(Ddpg, SavedActorLoadsAsAPolicy) {
  const Dataset d = IntegratorData(10, 20, 5);
  DdpgOptions o = SmallOptions();
  o.steps = 50;
  const DdpgResult r = TrainDdpg(d, o);
  const auto dir = std::filesystem::temp_directory_path() / "cwp_ddpg_test_save";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  r.Save(dir);
  EXPECT_TRUE(std::filesystem::exists(dir / "critic.pt"));
  const Policy p = Policy::Load(dir);
  const Eigen::VectorXd x = Eigen::VectorXd::Constant(1, -0.61);
  EXPECT_DOUBLE_EQ(p.Act(x)(0), r.actor.Act(x)(0));
  std::filesystem::remove_all(dir);
}

TEST(Ddpg, RefusesBadOptionsAndData) {
  DdpgOptions o = SmallOptions();
  o.gamma = 1.0;
  EXPECT_THROW(o.Validate(), Error);
  o = SmallOptions();
  o.tau = 0.0;
  EXPECT_THROW(o.Validate(), Error);
  Dataset d = IntegratorData(2, 1, 1);  // one sample per trajectory: no transitions
  EXPECT_THROW(TrainDdpg(d, SmallOptions()), Error);
  d = IntegratorData(3, 5, 1);
  d.m = 0;
  for (auto& tr : d.trajectories) tr.u.resize(tr.size(), 0);
  EXPECT_THROW(TrainDdpg(d, SmallOptions()), Error);
}

}  // namespace
}  // namespace cwp
