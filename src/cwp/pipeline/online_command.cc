#include "cwp/pipeline/online_command.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/thread_budget.h"
#include "cwp/dlearning/dlearning_json.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/learn/threads.h"
#include "cwp/pipeline/camera_setup.h"
#include "cwp/pipeline/commands.h"
#include "cwp/pipeline/latent.h"
#include "cwp/report/report.h"
#include "cwp/vision/encoder.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// What both online learners fly with: the logged latent data, the encoder, the
// encoder's camera closed around r*, and s* = s(I*).
struct LatentFlights {
  Dataset data;
  ImageEncoder encoder;
  ImageLoop loop;
  Eigen::VectorXd s_star;
};
LatentFlights LoadLatentFlights(const fs::path& latent_csv, const fs::path& encoder_dir,
                                const ScenarioOptions& scenario, const std::string& scene,
                                std::uint64_t seed) {
  Dataset data = ReadCsv(latent_csv);
  ImageEncoder encoder = ImageEncoder::Load(encoder_dir);
  CWP_THROW_IF(data.n != encoder.options().latent_dim, latent_csv.string(), ": states have ",
               data.n, " dimensions, the encoder's latent ", encoder.options().latent_dim);
  const CameraSetup cam = ParseCameraSetup(
      EncoderCameraConfig(encoder_dir), encoder_dir / "encoder_report.json", scenario, scene, seed);
  ImageLoop loop = MakeImageLoop(cam, TargetPosition(scenario));
  Eigen::VectorXd s_star = encoder.Encode(loop.desired);
  return {std::move(data), std::move(encoder), std::move(loop), std::move(s_star)};
}

}  // namespace

namespace {

// The flights of the online mode: every start of the scenario's training grid,
// recorded every `stride`-th frame.
EvaluationOptions GridFlights(const OnlineImagesCommand& c) {
  EvaluationOptions o;
  o.scenario = c.scenario;
  o.vehicle = c.vehicle;
  o.grid_starts = true;
  o.random_starts = 0;
  o.seed = c.seed;
  o.trajectory_stride = c.stride;
  o.Validate();
  return o;
}

// c_0 = PBVS: its closed loop from the grid (true position), its flights `data`.
FlightBatch PbvsBatch(const EvaluationOptions& o, const Dataset& data) {
  FlightBatch initial;
  initial.data = data;
  const EvaluationSummary s =
      Evaluate(o, MakePbvsController(TargetPosition(o.scenario)), RenderFn(), "pbvs");
  initial.converged_fraction = s.overall.convergence_rate;
  initial.median_settling_time_s = s.overall.median_time_to_converge_s;
  return initial;
}

}  // namespace

int RunOnlineImagesCommand(const OnlineImagesCommand& c) {
  c.options.Validate();
  CheckOutputDirectory(c.out);
  CWP_THROW_IF(c.stride < 1, "online: stride must be >= 1, got ", c.stride);
  EvaluationOptions o = GridFlights(c);
  const LatentFlights f = LoadLatentFlights(c.latent_csv, c.encoder, o.scenario, c.scene, o.seed);
  const Dataset& data = f.data;
  const ImageEncoder& encoder = f.encoder;
  const ImageLoop& loop = f.loop;
  const Eigen::VectorXd& s_star = f.s_star;

  const FlightBatch initial = PbvsBatch(o, data);
  EnsureDirectory(c.out / "online");
  json flights = json::array();
  const auto t0 = std::chrono::steady_clock::now();
  o.threads = BudgetedThreads(std::max(1, c.flight_threads));
  const FlyFunction fly = [&](const Policy& p, int k) {
    // One libtorch thread per flight, on whichever thread flies it (this one
    // too when one flies at a time); the learner's own after.
    const EvaluationSummary s =
        EvaluateWithCameras(o, OnOneThreadPerRun(MakeLatentPolicyController(encoder, p, s_star)),
                            loop.cameras, std::string("c").append(std::to_string(k)));
    ConfigureThreads(c.options.num_threads);
    WriteEvaluationCsv(c.out / "online" / ("flights_" + std::to_string(k) + ".csv"), s);
    flights.push_back({{"k", k},
                       {"runs", s.overall.runs},
                       {"converged", s.overall.converged},
                       {"median_final_error_m", s.overall.median_final_error_m},
                       {"median_time_to_converge_s", s.overall.median_time_to_converge_s}});
    if (!c.quiet)
      std::fprintf(stderr,
                   "[online] flew c_%d%s from %d grid starts: %d converged, median final error "
                   "%.3f m (%s)\n",
                   k, k == 0 ? " (behaviour clone of PBVS)" : "", s.overall.runs,
                   s.overall.converged, s.overall.median_final_error_m,
                   FormatDuration(
                       std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count())
                       .c_str());
    return FlightBatchFromEvaluation(s, encoder.options().latent_dim);
  };
  ProgressCallback progress;
  if (!c.quiet)
    progress = [&](const IterationRecord& r) {
      const double el =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::fprintf(stderr, "[online] %s\n", ProgressLine(r, c.options.max_iterations, el).c_str());
    };
  if (!c.quiet)
    std::fprintf(stderr,
                 "[online] c_0 = PBVS: %zu flights, %.0f%% converged; %d iterations, seed %llu\n",
                 data.trajectories.size(), 100 * initial.converged_fraction,
                 c.options.max_iterations, static_cast<unsigned long long>(c.options.seed));
  DLearningResult r;
  try {
    r = RunOnlineWithFlights(initial, fly, c.options, /*require_no_slower=*/false, progress);
  } catch (const Error& e) {
    throw Error(c.latent_csv.string() + ": " + e.what());
  }
  int accepted = 0;
  for (const auto& it : r.iterations) accepted += it.policy_accepted ? 1 : 0;
  WriteLearnOutputs(c.out, "online", c.latent_csv.string(), r.data, c.options, r,
                    {{"online",
                      {{"initial_pbvs_converged_fraction", initial.converged_fraction},
                       {"initial_pbvs_median_settling_time_s", initial.median_settling_time_s},
                       {"flights", flights},
                       {"accepted_candidates", accepted},
                       {"vehicle", c.vehicle},
                       {"flight_seed", c.seed},
                       {"stride", c.stride}}}});
  if (!c.quiet)
    std::fprintf(stderr,
                 "[online] %d of %zu candidates accepted; final policy %s by its D-function; wrote "
                 "%s (%.1f s)\n",
                 accepted, r.iterations.size(),
                 r.evaluation.certified ? "certified" : "NOT certified", c.out.string().c_str(),
                 r.seconds);
  return 0;
}

