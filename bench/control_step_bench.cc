// The control step a real flight waits on (issue 5, section 4): a 960x720 Tello
// frame in, a velocity command out — area resize to the learning resolution, the
// default image encoder (64x48, width 0.375), the latent policy u = c(s - s*).
// Target: < 4 ms on 2 cores. The policy is a 32-dimensional D-learning policy
// trained in the setup on a synthetic stable closed loop (its weights do not
// change the cost).
#include <benchmark/benchmark.h>

#include <random>

#include "cwp/core/image_resize.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/learn/threads.h"
#include "cwp/vision/encoder.h"

namespace {

cwp::GrayImage TelloFrame() {
  cwp::GrayImage g(960, 720);
  for (int v = 0; v < 720; ++v)
    for (int u = 0; u < 960; ++u) g.at(u, v) = static_cast<std::uint8_t>((u * 7 + v * 13 + (u * v) % 17) % 256);
  return g;
}

const cwp::Policy& LatentPolicy() {
  static const cwp::Policy policy = [] {
    cwp::Dataset d;
    d.n = 32;
    d.m = 3;
    std::mt19937_64 rng(5);
    std::normal_distribution<double> g(0.0, 1.0);
    for (int k = 0; k < 24; ++k) {
      cwp::Trajectory t;
      t.label = "lin" + std::to_string(k);
      Eigen::VectorXd x(32);
      for (int i = 0; i < 32; ++i) x(i) = g(rng);
      x /= x.norm();
      t.t.resize(40);
      t.x.resize(40, 32);
      t.u.resize(40, 3);
      for (int j = 0; j < 40; ++j) {
        const Eigen::Vector3d u = -x.head<3>();
        t.t(j) = 0.1 * j;
        t.x.row(j) = x.transpose();
        t.u.row(j) = u.transpose();
        for (int s = 0; s < 10; ++s) {
          Eigen::VectorXd dx = -0.5 * x;
          dx.head<3>() += u;
          x += 0.01 * dx;
        }
      }
      d.trajectories.push_back(t);
    }
    cwp::DLearningOptions o;
    o.bc_steps = 50;
    o.d_steps = 20;
    o.policy_steps = 20;
    o.max_iterations = 1;
    return cwp::RunOffline(d, o).policy;
  }();
  return policy;
}

void BM_Resize960x720To64x48(benchmark::State& state) {
  const cwp::GrayImage frame = TelloFrame();
  for (auto _ : state) benchmark::DoNotOptimize(cwp::ResizeArea(frame, 64, 48).pixels.data());
}

void BM_ControlStep960x720(benchmark::State& state) {
  const int threads = cwp::ConfigureThreads(static_cast<int>(state.range(0)));
  const cwp::ImageEncoder encoder(cwp::EncoderOptions{}, 1);
  const cwp::Policy& policy = LatentPolicy();
  const cwp::GrayImage frame = TelloFrame();
  const Eigen::VectorXd s_star = encoder.Encode(cwp::ResizeArea(frame, 64, 48));
  for (auto _ : state) {
    const cwp::GrayImage small = cwp::ResizeArea(frame, 64, 48);
    const Eigen::VectorXd u = policy.Act(encoder.Encode(small) - s_star);
    benchmark::DoNotOptimize(u.data());
  }
  state.counters["Hz"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["threads"] = threads;
}

}  // namespace

BENCHMARK(BM_Resize960x720To64x48)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ControlStep960x720)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
