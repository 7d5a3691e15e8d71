#include "cwp/pipeline/camera_setup.h"

#include <algorithm>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/image_resize.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

json ParseConfig(const fs::path& path) { return ReadJsonFile(path); }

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

namespace {
template <typename T>
T Get(const json& j, const char* key, T fallback, const std::string& where,
      const fs::path& config) {
  return ConfigValue(j, key, std::move(fallback), where, config);
}

// camera.stream: "preset" (none or tello) first, then the declared fields
// (render/camera_stream.h) override it.
CameraStreamOptions ParseStream(const json& j, const fs::path& config) {
  const JsonObject in(j, config.string(), "camera.stream");
  const std::string preset = in.Choice("preset", "none", {"none", "tello"});
  CameraStreamOptions o =
      preset == "tello" ? CameraStreamOptions::TelloLink() : CameraStreamOptions();
  CameraStreamOptionsTable().Read(in, &o);
  try {
    o.Validate();
  } catch (const Error& e) {
    throw Error(config.string() + ": " + e.what());
  }
  return o;
}

json StreamToJson(const CameraStreamOptions& o) { return CameraStreamOptionsTable().Write(o); }

}  // namespace

json CameraSetup::ToJson() const {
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

CameraSetup ParseCameraSetup(const json& config, const fs::path& path,
                             const ScenarioOptions& scenario, const std::string& scene_override,
                             std::uint64_t seed) {
  const json camera = config.value("camera", json::object());
  CheckKeys(camera, {"preset", "width", "height", "store_full_resolution", "stream"}, "camera",
            path);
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
  c.scene.painting_width_m =
      Get(scene, "painting_width_m", c.scene.painting_width_m, "scene", path);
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

json ConfigFromRenderJson(const json& render) {
  CWP_THROW_IF(!render.is_object(),
               "render configuration missing (data collected without images?)");
  json camera = {{"preset", render.value("camera_preset", std::string("tello"))},
                 {"width", render.at("width")},
                 {"height", render.at("height")}};
  if (render.contains("store_full_resolution"))
    camera["store_full_resolution"] = render["store_full_resolution"];
  json scene = {{"painting_width_m", render.at("painting_width_m")}};
  if (render.contains("texture")) scene["texture"] = render["texture"];
  return {{"camera", camera}, {"scene", scene}};
}

GrayImage DesiredImage(const CameraSetup& cam, const RenderFn& clean,
                       const Eigen::Vector3d& r_star) {
  VehicleState s;
  s.p_WB = r_star;
  s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
  const GrayImage g = clean(s);
  return cam.store_full ? ResizeArea(g, cam.learn.width, cam.learn.height) : g;
}

RenderFn LearningFrames(const CameraSetup& cam, const RenderFn& clean, std::uint64_t seed) {
  const RenderFn frame = DeliveredFrames(cam, clean, seed);
  if (!cam.store_full) return frame;
  return [frame, w = cam.learn.width, h = cam.learn.height](const VehicleState& s) {
    return ResizeArea(frame(s), w, h);
  };
}

ImageLoop MakeImageLoop(const CameraSetup& cam, const Eigen::Vector3d& r_star) {
  ImageLoop loop;
  loop.cam = cam;
  const SceneRenderer renderer(cam.scene, cam.render_camera());
  loop.clean = renderer.MakeRenderFn(CameraMount());  // keeps the renderer's state alive
  loop.desired = DesiredImage(cam, loop.clean, r_star);
  loop.cameras = [cam, clean = loop.clean](int, std::uint64_t run_seed) -> RenderFn {
    return LearningFrames(cam, clean, run_seed);
  };
  return loop;
}

json EncoderCameraConfig(const fs::path& encoder_dir) {
  const fs::path report = encoder_dir / "encoder_report.json";
  if (!fs::exists(report)) return json::object();
  const json r = ParseConfig(report);
  if (r.contains("render") && r["render"].is_object()) return ConfigFromRenderJson(r["render"]);
  return json::object();
}

}  // namespace cwp
