// Image encoder psi (ResNet-18, one channel) on the CPU: inference latency at
// batch 1, the control loop's case (target for the default encoder: < 4 ms on 2
// cores), and training throughput of the metric-learning step (images per
// second, batch 64 with the B^2-pair loss, Adam). Arguments: input width,
// input height, width multiplier x 100 (and libtorch threads for inference).
#include <benchmark/benchmark.h>
#include <torch/optim/adam.h>

#include "cwp/core/image.h"
#include "cwp/learn/threads.h"
#include "cwp/vision/encoder.h"
#include "cwp/vision/encoder_impl.h"
#include "cwp/vision/encoder_nets.h"

namespace {

cwp::EncoderOptions Options(const benchmark::State& state) {
  cwp::EncoderOptions o;
  o.input_width = static_cast<int>(state.range(0));
  o.input_height = static_cast<int>(state.range(1));
  o.width_multiplier = state.range(2) / 1000.0;  // per mille: 375 is the default 0.375
  return o;
}

void BM_EncodeBatch1(benchmark::State& state) {
  const int threads = cwp::ConfigureThreads(state.range(3));
  const cwp::ImageEncoder enc(Options(state), 1);
  enc.impl()->psi->FuseBatchNorm();  // as ImageEncoder::Load does
  cwp::GrayImage img(enc.options().input_width, enc.options().input_height);
  for (size_t i = 0; i < img.pixels.size(); ++i)
    img.pixels[i] = static_cast<std::uint8_t>(i * 31 % 251);
  for (auto _ : state) benchmark::DoNotOptimize(enc.Encode(img).data());
  state.counters["Hz"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["threads"] = threads;
}

void BM_TrainStep64(benchmark::State& state) {
  static const int threads = cwp::ConfigureThreads(0);
  const cwp::EncoderOptions o = Options(state);
  torch::manual_seed(1);
  cwp::ResNetEncoder psi(o.width_multiplier, o.latent_dim);
  cwp::PositionEncoder phi(o.position_hidden, o.position_layers, o.latent_dim);
  std::vector<torch::Tensor> params = psi->parameters();
  for (const auto& p : phi->parameters()) params.push_back(p);
  torch::optim::Adam adam(params, torch::optim::AdamOptions(1e-3));
  const torch::Tensor x = torch::randn({64, 1, o.input_height, o.input_width});
  const torch::Tensor r = torch::randn({64, 3});
  for (auto _ : state) {
    adam.zero_grad();
    const cwp::MetricLossTerms l = cwp::MetricLoss(psi->forward(x), phi->forward(r), r);
    l.total().backward();
    adam.step();
  }
  state.counters["images/s"] = benchmark::Counter(64.0 * static_cast<double>(state.iterations()),
                                                  benchmark::Counter::kIsRate);
  state.counters["threads"] = threads;
}

}  // namespace

// Default encoder (64x48, width 0.5), the paper's full width, and larger inputs.
// Last argument: libtorch threads (0: all cores).
BENCHMARK(BM_EncodeBatch1)
    ->Args({64, 48, 500, 0})
    ->Args({64, 48, 500, 1})
    ->Args({64, 48, 375, 0})
    ->Args({64, 48, 375, 1})
    ->Args({64, 48, 250, 0})
    ->Args({64, 48, 1000, 0})
    ->Args({64, 64, 1000, 0})
    ->Args({128, 96, 500, 0})
    ->Args({128, 128, 1000, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_TrainStep64)
    ->Args({64, 48, 500})
    ->Args({64, 48, 1000})
    ->Args({128, 96, 500})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
