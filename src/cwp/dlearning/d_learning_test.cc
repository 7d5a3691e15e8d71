#include "cwp/dlearning/d_learning.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "cwp/core/error.h"

namespace cwp {
namespace {

// Small but complete settings: the suite must run in minutes on 2 cores.
DLearningOptions FastOptions() {
  DLearningOptions o;
  o.hidden = 32;
  o.max_iterations = 4;
  o.seed = 3;
  return o;
}

// The acceptance test: online D-learning on the torque-limited pendulum
// gives a policy that stabilizes held-out starts and settles faster than c_0.
TEST(DLearningOnline, PendulumPolicyStabilizesHeldOutStartsAndSettlesFaster) {
  PendulumSystem pendulum;
  OnlineOptions online;
  online.grid_starts = 25;
  online.rollout.sample_period = pendulum.default_sample_period();
  online.rollout.horizon = pendulum.default_horizon();
  const DLearningResult r = RunOnline(pendulum, online, FastOptions());
  ASSERT_FALSE(r.iterations.empty());

  const auto starts = pendulum.RandomStarts(40, /*seed=*/777);  // not the training grid
  RolloutOptions eval = online.rollout;
  const Controller nominal = [&](const Eigen::VectorXd& x) { return pendulum.NominalControl(x); };
  std::vector<ClosedLoopMetrics> base, learned;
  for (const auto& tr : RolloutMany(pendulum, nominal, starts, eval, 1).trajectories)
    base.push_back(EvaluateTrajectory(tr));
  for (const auto& tr : RolloutMany(pendulum, r.policy.AsController(), starts, eval, 1).trajectories)
    learned.push_back(EvaluateTrajectory(tr));
  const ClosedLoopSummary sb = Summarize(base), sl = Summarize(learned);
  EXPECT_EQ(sl.converged_fraction, 1.0);
  EXPECT_LT(sl.median_settling_time, sb.median_settling_time)
      << "c0 " << sb.median_settling_time << " s, learned " << sl.median_settling_time << " s";
  // The final certificate is for the learned policy's own closed-loop data.
  EXPECT_TRUE(r.lyapunov.certified) << r.lyapunov.BriefReport();
  for (const auto& it : r.iterations) EXPECT_TRUE(std::isfinite(it.b));
}

// One iteration with `steps` Adam steps per training phase: for tests of
// plumbing (determinism, files), not of learning quality.
DLearningOptions OneShortIteration(int steps) {
  DLearningOptions o = FastOptions();
  o.max_iterations = 1;
  o.d_steps = o.policy_steps = o.bc_steps = steps;
  return o;
}

Dataset MulticopterData(double noise, std::uint64_t seed) {
  MulticopterPositionSystem copter;
  RolloutOptions o;
  o.sample_period = 0.1;
  o.horizon = 8.0;
  o.exploration_noise = noise;
  const Controller c0 = [&](const Eigen::VectorXd& x) { return copter.NominalControl(x); };
  return RolloutMany(copter, c0, copter.GridStarts(27), o, seed);
}

TEST(DLearningOffline, MulticopterDataGivesCertifiedVAndDecreasingPolicy) {
  const Dataset data = MulticopterData(0.3, 5);
  DLearningOptions o = FastOptions();
  o.max_iterations = 2;
  const DLearningResult r = RunOffline(data, o);
  EXPECT_TRUE(r.lyapunov.certified) << r.lyapunov.BriefReport();
  const auto& last = r.iterations.back();
  // D learned on the data predicts that the improved policy decreases V on
  // (nearly) every sample; the fit residual is small against the scale of dV/dt.
  EXPECT_GT(last.policy_satisfied_fraction, 0.95);
  EXPECT_GT(last.eta_policy, 0.0);
  // Policy outputs stay inside the data's action bound (0.5 m/s PBVS saturation).
  const Eigen::MatrixXd u = r.policy.ActBatch(data.trajectories[0].x);
  EXPECT_LE(u.cwiseAbs().maxCoeff(), 0.5 + 1e-9);
  // c(0) = 0: the equilibrium is kept.
  EXPECT_LT(r.policy.Act(Eigen::VectorXd::Zero(3)).norm(), 1e-12);
}

// Online mode with flights supplied from outside (as the image pipeline flies the
// simulator): the multicopter position system stands in for the camera loop.
TEST(DLearningOnlineWithFlights, MulticopterCandidatesAreFlownJudgedAndKeptCertified) {
  MulticopterPositionSystem copter;
  const auto starts = copter.GridStarts(27);
  RolloutOptions ro;
  ro.sample_period = 0.1;
  ro.horizon = 8.0;
  auto batch = [&](const Controller& c, std::uint64_t seed) {
    FlightBatch b;
    b.data = RolloutMany(copter, c, starts, ro, seed);
    std::vector<ClosedLoopMetrics> m;
    for (const auto& tr : b.data.trajectories) m.push_back(EvaluateTrajectory(tr));
    const ClosedLoopSummary s = Summarize(m);
    b.converged_fraction = s.converged_fraction;
    b.median_settling_time_s = s.median_settling_time;
    return b;
  };
  const Controller c0 = [&](const Eigen::VectorXd& x) { return copter.NominalControl(x); };
  const FlightBatch initial = batch(c0, 1);
  ASSERT_EQ(initial.converged_fraction, 1.0);
  int flights = 0;
  DLearningOptions o = FastOptions();
  o.max_iterations = 2;
  const DLearningResult r = RunOnlineWithFlights(initial, [&](const Policy& p, int k) {
    EXPECT_EQ(k, flights);  // c_0's clone first (k = 0), then each candidate
    ++flights;
    return batch(p.AsController(), 100 + k);
  }, o);
  EXPECT_EQ(flights, 3);
  ASSERT_EQ(r.iterations.size(), 2u);
  // Every flight joined the D data: c_0's, its clone's and both candidates'.
  EXPECT_EQ(r.data.trajectories.size(), 4 * starts.size());
  EXPECT_TRUE(r.lyapunov.certified) << r.lyapunov.BriefReport();
  for (const auto& it : r.iterations) {
    EXPECT_GE(it.candidate_converged_fraction, 0.0);
    if (it.policy_accepted) EXPECT_TRUE(it.candidate_certified);
  }
  // The final policy (accepted or c_0's clone) converges from held-out starts.
  std::vector<ClosedLoopMetrics> held;
  for (const auto& tr : RolloutMany(copter, r.policy.AsController(), copter.RandomStarts(20, 5), ro, 3).trajectories)
    held.push_back(EvaluateTrajectory(tr));
  EXPECT_EQ(Summarize(held).converged_fraction, 1.0);
  // A flight function of the wrong dimension is refused.
  EXPECT_THROW(RunOnlineWithFlights(initial, [&](const Policy&, int) {
    FlightBatch b;
    b.data.n = 2;
    b.data.m = 3;
    return b;
  }, o), Error);
}

TEST(DLearningOffline, SameSeedSameResult) {
  const Dataset data = MulticopterData(0.3, 9);
  DLearningOptions o = OneShortIteration(20);
  o.num_threads = 1;  // bit-identical results need one thread
  const DLearningResult a = RunOffline(data, o), b = RunOffline(data, o);
  const Eigen::MatrixXd x = data.trajectories[3].x;
  EXPECT_EQ(a.policy.ActBatch(x), b.policy.ActBatch(x));
  EXPECT_EQ(a.iterations[0].d_loss, b.iterations[0].d_loss);
  o.seed += 1;
  const DLearningResult c = RunOffline(data, o);
  EXPECT_NE(a.policy.ActBatch(x), c.policy.ActBatch(x));
}

TEST(DLearningPolicy, SaveLoadRoundTripAndCorruptCheckpoint) {
  const Dataset data = MulticopterData(0.2, 2);
  const DLearningOptions o = OneShortIteration(10);
  const DLearningResult r = RunOffline(data, o);
  const auto dir = std::filesystem::temp_directory_path() / "cwp_policy_roundtrip";
  std::filesystem::remove_all(dir);
  r.policy.Save(dir);
  const Policy back = Policy::Load(dir);
  const Eigen::MatrixXd x = data.trajectories[1].x;
  EXPECT_EQ(back.ActBatch(x), r.policy.ActBatch(x));
  // A truncated weights file is refused with an error naming it.
  std::filesystem::resize_file(dir / "policy.pt", 100);
  try {
    Policy::Load(dir);
    FAIL() << "loaded a truncated checkpoint";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("policy.pt"), std::string::npos) << e.what();
  }
  EXPECT_THROW(Policy::Load(dir / "missing"), Error);
  std::filesystem::remove_all(dir);
}

TEST(DLearningOptions, ValidateRejectsBadValues) {
  DLearningOptions o;
  o.hidden = 0;
  EXPECT_THROW(o.Validate(), Error);
  o = DLearningOptions();
  o.trust_region = 0;
  EXPECT_THROW(o.Validate(), Error);
  o = DLearningOptions();
  o.max_iterations = 0;
  EXPECT_THROW(o.Validate(), Error);
}

TEST(DLearningOffline, RejectsDataWithoutActions) {
  Dataset d = MulticopterData(0.0, 1);
  for (auto& tr : d.trajectories) tr.u.setZero();
  EXPECT_THROW(RunOffline(d, FastOptions()), Error);
}

}  // namespace
}  // namespace cwp
