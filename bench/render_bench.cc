// Render throughput of cwp_render's SceneRenderer (ViSP vpImageSimulator: wall +
// painting, bilinear, per-frame mip level) on one core. Target: >= 500
// frames/s at the learning resolution. Poses: small lateral motion and yaw
// around r* = (1.5, 0, 1.5) m, looking at the painting.
#include <benchmark/benchmark.h>

#include <cmath>

#include "cwp/render/camera.h"
#include "cwp/render/scene_renderer.h"

namespace {

constexpr double kPi = 3.14159265358979323846;

void RenderAt(benchmark::State& state, const cwp::CameraIntrinsics& k) {
  cwp::SceneRenderer r(cwp::SceneOptions{}, k);
  cwp::CameraMount rear;  // the simulator holds yaw 0 (x_B = +x_W): look backwards
  rear.yaw_rad = kPi;
  cwp::VehicleState s;
  int i = 0;
  for (auto _ : state) {
    const double t = 0.01 * (i++ % 200);
    s.p_WB = {1.5 + 0.2 * std::sin(t), 0.3 * std::sin(2 * t), 1.5 + 0.1 * std::cos(t)};
    s.q_WB =
        Eigen::Quaterniond(Eigen::AngleAxisd(0.05 * std::sin(3 * t), Eigen::Vector3d::UnitZ()));
    cwp::GrayImage g = r.Render(cwp::CameraPoseInWorld(s, rear));
    benchmark::DoNotOptimize(g.pixels.data());
  }
  state.counters["fps"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.SetLabel(std::to_string(k.width) + "x" + std::to_string(k.height));
}

void BM_Render_Learning64x48(benchmark::State& state) {
  RenderAt(state, cwp::CameraIntrinsics::TelloEdu().Scaled(64, 48));
}
void BM_Render_PaperSim720x405(benchmark::State& state) {
  RenderAt(state, cwp::CameraIntrinsics::PaperSim());
}
void BM_Render_Tello960x720(benchmark::State& state) {
  RenderAt(state, cwp::CameraIntrinsics::TelloEdu());
}
BENCHMARK(BM_Render_Learning64x48)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Render_PaperSim720x405)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Render_Tello960x720)->Unit(benchmark::kMillisecond);

}  // namespace
