#pragma once
// The simulator's subcommands: collect, export-csv, contact-sheet,
// evaluate. Each throws cwp::Error for bad input before writing any output.
#include <filesystem>
#include <optional>
#include <string>

#include "cwp/sim/scenario.h"

namespace cwp {

class JobChannel;  // cwp/learn/job_channel.h

struct CollectCommand {
  std::filesystem::path config, out;
  std::string scene;       ///< overrides the painting image (--scene FILE)
  bool no_images = false;  ///< numeric data only
  bool quiet = false;
};
/// `cwp collect --config FILE --out DIR`: DIR/data.h5. The config is JSON:
///   {"collect": {CollectOptions fields, see flightdata/collect.h},
///    "camera": {"preset": "tello"|"tello_calibrated"|"paper", "width": 64, "height": 48,
///               "store_full_resolution": false,
///               "stream": {"preset": "none"|"tello", "latency_s", "frame_drop_probability",
///                          "brightness", "contrast", "noise_sigma", "blur_sigma",
///                          "box_blur_radius", "num_patches", "patch_min_frac",
///                          "patch_max_frac", "motion_blur_exposure_s"}},
///    "scene": {"texture": FILE, "painting_width_m": 1.8}}
/// every key optional. camera.stream (render/camera_stream.h) is what the camera
/// link delivers; perturbations act at the rendered resolution: the learning one,
/// or the preset's full one with store_full_resolution (the learning frame is then
/// the area-resized delivered full frame, as on the drone). Ctrl-C stops after the current
/// trajectory and leaves no DATA.h5 (the writer removes DATA.h5.part).
int RunCollectCommand(const CollectCommand& c);

/// `cwp export-csv --data DATA.h5 --out DIR`: DIR/data.csv, x = p - r*, u = v_cmd.
int RunExportCsvCommand(const std::filesystem::path& data, const std::filesystem::path& out);

/// `cwp contact-sheet --data DATA.h5 --out DIR [--traj K] [--frames N]`: DIR/contact_sheet.png,
/// N frames evenly spaced along trajectory K.
int RunContactSheetCommand(const std::filesystem::path& data, const std::filesystem::path& out,
                           int trajectory, int frames);

struct EvaluateCommand {
  std::string controller =
      "pbvs";  ///< "pbvs" (true position), "photometric", "mlvs", "dlearning" or "ddpg" (images)
  std::filesystem::path encoder;  ///< for mlvs, dlearning, ddpg: a `cwp train-encoder` directory
  std::filesystem::path
      policy;  ///< for dlearning / ddpg: a `cwp learn` / `cwp train-ddpg` directory (latent policy)
  std::string vehicle = "quadrotor";
  std::string preset = "real";
  std::optional<ScenarioOptions>
      scenario;  ///< when set, replaces the preset (cwp run: the collection's)
  int random_starts = 20;
  int extrapolation_starts = 0;  ///< starts outside the training box (EvaluationOptions)
  double extrapolation_scale = 1.5;
  /// > 0: every run flies to this horizon [s] (no stop at convergence), so the
  /// final error of every controller is measured at the same time; 0: runs stop
  /// once converged, within a 30 s limit.
  double horizon_s = 0.0;
  bool no_grid = false;  ///< held-out random starts only
  unsigned long long seed = 1;
  std::filesystem::path config;  ///< optional JSON with "camera" and "scene" (as for collect)
  std::string scene;             ///< overrides the painting image
  /// Threads the command uses (0: all cores): runs fly in parallel; libtorch runs each forward
  /// pass on one thread (several intra-op pools on two cores slow inference tenfold). The
  /// results do not depend on it.
  int threads = 1;
  std::filesystem::path out;
  bool quiet = false;
  /// Rollouts split across processes (docs/distributed.md): world_size 0 takes
  /// the job from WORLD_SIZE, RANK, MASTER_ADDR and MASTER_PORT (one process
  /// when unset); `job`, when set (cwp run's), replaces the three.
  int world_size = 0;
  int rank = 0;
  std::string master;  ///< ADDR:PORT of rank 0
  JobChannel* job = nullptr;
};
/// `cwp evaluate --controller pbvs --out DIR`: the harness on the training grid and
/// held-out random starts; DIR/evaluation.json and DIR/evaluation.csv. With
/// --config, image controllers see the configured camera and stream (seeded per
/// run from --seed). In a job of several processes each flies the runs i with
/// i % processes == rank and rank 0 gathers them and writes DIR: the files equal
/// one process's byte for byte (every run is seeded by its index alone).
int RunEvaluateCommand(const EvaluateCommand& c);

}  // namespace cwp
