#include "cwp/pipeline/latent.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "cwp/core/error.h"
#include "cwp/core/test_temp.h"
#include "cwp/flightdata/collect.h"
#include "cwp/render/camera.h"
#include "cwp/render/scene_renderer.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;

EncoderOptions Tiny() {
  EncoderOptions o;
  o.input_width = 32;
  o.input_height = 24;
  o.width_multiplier = 0.25;
  return o;
}

// 6 PBVS flights of the kinematic vehicle with 32x24 frames.
const FlightDataset& Flights() {
  static const FlightDataset data = [] {
    CollectOptions o;
    o.scenario.grid_points = {2, 3, 3};
    o.scenario.num_starts = 8;
    o.vehicle = "kinematic";
    o.max_duration_s = 3.0;
    SceneOptions so;
    so.painting_centre_W = TargetPosition(o.scenario);
    so.painting_centre_W.x() = 0.0;
    const SceneRenderer renderer(so, CameraIntrinsics::TelloEdu().Scaled(32, 24));
    const fs::path path = cwp::testing_util::TestTempPath("latent_test.h5");
    {
      FlightDatasetWriter w(path);
      Collect(o, renderer.MakeRenderFn(CameraMount()), w);
      w.Finish();
    }
    return ReadFlightDataset(path);
  }();
  return data;
}

TEST(LatentTest, DatasetRowsAreLatentErrorsAndCommands) {
  const ImageEncoder enc(Tiny(), 2);
  const FlightDataset& f = Flights();
  const Eigen::VectorXd s_star = enc.Encode(f.trajectories[0].images.back());
  const Dataset d = BuildLatentDataset(enc, f, s_star, 2);
  EXPECT_EQ(d.n, 32);
  EXPECT_EQ(d.m, 3);
  ASSERT_EQ(d.trajectories.size(), f.trajectories.size());
  const FlightTrajectory& tr = f.trajectories[1];
  const Trajectory& lt = d.trajectories[1];
  ASSERT_EQ(lt.size(), (tr.size() + 1) / 2);
  for (int j : {0, 1, lt.size() - 1}) {
    EXPECT_DOUBLE_EQ(lt.t(j), tr.t(2 * j));
    EXPECT_LT((lt.x.row(j).transpose() - (enc.Encode(tr.images[2 * j]) - s_star)).norm(), 1e-5);
    EXPECT_EQ(lt.u.row(j), tr.v_cmd.row(2 * j));
  }
  EXPECT_THROW(BuildLatentDataset(enc, f, Eigen::VectorXd::Zero(5)), Error);
  EXPECT_THROW(BuildLatentDataset(enc, f, s_star, 0), Error);
}

TEST(LatentTest, PolicyClosesTheLoopThroughTheImage) {
  const ImageEncoder enc(Tiny(), 2);
  const FlightDataset& f = Flights();
  const Eigen::VectorXd s_star = enc.Encode(f.trajectories[0].images.back());
  // A policy on 32-dimensional states: offline D-learning on a stable linear
  // closed loop x' = -0.5 x + B u, u = -x_{1..3} + noise (an untrained encoder's
  // latent admits no quadratic V; the plumbing is what is tested here).
  Dataset d;
  d.n = 32;
  d.m = 3;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int k = 0; k < 24; ++k) {
    Trajectory t;
    t.label = "lin" + std::to_string(k);
    Eigen::VectorXd x(32);
    for (int i = 0; i < 32; ++i) x(i) = g(rng);
    x /= x.norm();
    const int N = 40;
    t.t.resize(N);
    t.x.resize(N, 32);
    t.u.resize(N, 3);
    for (int j = 0; j < N; ++j) {
      Eigen::Vector3d u = -x.head<3>();
      for (int a = 0; a < 3; ++a) u(a) += 0.05 * x.norm() * g(rng);
      t.t(j) = 0.1 * j;
      t.x.row(j) = x.transpose();
      t.u.row(j) = u.transpose();
      for (int sub = 0; sub < 10; ++sub) {  // Euler at 0.01 s
        Eigen::VectorXd dx = -0.5 * x;
        dx.head<3>() += u;
        x += 0.01 * dx;
      }
    }
    d.trajectories.push_back(t);
  }
  DLearningOptions o;
  o.bc_steps = 50;
  o.policy_steps = 20;
  o.max_iterations = 1;
  o.hidden = 16;
  o.num_threads = 1;
  const DLearningResult r = RunOffline(d, o);
  const ControllerFactory factory = MakeLatentPolicyController(enc, r.policy, s_star);
  const VelocityController c = factory();
  Observation obs;
  obs.image = f.trajectories[2].images[0];
  Eigen::VectorXd recorded;
  obs.feature = &recorded;  // the controller reports its latent error
  const Eigen::Vector3d u = c(obs);
  // psi runs as the fused chain: libtorch's Encode to float rounding.
  const Eigen::VectorXd e_torch = enc.Encode(obs.image) - s_star;
  EXPECT_LT((recorded - e_torch).norm(), 1e-4 * (1 + e_torch.norm()));
  EXPECT_LT((u - r.policy.Act(recorded)).norm(), 1e-12);
  EXPECT_LT((u - r.policy.Act(e_torch)).norm(), 1e-3 * (1 + u.norm()));
  obs.feature = nullptr;

  // Through the harness: the recorded latent errors become a FlightBatch.
  EvaluationOptions eo;
  eo.scenario.grid_points = {2, 3, 3};
  eo.scenario.num_starts = 8;
  eo.grid_starts = false;
  eo.random_starts = 3;
  eo.time_limit_s = 2.0;
  eo.converge_hold_s = 0.5;
  eo.trajectory_stride = 5;
  SceneOptions so;
  so.painting_centre_W = TargetPosition(eo.scenario);
  so.painting_centre_W.x() = 0.0;
  const SceneRenderer renderer(so, CameraIntrinsics::TelloEdu().Scaled(32, 24));
  const EvaluationSummary es =
      Evaluate(eo, factory, renderer.MakeRenderFn(CameraMount()), "latent");
  const FlightBatch b = FlightBatchFromEvaluation(es, 32);
  ASSERT_EQ(b.data.trajectories.size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    const RunResult& run = es.runs[k];
    const Trajectory& t = b.data.trajectories[k];
    ASSERT_EQ(t.size() + 1,
              static_cast<int>(run.trajectory.size()));  // the final state has no command
    EXPECT_EQ(t.label, "random" + std::to_string(k));
    for (int j = 0; j < t.size(); ++j) {
      EXPECT_DOUBLE_EQ(t.t(j), run.trajectory[static_cast<size_t>(j)].t);
      EXPECT_EQ(t.u.row(j), run.trajectory[static_cast<size_t>(j)].v_cmd.transpose());
      EXPECT_EQ(t.x.row(j), run.trajectory[static_cast<size_t>(j)].feature.transpose());
    }
  }
  EXPECT_DOUBLE_EQ(b.converged_fraction, es.overall.convergence_rate);
  EXPECT_THROW(FlightBatchFromEvaluation(es, 7), Error);
  EXPECT_TRUE((u.cwiseAbs().array() <= r.policy.action_bound().array() + 1e-9).all());
  obs.image = GrayImage();
  EXPECT_THROW(c(obs), Error);
}

}  // namespace
}  // namespace cwp

