// Simulator throughput: camera frames per second including the dynamics (one
// frame = render + 1/30 s of the 400 Hz quadrotor), and the time to collect the
// paper's 97-trajectory real-flight preset with frames at the learning resolution
// (targets: >= 500 frames/s on one core; the preset in under a minute).
//
//   ./sim_bench
#include <benchmark/benchmark.h>

#include <filesystem>

#include "cwp/flightdata/collect.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/render/camera.h"
#include "cwp/render/scene_renderer.h"

namespace {

cwp::SceneRenderer MakeRenderer(const cwp::CameraIntrinsics& cam) {
  cwp::SceneOptions so;
  so.painting_centre_W = cwp::TargetPosition(cwp::ScenarioOptions::RealFlight());
  so.painting_centre_W.x() = 0.0;
  return cwp::SceneRenderer(so, cam);
}

// One camera frame: render the current state, then fly 1/30 s toward r* (PBVS).
void SimFrames(benchmark::State& state, const cwp::CameraIntrinsics& cam) {
  const cwp::SceneRenderer renderer = MakeRenderer(cam);
  const cwp::RenderFn render = renderer.MakeRenderFn(cwp::CameraMount());
  const auto scenario = cwp::ScenarioOptions::RealFlight();
  const Eigen::Vector3d r_star = cwp::TargetPosition(scenario);
  cwp::QuadrotorOptions qo;
  qo.yaw_rad = cwp::kFacingPaintingYaw;
  cwp::Quadrotor q(cwp::QuadrotorParams::Quad450(), qo);
  const auto starts = cwp::GridStarts(scenario);
  size_t k = 0;
  q.Reset(starts[0]);
  int frames_in_flight = 0;
  for (auto _ : state) {
    const cwp::GrayImage frame = render(q.state());
    benchmark::DoNotOptimize(frame.pixels.data());
    q.Advance(cwp::PbvsCommand(q.state().p_WB, r_star, cwp::PbvsOptions()), 1.0 / 30.0);
    if (++frames_in_flight == 300) {  // 10 s per start, then the next start
      q.Reset(starts[++k % starts.size()]);
      frames_in_flight = 0;
    }
  }
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
void BM_SimFrame_Learning64x48(benchmark::State& state) {
  SimFrames(state, cwp::CameraIntrinsics::TelloEdu().Scaled(64, 48));
}
void BM_SimFrame_PaperSim720x405(benchmark::State& state) {
  SimFrames(state, cwp::CameraIntrinsics::PaperSim());
}
BENCHMARK(BM_SimFrame_Learning64x48)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_SimFrame_PaperSim720x405)->Unit(benchmark::kMillisecond);

// `cwp collect --config configs/collect_real.json` without the CLI: 97 PBVS
// flights with 64x48 frames, written to HDF5.
void BM_CollectRealPreset(benchmark::State& state) {
  const cwp::SceneRenderer renderer =
      MakeRenderer(cwp::CameraIntrinsics::TelloEdu().Scaled(64, 48));
  const cwp::RenderFn render = renderer.MakeRenderFn(cwp::CameraMount());
  const auto path = std::filesystem::temp_directory_path() / "cwp_sim_bench.h5";
  long frames = 0;
  for (auto _ : state) {
    cwp::FlightDatasetWriter writer(path);
    const cwp::CollectSummary s = cwp::Collect(cwp::CollectOptions(), render, writer);
    writer.Finish();
    frames = s.frames;
  }
  std::filesystem::remove(path);
  state.counters["frames"] = static_cast<double>(frames);
}
BENCHMARK(BM_CollectRealPreset)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
