// The control step a real flight waits on (the paper's section 4): a 960x720 Tello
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
#include "latent_policy.h"

namespace {

cwp::GrayImage TelloFrame() {
  cwp::GrayImage g(960, 720);
  for (int v = 0; v < 720; ++v)
    for (int u = 0; u < 960; ++u)
      g.at(u, v) = static_cast<std::uint8_t>((u * 7 + v * 13 + (u * v) % 17) % 256);
  return g;
}

void BM_Resize960x720To64x48(benchmark::State& state) {
  const cwp::GrayImage frame = TelloFrame();
  for (auto _ : state) benchmark::DoNotOptimize(cwp::ResizeArea(frame, 64, 48).pixels.data());
}

void BM_ControlStep960x720(benchmark::State& state) {
  const int threads = cwp::ConfigureThreads(static_cast<int>(state.range(0)));
  const cwp::ImageEncoder encoder(cwp::EncoderOptions{}, 1);
  const cwp::Policy& policy = cwp::bench::LatentPolicy();
  const cwp::GrayImage frame = TelloFrame();
  const Eigen::VectorXd s_star = encoder.Encode(cwp::ResizeArea(frame, 64, 48));
  for (auto _ : state) {
    const cwp::GrayImage small = cwp::ResizeArea(frame, 64, 48);
    const Eigen::VectorXd u = policy.Act(encoder.Encode(small) - s_star);
    benchmark::DoNotOptimize(u.data());
  }
  state.counters["Hz"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["threads"] = threads;
}

// The same step with the encoder's fused oneDNN chain (FusedEncoder), what the
// latent image controller runs in flight.
void BM_ControlStep960x720Fused(benchmark::State& state) {
  const int threads = cwp::ConfigureThreads(static_cast<int>(state.range(0)));
  const cwp::ImageEncoder encoder(cwp::EncoderOptions{}, 1);
  const cwp::FusedEncoder fused = encoder.MakeFused();
  const cwp::Policy& policy = cwp::bench::LatentPolicy();
  const cwp::GrayImage frame = TelloFrame();
  const Eigen::VectorXd s_star = fused.Encode(frame);
  for (auto _ : state) {
    const Eigen::VectorXd u = policy.Act(fused.Encode(frame) - s_star);
    benchmark::DoNotOptimize(u.data());
  }
  state.counters["Hz"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["threads"] = threads;
}

}  // namespace

BENCHMARK(BM_Resize960x720To64x48)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ControlStep960x720)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ControlStep960x720Fused)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
