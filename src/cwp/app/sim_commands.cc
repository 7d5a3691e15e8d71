#include "cwp/app/sim_commands.h"

#include <algorithm>
#include <csignal>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/core/image_resize.h"
#include "cwp/core/file_util.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/flightdata/collect.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/render/camera.h"
#include "cwp/render/camera_stream.h"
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

template <typename T>
T Get(const json& j, const char* key, T fallback, const std::string& where, const fs::path& config) {
  if (!j.contains(key)) return fallback;
  try {
    return j.at(key).get<T>();
  } catch (const json::exception&) {
    throw Error(config.string() + ": " + where + "." + key + " has the wrong type (" +
                j.at(key).dump() + ")");
  }
}

CameraStreamOptions ParseStream(const json& j, const fs::path& config) {
  CheckKeys(j,
            {"preset", "latency_s", "frame_drop_probability", "brightness", "contrast",
             "noise_sigma", "blur_sigma", "box_blur_radius", "num_patches", "patch_min_frac",
             "patch_max_frac", "motion_blur_exposure_s"},
            "camera.stream", config);
  const std::string w = "camera.stream";
  const std::string preset = Get<std::string>(j, "preset", "none", w, config);
  CWP_THROW_IF(preset != "none" && preset != "tello", config.string(), ": camera.stream.preset '",
               preset, "' is not one of none, tello");
  CameraStreamOptions o = preset == "tello" ? CameraStreamOptions::TelloLink() : CameraStreamOptions();
  PerturbationOptions& p = o.perturbation;
  o.latency_s = Get(j, "latency_s", o.latency_s, w, config);
  o.frame_drop_probability = Get(j, "frame_drop_probability", o.frame_drop_probability, w, config);
  p.brightness = Get(j, "brightness", p.brightness, w, config);
  p.contrast = Get(j, "contrast", p.contrast, w, config);
  p.noise_sigma = Get(j, "noise_sigma", p.noise_sigma, w, config);
  p.blur_sigma = Get(j, "blur_sigma", p.blur_sigma, w, config);
  p.box_blur_radius = Get(j, "box_blur_radius", p.box_blur_radius, w, config);
  p.num_patches = Get(j, "num_patches", p.num_patches, w, config);
  p.patch_min_frac = Get(j, "patch_min_frac", p.patch_min_frac, w, config);
  p.patch_max_frac = Get(j, "patch_max_frac", p.patch_max_frac, w, config);
  p.motion_blur_exposure_s = Get(j, "motion_blur_exposure_s", p.motion_blur_exposure_s, w, config);
  try {
    o.Validate();
  } catch (const Error& e) {
    throw Error(config.string() + ": " + e.what());
  }
  return o;
}

json StreamToJson(const CameraStreamOptions& o) {
  const PerturbationOptions& p = o.perturbation;
  return {{"latency_s", o.latency_s},
          {"frame_drop_probability", o.frame_drop_probability},
          {"brightness", p.brightness},
          {"contrast", p.contrast},
          {"noise_sigma", p.noise_sigma},
          {"blur_sigma", p.blur_sigma},
          {"box_blur_radius", p.box_blur_radius},
          {"num_patches", p.num_patches},
          {"patch_min_frac", p.patch_min_frac},
          {"patch_max_frac", p.patch_max_frac},
          {"motion_blur_exposure_s", p.motion_blur_exposure_s}};
}

