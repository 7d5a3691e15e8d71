// The control step a real flight waits on (the paper's section 4): a 960x720 Tello
// frame in, a velocity command out — area resize to the learning resolution, the
// default image encoder (64x48, width 0.375), the latent policy u = c(s - s*).
// Target: < 1.5 ms on 2 cores and at least 2x the PyTorch twin
// (bench/peers/control_step_peer.py, which runs this program with --export-peer
// DIR to get the identical networks and frames). The policy is a 32-dimensional
// D-learning policy trained in the setup on a synthetic stable closed loop (its
// weights do not change the cost).
#include <benchmark/benchmark.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <random>
#include <string>

#include "cwp/core/image_resize.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/learn/threads.h"
#include "cwp/vision/encoder.h"
#include "latent_policy.h"

namespace {

// A 960x720 frame; `shift` [px] moves the pattern (the target frame is shift 0).
cwp::GrayImage TelloFrame(int shift = 0) {
  cwp::GrayImage g(960, 720);
  for (int v = 0; v < 720; ++v)
    for (int u = 0; u < 960; ++u) {
      const int x = u + shift;
      g.at(u, v) = static_cast<std::uint8_t>((x * 7 + v * 13 + (x * v) % 17) % 256);
    }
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
  const cwp::GrayImage frame = TelloFrame(3);
  const Eigen::VectorXd s_star = encoder.Encode(cwp::ResizeArea(TelloFrame(), 64, 48));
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
  const cwp::GrayImage frame = TelloFrame(3);
  const Eigen::VectorXd s_star = fused.Encode(TelloFrame());
  for (auto _ : state) {
    const Eigen::VectorXd u = policy.Act(fused.Encode(frame) - s_star);
    benchmark::DoNotOptimize(u.data());
  }
  state.counters["Hz"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["threads"] = threads;
}

void WriteVector(std::ostream& out, const char* key, const Eigen::VectorXd& v, bool last = false) {
  out << "  \"" << key << "\": [";
  for (Eigen::Index i = 0; i < v.size(); ++i) out << (i ? ", " : "") << v(i);
  out << "]" << (last ? "\n" : ",\n");
}

// What the PyTorch twin needs to run the identical step: psi as TorchScript, the
// policy's directory (policy_torchscript.pt among its files), the target and the
// measured frame (PGM) and this program's results on them.
int ExportPeer(const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  const cwp::ImageEncoder encoder(cwp::EncoderOptions{}, 1);
  encoder.SaveTorchScript(dir / "encoder_torchscript.pt");
  const cwp::Policy& policy = cwp::bench::LatentPolicy();
  policy.Save(dir / "policy");
  const cwp::GrayImage target = TelloFrame(), frame = TelloFrame(3);
  for (const auto& [name, g] : {std::pair{"target.pgm", &target}, std::pair{"frame.pgm", &frame}}) {
    std::ofstream f(dir / name, std::ios::binary);
    f << "P5\n" << g->width << " " << g->height << "\n255\n";
    f.write(reinterpret_cast<const char*>(g->pixels.data()),
            static_cast<std::streamsize>(g->pixels.size()));
  }
  const cwp::FusedEncoder fused = encoder.MakeFused();
  const Eigen::VectorXd s_star = fused.Encode(target), e = fused.Encode(frame) - s_star;
  const Eigen::VectorXd e_torch = encoder.Encode(cwp::ResizeArea(frame, 64, 48)) -
                                  encoder.Encode(cwp::ResizeArea(target, 64, 48));
  std::ofstream out(dir / "expected.json");
  out << std::setprecision(17) << "{\n";
  WriteVector(out, "s_star", s_star);
  WriteVector(out, "e", e);
  WriteVector(out, "u", policy.Act(e));
  WriteVector(out, "e_libtorch", e_torch);
  WriteVector(out, "u_libtorch", policy.Act(e_torch), /*last=*/true);
  out << "}\n";
  std::cout << "control_step_bench: wrote the peer's inputs to " << dir.string() << "\n";
  return 0;
}

}  // namespace

BENCHMARK(BM_Resize960x720To64x48)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ControlStep960x720)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ControlStep960x720Fused)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

int main(int argc, char** argv) {
  const std::string flag = "--export-peer=";
  for (int i = 1; i < argc; ++i)
    if (std::strncmp(argv[i], flag.c_str(), flag.size()) == 0)
      return ExportPeer(argv[i] + flag.size());
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
