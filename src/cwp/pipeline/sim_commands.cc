#include "cwp/pipeline/sim_commands.h"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/image_resize.h"
#include "cwp/core/thread_budget.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/flightdata/collect.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/learn/job_channel.h"
#include "cwp/learn/threads.h"
#include "cwp/pipeline/camera_setup.h"
#include "cwp/pipeline/commands.h"
#include "cwp/pipeline/latent.h"
#include "cwp/render/camera.h"
#include "cwp/render/camera_stream.h"
#include "cwp/render/contact_sheet.h"
#include "cwp/render/photometric_vs.h"
#include "cwp/render/scene_renderer.h"
#include "cwp/report/controllers.h"
#include "cwp/report/progress.h"
#include "cwp/vision/encoder.h"
#include "cwp/vision/mlvs.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

int RunCollectCommand(const CollectCommand& c) {
  const json config = ParseConfig(c.config);
  CheckKeys(config, {"collect", "camera", "scene"}, "", c.config);
  CollectOptions options;
  try {
    options = CollectOptionsFromJson(config.value("collect", json::object()));
  } catch (const Error& e) {
    throw Error(c.config.string() + ": " + e.what());
  }
  const CameraSetup cam =
      ParseCameraSetup(config, c.config, options.scenario, c.scene, options.seed);
  CheckOutputDirectory(c.out);
  const fs::path data_file = c.out / "data.h5";

  CollectCameraFactory camera;
  json render_config = nullptr;
  if (!c.no_images) {
    const SceneRenderer renderer(cam.scene,
                                 cam.render_camera());  // throws naming an unreadable scene file
    const RenderFn clean = renderer.MakeRenderFn(CameraMount());
    camera = [cam, clean](int k) -> CollectCameraFn {
      const RenderFn frame =
          DeliveredFrames(cam, clean, MixSeed(cam.stream_seed, static_cast<std::uint64_t>(k)));
      if (!cam.store_full)
        return [frame](const VehicleState& s) { return CollectFrames{frame(s), {}}; };
      return [frame, w = cam.learn.width, h = cam.learn.height](const VehicleState& s) {
        CollectFrames f;
        f.image_full = frame(s);
        f.image = ResizeArea(f.image_full, w, h);
        return f;
      };
    };
    render_config = cam.ToJson();
  }

  FlightDatasetWriter writer(data_file);
  CollectSummary s;
  {
    const StopSignals stop;
    Progress progress("collect", c.quiet);
    s = CollectWithCameras(
        options, camera, writer,
        [&](const CollectProgress& p) {
          char detail[96];
          std::snprintf(detail, sizeof detail, "trajectories  frames %ld  final error %.3f m %s",
                        p.frames, p.final_error_m, p.converged ? "converged" : "NOT converged");
          progress.Update(p.trajectory + 1, p.total, detail);
          return !stop.requested();
        },
        render_config);
  }
  CWP_THROW_IF(s.interrupted, "collection interrupted after ", s.trajectories, " trajectories; no ",
               data_file.string(), " written");
  writer.Finish();
  if (!c.quiet)
    std::fprintf(stderr,
                 "[collect] %d trajectories, %ld frames, %d converged, max final error %.3f m, "
                 "%.1f s -> %s\n",
                 s.trajectories, s.frames, s.converged, s.max_final_error_m, s.wall_time_s,
                 data_file.string().c_str());
  return 0;
}

int RunExportCsvCommand(const fs::path& data, const fs::path& out) {
  CheckOutputDirectory(out);
  const FlightDataset d = ReadFlightDataset(data, FrameImages::kNone);
  WriteCsv(out / "data.csv", ToTrajectoryDataset(d));
  return 0;
}

int RunContactSheetCommand(const fs::path& data, const fs::path& out, int trajectory, int frames) {
  CWP_THROW_IF(frames < 1, "--frames must be >= 1, got ", frames);
  CheckOutputDirectory(out);
  const FlightFrameReader reader(data);  // one trajectory's frames, not the file's
  CWP_THROW_IF(trajectory < 0 || trajectory >= reader.num_trajectories(), "--traj ", trajectory,
               " out of range: ", data.string(), " has ", reader.num_trajectories(),
               " trajectories");
  const std::vector<GrayImage> images = reader.Read(trajectory);
  std::vector<GrayImage> picked;
  const int n = static_cast<int>(images.size());
  const int m = std::min(frames, n);
  for (int k = 0; k < m; ++k)
    picked.push_back(images[m == 1 ? 0 : static_cast<size_t>(k) * (n - 1) / (m - 1)]);
  WriteContactSheet(out / "contact_sheet.png", picked);
  return 0;
}

