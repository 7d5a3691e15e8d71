#include "cwp/app/sim_commands.h"

#include <algorithm>
#include <csignal>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/flightdata/collect.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/render/camera.h"
#include "cwp/render/contact_sheet.h"
#include "cwp/render/photometric_vs.h"
#include "cwp/render/scene_renderer.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

volatile std::sig_atomic_t g_interrupted = 0;
void OnSignal(int) { g_interrupted = 1; }

json ParseConfig(const fs::path& path) {
  try {
    return json::parse(ReadFile(path));
  } catch (const json::parse_error& e) {
    std::string what = e.what();
    throw Error(path.string() + ": invalid JSON: " + what.substr(what.find(':') + 1));
  }
}

CameraIntrinsics CameraPreset(const std::string& name, const fs::path& config) {
  if (name == "tello") return CameraIntrinsics::TelloEdu();
  if (name == "tello_calibrated") return CameraIntrinsics::TelloEduCalibrated();
  if (name == "paper") return CameraIntrinsics::PaperSim();
  throw Error(config.string() + ": camera.preset '" + name +
              "' is not one of tello, tello_calibrated, paper");
}

void CheckKeys(const json& j, const std::vector<std::string>& allowed, const std::string& where,
               const fs::path& config) {
  CWP_THROW_IF(!j.is_object(), config.string(), ": '", where, "' must be a JSON object");
  for (const auto& [key, value] : j.items()) {
    (void)value;
    CWP_THROW_IF(std::find(allowed.begin(), allowed.end(), key) == allowed.end(), config.string(),
                 ": unknown key '", where.empty() ? key : where + "." + key, "'");
  }
}

}  // namespace

int RunCollectCommand(const CollectCommand& c) {
  const json config = ParseConfig(c.config);
  CheckKeys(config, {"collect", "camera", "scene"}, "", c.config);
  CollectOptions options;
  try {
    options = CollectOptionsFromJson(config.value("collect", json::object()));
  } catch (const Error& e) {
    throw Error(c.config.string() + ": " + e.what());
  }
  const json camera = config.value("camera", json::object());
  CheckKeys(camera, {"preset", "width", "height", "store_full_resolution"}, "camera", c.config);
  const json scene = config.value("scene", json::object());
  CheckKeys(scene, {"texture", "painting_width_m"}, "scene", c.config);
  CWP_THROW_IF(c.out.empty(), "--out: an output file is required");
  CWP_THROW_IF(fs::is_directory(c.out), c.out.string(), ": is a directory, expected DATA.h5");

  RenderFn render;
  json render_config = nullptr;
  if (!c.no_images) {
    const CameraIntrinsics full = CameraPreset(camera.value("preset", std::string("tello")), c.config);
    const CameraIntrinsics learn =
        full.Scaled(camera.value("width", CameraIntrinsics::kLearningWidth),
                    camera.value("height", CameraIntrinsics::kLearningHeight));
    CWP_THROW_IF(camera.value("store_full_resolution", false), c.config.string(),
                 ": camera.store_full_resolution is not supported by `cwp collect` yet");
    SceneOptions so;
    so.painting_centre_W = TargetPosition(options.scenario);
    so.painting_centre_W.x() = 0.0;
    if (scene.contains("texture")) so.texture_path = scene["texture"].get<std::string>();
    if (!c.scene.empty()) so.texture_path = c.scene;
    so.painting_width_m = scene.value("painting_width_m", so.painting_width_m);
    const SceneRenderer renderer(so, learn);  // throws naming an unreadable scene file
    render = renderer.MakeRenderFn(CameraMount());
    render_config = {{"camera_preset", camera.value("preset", std::string("tello"))},
                     {"width", learn.width},
                     {"height", learn.height},
                     {"fx", learn.fx},
                     {"fy", learn.fy},
                     {"cx", learn.cx},
                     {"cy", learn.cy},
                     {"texture", so.texture_path},
                     {"painting_width_m", so.painting_width_m},
                     {"wall_seed", so.wall_seed}};
  }

  g_interrupted = 0;
  auto previous_int = std::signal(SIGINT, OnSignal);
  auto previous_term = std::signal(SIGTERM, OnSignal);
  FlightDatasetWriter writer(c.out);
  const CollectSummary s = Collect(
      options, render, writer,
      [&](const CollectProgress& p) {
        if (!c.quiet) {
          std::fprintf(stderr, "\r[collect] trajectory %d/%d  frames %ld  final error %.3f m %s",
                       p.trajectory + 1, p.total, p.frames, p.final_error_m,
                       p.converged ? "converged    " : "NOT converged");
          std::fflush(stderr);
        }
        return g_interrupted == 0;
      },
      render_config);
  std::signal(SIGINT, previous_int);
  std::signal(SIGTERM, previous_term);
  if (!c.quiet) std::fprintf(stderr, "\n");
  CWP_THROW_IF(s.interrupted, "collection interrupted after ", s.trajectories,
               " trajectories; no ", c.out.string(), " written");
  writer.Finish();
  if (!c.quiet)
    std::fprintf(stderr, "[collect] %d trajectories, %ld frames, %d converged, max final error %.3f m, %.1f s -> %s\n",
                 s.trajectories, s.frames, s.converged, s.max_final_error_m, s.wall_time_s,
                 c.out.string().c_str());
  return 0;
}