namespace cwp {
namespace {

// A frame-rate latent dataset with known jitter: e(t) = e0 exp(-t) + sigma xi_t
// (n = 8, 30 Hz). The derived jitter is sigma, the floor 3 sigma sqrt(n), and the
// stride the first whose median chord clears 3 sigma sqrt(2n).
TEST(LatentSampling, DerivesTheJitterFloorAndStrideFromTheData) {
  const int n = 8;
  const double sigma = 0.01, dt = 1.0 / 30;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, sigma);
  Dataset d;
  d.n = n;
  d.m = 1;
  for (int k = 0; k < 20; ++k) {
    Trajectory t;
    const int N = 150;
    t.t.resize(N);
    t.x.resize(N, n);
    t.u.resize(N, 1);
    Eigen::VectorXd e0 = Eigen::VectorXd::Constant(n, 0.2 + 0.01 * k);
    for (int i = 0; i < N; ++i) {
      t.t(i) = i * dt;
      for (int j = 0; j < n; ++j) t.x(i, j) = e0(j) * std::exp(-t.t(i)) + noise(rng);
      t.u(i, 0) = i % 2;  // alternating commands: the subsample's mean is 0.5
    }
    d.trajectories.push_back(t);
  }
  const LatentSampling s = DeriveLatentSampling(d);
  EXPECT_NEAR(s.jitter_sigma, sigma, 0.1 * sigma);
  EXPECT_NEAR(s.floor, 3 * s.jitter_sigma * std::sqrt(n), 1e-12);
  EXPECT_NEAR(s.frame_period_s, dt, 1e-9);
  ASSERT_GT(s.stride, 1);
  EXPECT_GE(s.chord_median, 3 * s.jitter_sigma * std::sqrt(2.0 * n));
  // The stride is the first that clears the bar: one less does not.
  std::vector<double> chords;
  for (const auto& tr : d.trajectories)
    for (int i = 0; i + s.stride - 1 < tr.size(); ++i)
      if (tr.x.row(i).norm() > s.floor)
        chords.push_back((tr.x.row(i + s.stride - 1) - tr.x.row(i)).norm());
  std::nth_element(chords.begin(), chords.begin() + chords.size() / 2, chords.end());
  EXPECT_LT(chords[chords.size() / 2], 3 * s.jitter_sigma * std::sqrt(2.0 * n));
  // Subsampling keeps every stride-th frame and the mean command over its chord.
  const Dataset sub = SubsampleLatent(d, 2);
  ASSERT_EQ(sub.trajectories.size(), d.trajectories.size());
  EXPECT_EQ(sub.trajectories[0].size(), 75);
  EXPECT_DOUBLE_EQ(sub.trajectories[0].u(0, 0), 0.5);
  EXPECT_DOUBLE_EQ(sub.trajectories[0].x(3, 2), d.trajectories[0].x(6, 2));
  EXPECT_THROW(SubsampleLatent(d, 0), Error);
}

}  // namespace
}  // namespace cwp