namespace {

// The evaluation's options from the command: scenario, starts, horizon, seed, threads.
EvaluationOptions EvaluationOptionsOf(const EvaluateCommand& c) {
  EvaluationOptions o;
  CWP_THROW_IF(c.preset != "real" && c.preset != "sim", "--preset must be real or sim, got '",
               c.preset, "'");
  o.scenario = c.preset == "sim" ? ScenarioOptions::Simulation() : ScenarioOptions::RealFlight();
  if (c.scenario) o.scenario = *c.scenario;
  o.vehicle = c.vehicle;
  o.random_starts = c.random_starts;
  o.extrapolation_starts = c.extrapolation_starts;
  o.extrapolation_scale = c.extrapolation_scale;
  CWP_THROW_IF(c.horizon_s < 0 || !std::isfinite(c.horizon_s), "--horizon must be >= 0 s, got ",
               c.horizon_s);
  if (c.horizon_s > 0) {
    o.time_limit_s = c.horizon_s;
    o.stop_on_converge = false;
  }
  o.grid_starts = !c.no_grid;
  o.seed = c.seed;
  CWP_THROW_IF(c.threads < 0, "--threads must be >= 0 (0: all cores), got ", c.threads);
  o.threads = BudgetedThreads(c.threads);
  o.Validate();
  return o;
}

// What flies: the controller of every run and, for the image controllers, the
// camera of every run (direct visual servoing and the latent controllers see the
// learning-resolution frames; I* is the clean frame at r*, the depth the
// distance to the painting).
struct EvaluatedController {
  ControllerFactory factory;
  CameraFactory cameras;
};
EvaluatedController MakeEvaluatedController(const EvaluateCommand& c, const EvaluationOptions& o,
                                            const CameraSetup& cam,
                                            const std::optional<ImageEncoder>& encoder,
                                            const std::optional<Policy>& policy) {
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  if (c.controller == "pbvs") return {MakePbvsController(r_star), {}};
  const ImageLoop loop = MakeImageLoop(cam, r_star);
  if (c.controller == "photometric") {
    PhotometricVsOptions po;
    po.depth_m = o.scenario.target_distance_m;
    return {MakePhotometricVsController(loop.desired, cam.learn, CameraMount(), po), loop.cameras};
  }
  CWP_THROW_IF(cam.learn.width != encoder->options().input_width ||
                   cam.learn.height != encoder->options().input_height,
               "--encoder ", c.encoder.string(), " takes ", encoder->options().input_width, "x",
               encoder->options().input_height, " frames but the camera gives ", cam.learn.width,
               "x", cam.learn.height);
  if (c.controller == "mlvs")
    return {MakeMlvsController(*encoder, loop.desired, r_star), loop.cameras};
  return {MakeLatentPolicyController(*encoder, *policy, encoder->Encode(loop.desired)),
          loop.cameras};
}

void PrintEvaluation(const EvaluateCommand& c, const EvaluationSummary& s) {
  std::fprintf(stderr,
               "[evaluate %s] %s: grid %d/%d converged, random %d/%d converged, median final "
               "error %.3f m, median time to converge %.2f s%s -> %s\n",
               c.controller.c_str(), s.vehicle_name.c_str(), s.grid.converged, s.grid.runs,
               s.random.converged, s.random.runs, s.overall.median_final_error_m,
               s.overall.median_time_to_converge_s,
               s.extrapolation.runs > 0
                   ? (", extrapolation " + std::to_string(s.extrapolation.converged) + "/" +
                      std::to_string(s.extrapolation.runs) + " converged")
                         .c_str()
                   : "",
               c.out.string().c_str());
}

// What every process of a distributed evaluation must share: the controller,
// the options, the camera and the networks' manifests (which hold their
// weights' SHA-256).
std::string Fingerprint(const EvaluateCommand& c, const EvaluationOptions& o,
                        const CameraSetup& cam) {
  std::string f = c.controller;
  f += '\n';
  f += EvaluationOptionsTable().Write(o).dump();
  f += '\n';
  f += cam.ToJson().dump();
  for (const fs::path& manifest : {c.encoder / "encoder.json", c.policy / "policy.json"})
    if (!manifest.parent_path().empty() && fs::exists(manifest)) f += ReadFile(manifest);
  return f;
}

// This process's share of the runs (EvaluationShard); rank 0 gets every other
// process's and returns the whole summary. A failure in any process fails the
// job on all of them (JobChannel::Step).
EvaluationSummary EvaluateAcrossJob(const EvaluateCommand& c, const EvaluationOptions& o,
                                    const EvaluatedController& ec, const std::string& fingerprint,
                                    JobChannel& job) {
  const EvaluationShard shard{job.rank(), job.size()};
  job.Agree("evaluation (controller, options, camera, networks)", fingerprint);
  EvaluationSummary s;
  job.Step(
      [&] {
        Progress progress("evaluate " + c.controller + " (rank " + std::to_string(shard.rank) +
                              " of " + std::to_string(shard.size) + ")",
                          c.quiet);
        s = EvaluateWithCameras(
            o, ec.factory, ec.cameras, c.controller,
            [&](int done, int total) { progress.Update(done, total, "runs"); }, shard);
        return ShardRunsJsonString(s, shard);
      },
      [&](const std::vector<std::string>& all) {
        for (int r = 1; r < shard.size; ++r)
          MergeShardRuns(all[static_cast<size_t>(r)], {r, shard.size},
                         "distributed evaluation: rank " + std::to_string(r) + "'s runs", &s);
      });
  if (shard.rank != 0 && !c.quiet)
    std::fprintf(stderr, "[evaluate %s] rank %d of %d: flew its runs; rank 0 writes the results\n",
                 c.controller.c_str(), shard.rank, shard.size);
  return s;
}

}  // namespace