std::uint64_t MixSeed(std::uint64_t seed, std::uint64_t index) {
  std::uint64_t z = seed + 0x9E3779B97F4A7C15ull * (index + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// The camera and scene of a config ("camera" and "scene" sections), shared by
/// collect and evaluate.
struct CameraSetup {
  CameraIntrinsics full, learn;
  bool store_full = false;
  CameraStreamOptions stream;
  SceneOptions scene;
  std::string preset;
  std::uint64_t stream_seed = 1;

  /// The renderer's camera: full resolution when full frames are stored (the
  /// learning frame is then the area-resized full frame, as on the drone).
  const CameraIntrinsics& render_camera() const { return store_full ? full : learn; }
  json ToJson() const {
    return {{"camera_preset", preset},
            {"width", learn.width},
            {"height", learn.height},
            {"fx", learn.fx},
            {"fy", learn.fy},
            {"cx", learn.cx},
            {"cy", learn.cy},
            {"store_full_resolution", store_full},
            {"full_width", full.width},
            {"full_height", full.height},
            {"stream", StreamToJson(stream)},
            {"stream_seed", stream_seed},
            {"texture", scene.texture_path},
            {"painting_width_m", scene.painting_width_m},
            {"wall_seed", scene.wall_seed}};
  }
};

CameraSetup ParseCameraSetup(const json& config, const fs::path& path,
                             const ScenarioOptions& scenario, const std::string& scene_override,
                             std::uint64_t seed) {
  const json camera = config.value("camera", json::object());
  CheckKeys(camera, {"preset", "width", "height", "store_full_resolution", "stream"}, "camera", path);
  const json scene = config.value("scene", json::object());
  CheckKeys(scene, {"texture", "painting_width_m"}, "scene", path);
  CameraSetup c;
  c.preset = Get<std::string>(camera, "preset", "tello", "camera", path);
  c.full = CameraPreset(c.preset, path);
  const int w = Get(camera, "width", CameraIntrinsics::kLearningWidth, "camera", path);
  const int h = Get(camera, "height", CameraIntrinsics::kLearningHeight, "camera", path);
  CWP_THROW_IF(w <= 0 || h <= 0 || w > c.full.width || h > c.full.height, path.string(),
               ": camera.width x height must be between 1x1 and the preset's ", c.full.width, "x",
               c.full.height, ", got ", w, "x", h);
  c.learn = c.full.Scaled(w, h);
  c.store_full = Get(camera, "store_full_resolution", false, "camera", path);
  c.stream = ParseStream(camera.value("stream", json::object()), path);
  c.stream_seed = seed;
  c.scene.painting_centre_W = TargetPosition(scenario);
  c.scene.painting_centre_W.x() = 0.0;
  c.scene.texture_path = Get(scene, "texture", c.scene.texture_path, "scene", path);
  if (!scene_override.empty()) c.scene.texture_path = scene_override;
  c.scene.painting_width_m = Get(scene, "painting_width_m", c.scene.painting_width_m, "scene", path);
  try {
    c.scene.Validate();
  } catch (const Error& e) {
    throw Error(path.string() + ": " + e.what());
  }
  return c;
}

/// The delivered frames of one run or trajectory at the render camera's
/// resolution: `clean` through the configured stream, seeded.
RenderFn DeliveredFrames(const CameraSetup& cam, const RenderFn& clean, std::uint64_t seed) {
  if (cam.stream.IsIdentity()) return clean;
  return MakeCameraStream(clean, cam.render_camera(), CameraMount(), cam.stream, seed);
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
  const CameraSetup cam =
      ParseCameraSetup(config, c.config, options.scenario, c.scene, options.seed);
  CWP_THROW_IF(c.out.empty(), "--out: an output file is required");
  CWP_THROW_IF(fs::is_directory(c.out), c.out.string(), ": is a directory, expected DATA.h5");

  CollectCameraFactory camera;
  json render_config = nullptr;
  if (!c.no_images) {
    const SceneRenderer renderer(cam.scene, cam.render_camera());  // throws naming an unreadable scene file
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

  g_interrupted = 0;
  auto previous_int = std::signal(SIGINT, OnSignal);
  auto previous_term = std::signal(SIGTERM, OnSignal);
  FlightDatasetWriter writer(c.out);
  const CollectSummary s = CollectWithCameras(
      options, camera, writer,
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
  o.grid_starts = !c.no_grid;
  o.seed = c.seed;
  o.Validate();
  const json config = c.config.empty() ? json::object() : ParseConfig(c.config);
  CheckKeys(config, {"camera", "scene"}, "", c.config);
  const CameraSetup cam = ParseCameraSetup(config, c.config, o.scenario, c.scene, o.seed);
  CWP_THROW_IF(c.controller == "pbvs" && !c.config.empty() && config.contains("camera") &&
                   !cam.stream.IsIdentity(),
               c.config.string(), ": camera.stream perturbs images, but --controller pbvs reads "
               "the true position and no images");
  ControllerFactory factory = MakePbvsController(TargetPosition(o.scenario));
  CameraFactory cameras;
  if (c.controller == "photometric") {
    // Direct visual servoing on the learning-resolution frames: I* is the clean
    // frame at r*, the depth the distance to the painting.
    const SceneRenderer renderer(cam.scene, cam.render_camera());
    const RenderFn clean = renderer.MakeRenderFn(CameraMount());
    VehicleState at_target;
    at_target.p_WB = TargetPosition(o.scenario);
    at_target.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
    GrayImage desired = clean(at_target);
    if (cam.store_full) desired = ResizeArea(desired, cam.learn.width, cam.learn.height);
    PhotometricVsOptions po;
    po.depth_m = o.scenario.target_distance_m;
    factory = MakePhotometricVsController(desired, cam.learn, CameraMount(), po);
    cameras = [cam, clean](int, std::uint64_t run_seed) -> RenderFn {
      const RenderFn frame = DeliveredFrames(cam, clean, run_seed);
      if (!cam.store_full) return frame;
      return [frame, w = cam.learn.width, h = cam.learn.height](const VehicleState& s) {
        return ResizeArea(frame(s), w, h);
      };
    };
  }
  EvaluationSummary s = EvaluateWithCameras(o, factory, cameras, c.controller);
  if (cameras) s.camera_json = cam.ToJson().dump();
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