int RunExportCsvCommand(const fs::path& data, const fs::path& out) {
  const FlightDataset d = ReadFlightDataset(data, /*load_images=*/false);
  WriteCsv(out, ToTrajectoryDataset(d));
  return 0;
}

int RunContactSheetCommand(const fs::path& data, const fs::path& out, int trajectory, int frames) {
  CWP_THROW_IF(frames < 1, "--frames must be >= 1, got ", frames);
  const FlightDataset d = ReadFlightDataset(data, /*load_images=*/true);
  CWP_THROW_IF(trajectory < 0 || trajectory >= static_cast<int>(d.trajectories.size()),
               "--traj ", trajectory, " out of range: ", data.string(), " has ",
               d.trajectories.size(), " trajectories");
  const FlightTrajectory& tr = d.trajectories[trajectory];
  CWP_THROW_IF(tr.images.empty(), data.string(), ": trajectory ", trajectory,
               " has no images (collected with --no-images?)");
  std::vector<GrayImage> picked;
  const int n = static_cast<int>(tr.images.size());
  const int m = std::min(frames, n);
  for (int k = 0; k < m; ++k)
    picked.push_back(tr.images[m == 1 ? 0 : static_cast<size_t>(k) * (n - 1) / (m - 1)]);
  WriteContactSheet(out, picked);
  return 0;
}

int RunEvaluateCommand(const EvaluateCommand& c) {
  CWP_THROW_IF(c.controller != "pbvs" && c.controller != "photometric", "--controller '",
               c.controller, "' is not available (available: pbvs, photometric)");
  CWP_THROW_IF(c.out.empty(), "--out: an output directory is required");
  EvaluationOptions o;
  CWP_THROW_IF(c.preset != "real" && c.preset != "sim", "--preset must be real or sim, got '",
               c.preset, "'");
  o.scenario = c.preset == "sim" ? ScenarioOptions::Simulation() : ScenarioOptions::RealFlight();
  o.vehicle = c.vehicle;
  o.random_starts = c.random_starts;
  o.seed = c.seed;
  o.Validate();
  ControllerFactory factory = MakePbvsController(TargetPosition(o.scenario));
  RenderFn render;
  if (c.controller == "photometric") {
    // Direct visual servoing on 64x48 frames of the default scene: I* is the frame
    // at r*, the depth the distance to the painting.
    const CameraIntrinsics cam = CameraIntrinsics::TelloEdu().Scaled(
        CameraIntrinsics::kLearningWidth, CameraIntrinsics::kLearningHeight);
    SceneOptions so;
    so.painting_centre_W = TargetPosition(o.scenario);
    so.painting_centre_W.x() = 0.0;
    const SceneRenderer renderer(so, cam);
    render = renderer.MakeRenderFn(CameraMount());
    VehicleState at_target;
    at_target.p_WB = TargetPosition(o.scenario);
    at_target.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
    PhotometricVsOptions po;
    po.depth_m = o.scenario.target_distance_m;
    factory = MakePhotometricVsController(render(at_target), cam, CameraMount(), po);
  }
  const EvaluationSummary s = Evaluate(o, factory, render, c.controller);
  WriteEvaluationCsv(c.out / "evaluation.csv", s);
  WriteEvaluationJson(c.out / "evaluation.json", s);
  if (!c.quiet)
    std::fprintf(stderr,
                 "[evaluate %s] %s: grid %d/%d converged, random %d/%d converged, median final "
                 "error %.3f m, median time to converge %.2f s -> %s\n",
                 c.controller.c_str(), s.vehicle_name.c_str(), s.grid.converged, s.grid.runs,
                 s.random.converged, s.random.runs, s.overall.median_final_error_m,
                 s.overall.median_time_to_converge_s, c.out.string().c_str());
  return 0;
}

}  // namespace cwp
