#pragma once
// Camera, scene and camera-stream configuration shared by the simulator's
// commands (collect, evaluate, train-encoder): the "camera" and "scene" sections
// of a JSON config (see sim_commands.h for the keys).
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cwp/core/error.h"
#include "cwp/core/hash.h"
#include "cwp/core/json_strict.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/render/camera.h"
#include "cwp/render/camera_stream.h"
#include "cwp/render/scene_renderer.h"
#include "cwp/sim/scenario.h"

namespace cwp {

/// Reads a JSON config with ReadJsonFile (size cap, duplicate keys refused);
/// cwp::Error naming the file.
nlohmann::json ParseConfig(const std::filesystem::path& path);
/// Rejects keys of object `j` not in `allowed` (cwp::Error naming config and key).
void CheckKeys(const nlohmann::json& j, const std::vector<std::string>& allowed,
               const std::string& where, const std::filesystem::path& config);
/// j[key] as a T by the strict rules of JsonAs (an int field takes only an
/// integer that fits), `fallback` when absent; cwp::Error "CONFIG: where.key must
/// be ..., got VALUE" otherwise.
template <typename T>
T ConfigValue(const nlohmann::json& j, const char* key, T fallback, const std::string& where,
              const std::filesystem::path& config) {
  if (!j.contains(key)) return fallback;
  return JsonAs<T>(j.at(key), config.string() + ": " + (where.empty() ? "" : where + ".") + key);
}

/// The camera preset `name` (errors name `config`).
CameraIntrinsics CameraPreset(const std::string& name, const std::filesystem::path& config);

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
  /// Everything above, for the outputs' metadata ("render" in datasets).
  nlohmann::json ToJson() const;
};

/// Reads config["camera"] and config["scene"] (both optional); the painting is
/// centred on r*'s y, z on the wall x = 0; `scene_override` (--scene) wins.
CameraSetup ParseCameraSetup(const nlohmann::json& config, const std::filesystem::path& path,
                             const ScenarioOptions& scenario, const std::string& scene_override,
                             std::uint64_t seed);
/// The inverse of CameraSetup::ToJson for the keys a config carries: a config
/// {"camera": ..., "scene": ...} that reproduces a dataset's camera and scene.
nlohmann::json ConfigFromRenderJson(const nlohmann::json& render);

/// I*: the clean frame `clean` renders at r*, facing the painting, at the learning
/// resolution (resized when the render camera is the full one).
GrayImage DesiredImage(const CameraSetup& cam, const RenderFn& clean,
                       const Eigen::Vector3d& r_star);

/// The delivered frames of one run or trajectory at the render camera's
/// resolution: `clean` through the configured stream, seeded.
RenderFn DeliveredFrames(const CameraSetup& cam, const RenderFn& clean, std::uint64_t seed);
/// DeliveredFrames resized to the learning resolution when the render camera is
/// the full one.
RenderFn LearningFrames(const CameraSetup& cam, const RenderFn& clean, std::uint64_t seed);

/// The camera loop of the image controllers: the camera and scene of `cam`, the
/// clean renderer, I* at r*, and one camera per run (LearningFrames seeded with
/// the run's seed).
struct ImageLoop {
  CameraSetup cam;
  RenderFn clean;
  GrayImage desired;
  CameraFactory cameras;
};
ImageLoop MakeImageLoop(const CameraSetup& cam, const Eigen::Vector3d& r_star);

/// {"camera", "scene"} of the frames an encoder was trained on (its
/// encoder_report.json "render"); an empty object when the report has none.
nlohmann::json EncoderCameraConfig(const std::filesystem::path& encoder_dir);

}  // namespace cwp