int RunEvaluateCommand(const EvaluateCommand& c) {
  CWP_THROW_IF(!IsEvaluateController(c.controller), "--controller '", c.controller,
               "' is not available (available: pbvs, photometric, mlvs, dlearning, ddpg)");
  const bool learned = c.controller == "dlearning" || c.controller == "ddpg";
  const bool latent = c.controller == "mlvs" || learned;
  CWP_THROW_IF(latent && c.encoder.empty(), "--controller ", c.controller,
               " needs --encoder DIR (from `cwp train-encoder`)");
  CWP_THROW_IF(learned && c.policy.empty(), "--controller ", c.controller,
               " needs --policy DIR (from `cwp ", c.controller == "ddpg" ? "train-ddpg" : "learn",
               "` on `cwp encode-dataset` data)");
  CWP_THROW_IF(c.out.empty(), "--out: an output directory is required");
  const EvaluationOptions o = EvaluationOptionsOf(c);
  ConfigureThreads(1);
  json config = c.config.empty() ? json::object() : ParseConfig(c.config);
  std::optional<ImageEncoder> encoder;
  std::optional<Policy> policy;
  if (learned) policy = Policy::Load(c.policy);
  if (latent) encoder = ImageEncoder::Load(c.encoder);
  // Without --config, an image controller sees the camera and scene the encoder
  // (when given) was trained on.
  if (c.controller != "pbvs" && c.config.empty() && !c.encoder.empty())
    config = EncoderCameraConfig(c.encoder);
  CheckKeys(config, {"camera", "scene"}, "", c.config);
  const CameraSetup cam = ParseCameraSetup(config, c.config, o.scenario, c.scene, o.seed);
  CWP_THROW_IF(c.controller == "pbvs" && !c.config.empty() && config.contains("camera") &&
                   !cam.stream.IsIdentity(),
               c.config.string(),
               ": camera.stream perturbs images, but --controller pbvs reads "
               "the true position and no images");
  EvaluatedController ec = MakeEvaluatedController(c, o, cam, encoder, policy);
  ec.factory = OnOneThreadPerRun(ec.factory);
  std::unique_ptr<JobChannel> own_job;
  JobChannel* job = c.job;
  if (!job) {
    const DistributedOptions d =
        DistributedOptions::FromFlagsOrEnvironment(c.world_size, c.rank, c.master);
    if (d.enabled()) job = (own_job = std::make_unique<JobChannel>(d)).get();
  }
  EvaluationSummary s;
  if (job) {
    s = EvaluateAcrossJob(c, o, ec, Fingerprint(c, o, cam), *job);
    if (job->rank() != 0) return 0;
  } else {
    Progress progress("evaluate " + c.controller, c.quiet);
    s = EvaluateWithCameras(o, ec.factory, ec.cameras, c.controller,
                            [&](int done, int total) { progress.Update(done, total, "runs"); });
  }
  if (ec.cameras) s.camera_json = cam.ToJson().dump();
  WriteEvaluationCsv(c.out / "evaluation.csv", s);
  WriteEvaluationJson(c.out / "evaluation.json", s);
  if (!c.quiet) PrintEvaluation(c, s);
  return 0;
}

}  // namespace cwp
