#include "cwp/dlearning/d_learning.h"

#include <gtest/gtest.h>
#include <torch/csrc/jit/serialization/import.h>
#include <torch/types.h>
#include <torch/utils.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "cwp/core/error.h"
#include "cwp/core/test_temp.h"
#include "cwp/systems/lqr.h"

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

ClosedLoopSummary Fly(const System& system, const Controller& c,
                      const std::vector<Eigen::VectorXd>& starts) {
  RolloutOptions eval;
  eval.sample_period = system.default_sample_period();
  eval.horizon = system.default_horizon();
  std::vector<ClosedLoopMetrics> m;
  for (const auto& tr : RolloutMany(system, c, starts, eval, 1).trajectories)
    m.push_back(EvaluateTrajectory(tr));
  return Summarize(m);
}

// Offline D-learning from a log of c_0 = Kx plus held Gaussian exploration on the
// non-normal linear system (on which the strict program finds no V): the learned
// policy converges from held-out starts inside and outside the training box and
// settles faster than c_0 itself, and its D is the truth's.
TEST(DLearningOffline, NonNormalLinearLogWithHeldExplorationBeatsC0) {
  LinearSystem sys;
  RolloutOptions log;
  log.sample_period = 0.02;
  log.horizon = 6.0;
  log.exploration = ExplorationKind::kHeld;
  log.exploration_noise = 0.05;
  log.exploration_hold_s = 0.2;
  const Controller c0 = [&](const Eigen::VectorXd& x) { return sys.NominalControl(x); };
  const Dataset data = RolloutMany(sys, c0, sys.GridStarts(27), log, 3);
  DLearningOptions o = FastOptions();
  o.max_iterations = 6;
  o.policy_steps = 400;
  const DLearningResult r = RunOffline(data, o);
  // Held noise is colored: the clone's linear feedback comes from instrumental variables.
  EXPECT_EQ(r.clone.method, "instrumental variables (linear)");
  EXPECT_GT(r.clone.residual_autocorrelation, 0.5);
  EXPECT_TRUE(r.evaluation.certified) << r.evaluation.BriefReport();
  const auto inside = sys.RandomStarts(30, 77);
  const auto outside = ExtrapolationStarts(sys, 30, 78, 1.25);
  const ClosedLoopSummary base = Fly(sys, c0, inside),
                          learned = Fly(sys, r.policy.AsController(), inside);
  EXPECT_EQ(learned.converged_fraction, 1.0);
  EXPECT_LT(learned.median_settling_time, 0.8 * base.median_settling_time)
      << "c0 " << base.median_settling_time << " s, learned " << learned.median_settling_time
      << " s";
  EXPECT_EQ(Fly(sys, r.policy.AsController(), outside).converged_fraction, 1.0);
  const DTruthCheck check = CheckDAgainstTruth(sys, r.d_function, r.policy.action_bound(), 200, 5);
  EXPECT_LT(check.d_relative_rms, 1e-2);
  EXPECT_LT(check.grad_relative_rms, 1e-2);
  for (const auto& it : r.iterations) EXPECT_TRUE(std::isfinite(it.b_rms));
}

// On the kinematic multicopter with the true position as state, D(x, u) = 2x'P u
// in closed form: the learned D and its gradient in u match it on held-out (x, u).
TEST(DLearningOffline, KinematicVehicleDMatchesTheClosedForm) {
  MulticopterPositionSystem copter;
  RolloutOptions log;
  log.sample_period = 0.1;
  log.horizon = 8.0;
  log.exploration = ExplorationKind::kWhite;
  log.exploration_noise = 0.2;
  const Controller c0 = [&](const Eigen::VectorXd& x) { return copter.NominalControl(x); };
  const Dataset data = RolloutMany(copter, c0, copter.GridStarts(27), log, 4);
  DLearningOptions o = FastOptions();
  o.max_iterations = 2;
  const DLearningResult r = RunOffline(data, o);
  // The data's actions stay below the 0.5 m/s saturation's reach of the truth check.
  const DTruthCheck check =
      CheckDAgainstTruth(copter, r.d_function, 0.45 * Eigen::VectorXd::Ones(3), 300, 6);
  EXPECT_EQ(check.samples, 300);
  EXPECT_LT(check.d_relative_rms, 2e-2) << check.d_relative_rms;
  EXPECT_LT(check.grad_relative_rms, 2e-2) << check.grad_relative_rms;
  // Q ~ 0 (no drift) and R ~ P (xdot = u) in the learned basis.
  const auto& basis = r.d_function.basis();
  EXPECT_LT(basis.Q.norm(), 2e-2 * basis.R.norm());
  EXPECT_LT((basis.R - r.d_function.P()).norm(), 2e-2 * r.d_function.P().norm());
}

// Online D-learning on the torque-limited pendulum gives a policy that stabilizes
// held-out starts and settles faster than c_0.
TEST(DLearningOnline, PendulumPolicyStabilizesHeldOutStartsAndSettlesFaster) {
  PendulumSystem pendulum;
  OnlineOptions online;
  online.grid_starts = 25;
  online.rollout.sample_period = pendulum.default_sample_period();
  online.rollout.horizon = pendulum.default_horizon();
  DLearningOptions o = FastOptions();
  const DLearningResult r = RunOnline(pendulum, online, o);
  ASSERT_FALSE(r.iterations.empty());
  const auto starts = pendulum.RandomStarts(40, /*seed=*/777);  // not the training grid
  const Controller nominal = [&](const Eigen::VectorXd& x) { return pendulum.NominalControl(x); };
  const ClosedLoopSummary sb = Fly(pendulum, nominal, starts),
                          sl = Fly(pendulum, r.policy.AsController(), starts);
  EXPECT_EQ(sl.converged_fraction, 1.0);
  EXPECT_LT(sl.median_settling_time, sb.median_settling_time)
      << "c0 " << sb.median_settling_time << " s, learned " << sl.median_settling_time << " s";
  for (const auto& it : r.iterations) EXPECT_TRUE(std::isfinite(it.b_rms));
}

