// The real-flight video path: H.264 decoding of the Tello's
// 960x720 stream per frame, the emulator's cost per frame (render, enlarge,
// libx264), and the whole frame-to-command path of `cwp fly` (decode, area
// resize to 64x48, the default encoder, the latent policy).
#include <benchmark/benchmark.h>

#include <memory>
#include <random>

#include "cwp/core/image_resize.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/learn/threads.h"
#include "cwp/render/camera.h"
#include "cwp/render/scene_renderer.h"
#include "cwp/sim/scenario.h"
#include "cwp/tello/h264.h"
#include "cwp/vision/encoder.h"
#include "latent_policy.h"

namespace {

cwp::VehicleState At(double dy) {
  cwp::VehicleState s;
  s.p_WB = Eigen::Vector3d(1.6, 0.1 + dy, 1.55);
  s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(cwp::kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
  return s;
}

// 60 frames of the painting seen by the Tello camera while moving sideways
// (rendered once), with sensor noise, encoded as the drone would send them.
struct Stream {
  std::vector<cwp::GrayImage> frames;
  std::vector<std::vector<std::vector<std::uint8_t>>> datagrams;  // per frame
};
const Stream& TelloStream() {
  static const Stream s = [] {
    Stream st;
    const cwp::CameraIntrinsics cam = cwp::CameraIntrinsics::TelloEdu();
    const cwp::SceneRenderer r(cwp::SceneOptions{}, cam.Scaled(480, 360));
    const cwp::RenderFn f = r.MakeRenderFn(cwp::CameraMount());
    cwp::H264Encoder enc(cwp::H264EncoderOptions{});
    std::mt19937_64 rng(1);
    for (int k = 0; k < 60; ++k) {
      cwp::GrayImage g = cwp::ResizeArea(f(At(0.005 * k)), 960, 720);
      for (auto& p : g.pixels)
        p = static_cast<std::uint8_t>(std::clamp<int>(p + static_cast<int>(rng() % 5) - 2, 0, 255));
      st.datagrams.push_back(cwp::PacketizeH264(enc.Encode(g)));
      st.frames.push_back(std::move(g));
    }
    return st;
  }();
  return s;
}

// Feeds the stream frame by frame; at its end starts again at its keyframe
// with a fresh decoder (outside the timing).
class StreamPlayer {
 public:
  explicit StreamPlayer(const Stream& s) : s_(s), dec_(std::make_unique<cwp::H264Decoder>()) {}
  void Restart(benchmark::State& state) {
    if (k_ < s_.datagrams.size()) return;
    state.PauseTiming();
    dec_ = std::make_unique<cwp::H264Decoder>();
    k_ = 0;
    state.ResumeTiming();
  }
  long DecodeNext(std::vector<cwp::GrayImage>* out) {
    long bytes = 0;
    for (const auto& d : s_.datagrams[k_]) {
      dec_->FeedDatagram(d.data(), d.size(), out);
      bytes += static_cast<long>(d.size());
    }
    ++k_;
    return bytes;
  }

 private:
  const Stream& s_;
  std::unique_ptr<cwp::H264Decoder> dec_;
  size_t k_ = 0;
};

void BM_DecodeTello960x720(benchmark::State& state) {
  const Stream& s = TelloStream();
  StreamPlayer player(s);
  std::vector<cwp::GrayImage> out;
  long bytes = 0;
  for (auto _ : state) {
    player.Restart(state);
    out.clear();
    bytes += player.DecodeNext(&out);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["fps"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["kB/frame"] =
      static_cast<double>(bytes) / 1000.0 / static_cast<double>(state.iterations());
}

void BM_EmulatorFrame960x720(benchmark::State& state) {
  // render_scale = range(0) / 100
  const double scale = state.range(0) / 100.0;
  const cwp::CameraIntrinsics cam = cwp::CameraIntrinsics::TelloEdu();
  const cwp::SceneRenderer r(cwp::SceneOptions{}, cam.Scaled(static_cast<int>(960 * scale),
                                                             static_cast<int>(720 * scale)));
  const cwp::RenderFn f = r.MakeRenderFn(cwp::CameraMount());
  cwp::H264Encoder enc(cwp::H264EncoderOptions{});
  int k = 0;
  for (auto _ : state) {
    cwp::GrayImage g = f(At(0.005 * (k++ % 60)));
    if (g.width != 960) g = cwp::UpscaleInteger(g, 960 / g.width);
    const auto d = cwp::PacketizeH264(enc.Encode(g));
    benchmark::DoNotOptimize(d.data());
  }
  state.counters["fps"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

// Datagrams of one frame in -> velocity command out, as in `cwp fly`.
void BM_FrameToCommand960x720(benchmark::State& state) {
  cwp::ConfigureThreads(1);
  const Stream& s = TelloStream();
  const cwp::ImageEncoder encoder(cwp::EncoderOptions{}, 1);
  const cwp::Policy& policy = cwp::bench::LatentPolicy();
  const Eigen::VectorXd s_star = encoder.Encode(cwp::ResizeArea(s.frames[0], 64, 48));
  StreamPlayer player(s);
  std::vector<cwp::GrayImage> out;
  for (auto _ : state) {
    player.Restart(state);
    out.clear();
    player.DecodeNext(&out);
    if (out.empty()) continue;
    const Eigen::VectorXd u =
        policy.Act(encoder.Encode(cwp::ResizeArea(out.back(), 64, 48)) - s_star);
    benchmark::DoNotOptimize(u.data());
  }
  state.counters["Hz"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

}  // namespace

BENCHMARK(BM_DecodeTello960x720)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_EmulatorFrame960x720)->Arg(50)->Arg(100)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FrameToCommand960x720)->Unit(benchmark::kMillisecond)->UseRealTime();