int RunOnlineRlCommand(const OnlineRlCommand& c) {
  c.options.Validate();
  CWP_THROW_IF(c.options.algorithm != RlAlgorithm::kDdpg,
               "online rl: only ddpg learns online here");
  CWP_THROW_IF(c.rounds < 1 || c.flights_per_round < 1 || c.stride < 1,
               "online rl: rounds, flights_per_round and stride must be >= 1");
  EvaluationOptions o;
  o.scenario = c.scenario;
  o.vehicle = c.vehicle;
  o.grid_starts = false;
  o.random_starts = c.flights_per_round;
  o.trajectory_stride = c.stride;
  o.time_limit_s = c.time_limit_s;
  o.threads = 1;
  o.Validate();
  const LatentFlights f = LoadLatentFlights(c.latent_csv, c.encoder, o.scenario, c.scene, c.seed);
  const Dataset& data = f.data;
  const ImageEncoder& encoder = f.encoder;
  const ImageLoop& loop = f.loop;
  const Eigen::VectorXd& s_star = f.s_star;

  RlTrainer t(data, c.options);
  const int per_round = c.options.steps / c.rounds;
  json rounds = json::array();
  for (int r = 1; r <= c.rounds; ++r) {
    t.Train(r == c.rounds ? c.options.steps - per_round * (c.rounds - 1) : per_round);
    if (r == c.rounds) break;
    // The flights of this round: their own starts and noise (streams of the seed).
    o.seed = RunSeed(c.seed * 7919ULL + 17, r);
    const Policy actor = t.actor();
    const ControllerFactory base = MakeLatentPolicyController(encoder, actor, s_star);
    const Eigen::VectorXd bound = actor.action_bound();
    const double sigma = c.options.exploration_sigma;
    auto counter = std::make_shared<std::atomic<std::uint64_t>>(0);
    const std::uint64_t noise_seed = o.seed;
    const ControllerFactory noisy = [base, counter, noise_seed, sigma, bound]() {
      const VelocityController inner = base();
      auto rng =
          std::make_shared<std::mt19937_64>(RunSeed(noise_seed, static_cast<int>((*counter)++)));
      return VelocityController([inner, rng, sigma, bound](const Observation& obs) {
        Eigen::Vector3d v = inner(obs);
        std::normal_distribution<double> normal(0.0, 1.0);
        for (int j = 0; j < 3 && j < bound.size(); ++j)
          v(j) = std::clamp(v(j) + sigma * bound(j) * normal(*rng), -bound(j), bound(j));
        return v;
      });
    };
    const EvaluationSummary s = EvaluateWithCameras(o, noisy, loop.cameras, "ddpg_online");
    const FlightBatch b = FlightBatchFromEvaluation(s, encoder.options().latent_dim);
    if (!b.data.trajectories.empty()) t.AddData(b.data);
    rounds.push_back({{"round", r},
                      {"after_steps", t.history().empty() ? 0 : t.history().back().step},
                      {"flights", s.random.runs},
                      {"converged", s.random.converged},
                      {"median_final_error_m", s.random.median_final_error_m},
                      {"transitions", t.num_transitions()}});
    if (!c.quiet)
      std::fprintf(stderr,
                   "[online ddpg] round %d/%d: %d/%d flights converged, buffer %d transitions\n", r,
                   c.rounds - 1, s.random.converged, s.random.runs, t.num_transitions());
  }
  TrainRlCommand rc;
  rc.data = c.latent_csv;
  rc.out = c.out;
  rc.options = c.options;
  WriteRlOutputs(rc, t, data,
                 {{"online",
                   {{"rounds", rounds},
                    {"flights_per_round", c.flights_per_round},
                    {"time_limit_s", c.time_limit_s},
                    {"exploration_sigma", c.options.exploration_sigma},
                    {"flight_seed", c.seed},
                    {"stride", c.stride},
                    {"buffer", "the logged flights, then the actor's own exploratory flights"}}}});
  return 0;
}

}  // namespace cwp