// One iteration with `steps` Adam steps per training phase: for tests of
// plumbing (determinism, files), not of learning quality.
DLearningOptions OneShortIteration(int steps) {
  DLearningOptions o = FastOptions();
  o.max_iterations = 1;
  o.policy_steps = o.bc_steps = steps;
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
  EXPECT_TRUE(r.evaluation.certified) << r.evaluation.BriefReport();
  // D explains the data: its residual is small against the scale of dV/dt.
  EXPECT_LT(r.evaluation.b_rms, 0.05 * r.evaluation.vdot_rms);
  EXPECT_GT(r.evaluation.eta, 0.0);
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
  const DLearningResult r = RunOnlineWithFlights(
      initial,
      [&](const Policy& p, int k) {
        EXPECT_EQ(k, flights);  // c_0's clone first (k = 0), then each candidate
        ++flights;
        return batch(p.AsController(), 100 + k);
      },
      o);
  EXPECT_EQ(flights, 3);
  ASSERT_EQ(r.iterations.size(), 2u);
  // Every flight joined the D data: c_0's, its clone's and both candidates'.
  EXPECT_EQ(r.data.trajectories.size(), 4 * starts.size());
  EXPECT_TRUE(r.evaluation.certified) << r.evaluation.BriefReport();
  for (const auto& it : r.iterations) {
    EXPECT_GE(it.candidate_converged_fraction, 0.0);
    EXPECT_GT(it.num_trajectories, 0);
  }
  // V is re-evaluated on the grown data every iteration: it changes.
  EXPECT_NE(r.iterations[0].eta, r.iterations[1].eta);
  // The final policy (accepted or c_0's clone) converges from held-out starts.
  std::vector<ClosedLoopMetrics> held;
  for (const auto& tr :
       RolloutMany(copter, r.policy.AsController(), copter.RandomStarts(20, 5), ro, 3).trajectories)
    held.push_back(EvaluateTrajectory(tr));
  EXPECT_EQ(Summarize(held).converged_fraction, 1.0);
  // A flight function of the wrong dimension is refused.
  EXPECT_THROW(RunOnlineWithFlights(
                   initial,
                   [&](const Policy&, int) {
                     FlightBatch b;
                     b.data.n = 2;
                     b.data.m = 3;
                     return b;
                   },
                   o),
               Error);
}

TEST(DLearningOffline, SameSeedSameResult) {
  const Dataset data = MulticopterData(0.3, 9);
  DLearningOptions o = OneShortIteration(20);
  o.num_threads = 1;  // bit-identical results need one thread
  const DLearningResult a = RunOffline(data, o), b = RunOffline(data, o);
  const Eigen::MatrixXd x = data.trajectories[3].x;
  EXPECT_EQ(a.policy.ActBatch(x), b.policy.ActBatch(x));
  EXPECT_EQ(a.iterations[0].policy_loss, b.iterations[0].policy_loss);
  EXPECT_EQ(a.evaluation.eta, b.evaluation.eta);
  o.seed += 1;
  const DLearningResult c = RunOffline(data, o);
  EXPECT_NE(a.policy.ActBatch(x), c.policy.ActBatch(x));
}

TEST(DLearningPolicy, SaveLoadRoundTripAndCorruptCheckpoint) {
  const Dataset data = MulticopterData(0.2, 2);
  const DLearningOptions o = OneShortIteration(10);
  const DLearningResult r = RunOffline(data, o);
  const auto dir = cwp::testing_util::TestTempPath("policy_roundtrip");
  std::filesystem::remove_all(dir);
  r.policy.Save(dir);
  const Policy back = Policy::Load(dir);
  const Eigen::MatrixXd x = data.trajectories[1].x;
  EXPECT_EQ(back.ActBatch(x), r.policy.ActBatch(x));
  // The TorchScript form computes the same actions, for a batch and for one state,
  // from float64 and float32 input.
  torch::jit::Module script = torch::jit::load((dir / "policy_torchscript.pt").string());
  const Eigen::MatrixXd want = r.policy.ActBatch(x);
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> xr = x;
  const torch::Tensor xt =
      torch::from_blob(xr.data(), {xr.rows(), xr.cols()}, torch::kFloat64).clone();
  const torch::Tensor u = script.forward({xt}).toTensor();
  ASSERT_EQ(u.size(0), want.rows());
  ASSERT_EQ(u.size(1), want.cols());
  double worst = 0.0;
  for (int i = 0; i < want.rows(); ++i)
    for (int j = 0; j < want.cols(); ++j)
      worst = std::max(worst, std::abs(u[i][j].item<double>() - want(i, j)));
  EXPECT_LT(worst, 1e-12);
  const torch::Tensor u1 = script.forward({xt[2]}).toTensor();
  ASSERT_EQ(u1.dim(), 1);
  EXPECT_NEAR(u1[0].item<double>(), want(2, 0), 1e-12);
  const torch::Tensor u32 = script.forward({xt.to(torch::kFloat32)}).toTensor();
  EXPECT_EQ(u32.scalar_type(), torch::kFloat64);
  EXPECT_NEAR(u32[0][0].item<double>(), want(0, 0), 1e-5);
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
  o.trust_region = 1.5;
  EXPECT_THROW(o.Validate(), Error);
  o = DLearningOptions();
  o.evaluation.cv_folds = 1;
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
