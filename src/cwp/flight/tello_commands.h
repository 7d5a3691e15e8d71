#pragma once
// The real-flight commands: `cwp fly`, `cwp collect-real`,
// `cwp tello-emulator`, and `cwp render` (the simulated camera's frame at a
// position, e.g. the target image I* for flights against the emulator).
//
// Config (JSON, every section and key optional; unknown keys are errors):
//   "tello": {
//     "link":   {"drone_ip", "drone_command_port", "local_ip", "local_command_port",
//                "state_port", "video_port", "reply_timeout_s", "motion_timeout_s",
//                "keepalive_s"},
//     "rc":     {"rc_per_m_s_xy", "rc_per_m_s_z", "heading_rad"},
//     "safety": {"geofence_half_size_m": [x, y, z], "geofence_margin_m", "max_speed_m_s",
//                "max_output_m_s", "stale_output_s", "lost_hover_s", "lost_land_s",
//                "min_battery_pct", "ood_threshold", "max_hover_s"},
//     "flight": {"control_rate_hz", "time_limit_s", "converge_hold_s", "converge_radius_m",
//                "first_frame_timeout_s", "frozen_frame_mad"},
//     "pose":   {"source": "mocap" | "mission_pad" | "none", "mocap_ip", "mocap_port",
//                "pad_origin_W": [x, y, z], "pad_yaw_rad"}
//   },
//   "collect": {...}      collect-real: scenario (r*, grid starts) and PBVS, as for `cwp collect`
//   "collect_real": {"max_starts", "reposition_radius_m", "reposition_time_s",
//                    "store_full_resolution"},
//   "camera", "scene":    the learning resolution of stored images (collect-real), and
//                         the emulator's camera and scene (as for `cwp collect`)
//   "emulator": {"ground_W": [x, y, z], "takeoff_height_m", "video_fps", "video_bitrate_kbps",
//                "gop", "noise_sigma", "render_scale" (0.5: render 480x360, enlarge),
//                "auto_land_s", "battery_pct", "mission_pad", "pad_W": [x, y, z], "seed", "faults":
//                {"state_loss", "video_loss", "delay_s", "state_silent", "video_silent",
//                "frozen_frame", "battery_pct", "ignore_commands"}}
#include <Eigen/Core>
#include <filesystem>
#include <optional>
#include <string>

namespace cwp {

struct FlyCommand {
  std::filesystem::path policy, encoder, target, latent, config, out;
  std::optional<double> time_limit_s;
  std::string drone_ip;     ///< overrides tello.link.drone_ip
  bool store_full = false;  ///< also record the decoded 960x720 frames
  bool quiet = false;
};
/// Takeoff, servo with the learned image controller until converged or the
/// time limit, land; everything recorded to OUT/flight.h5 (flight-data format;
/// OUT/flight.h5.journal while flying, OUT/flight.png after).
int RunFlyCommand(const FlyCommand& c);

struct CollectRealCommand {
  std::filesystem::path config, out;
  std::string drone_ip;
  bool quiet = false;
};
/// PBVS flights from the scenario's grid starts with positions from motion
/// capture (or mission pads), recorded like simulated data in OUT/data.h5.
int RunCollectRealCommand(const CollectRealCommand& c);

struct TelloEmulatorCommand {
  std::filesystem::path config, encoder;
  std::string scene;
  std::string ip = "127.0.0.1", client_ip = "127.0.0.1";
  int command_port = 8889, state_port = 8890, video_port = 11111, mocap_port = 0;
  std::optional<Eigen::Vector3d> ground_W;
  double duration_s = 0;  ///< 0: until SIGINT/SIGTERM
  bool quiet = false;
};
/// The Tello emulator on loopback, rendering the configured scene at 960x720.
int RunTelloEmulatorCommand(const TelloEmulatorCommand& c);

struct ReplayCommand {
  std::filesystem::path data, policy, encoder, target, out;
  bool quiet = false;
};
/// Replays a recorded flight's frames through an image controller (the one that
/// flew, or another) offline: per frame the command it gives, beside what was
/// recorded, as OUT/replay.csv, and the largest difference to the recorded
/// controller output.
int RunReplayCommand(const ReplayCommand& c);

struct RecoverFlightCommand {
  std::filesystem::path record;  ///< FLIGHT.h5 whose FLIGHT.h5.journal is left by a crash
  bool quiet = false;
};
/// Writes the flight record FLIGHT.h5 of an interrupted `cwp fly` or
/// `cwp collect-real` from its journal FLIGHT.h5.journal (flight_journal.h):
/// every frame recorded before the process stopped.
int RunRecoverFlightCommand(const RecoverFlightCommand& c);

struct RenderCommand {
  std::filesystem::path config, encoder, out;
  std::string scene;
  Eigen::Vector3d at_W{1.5, 0.0, 1.5};
  bool full = false;  ///< the camera's full resolution instead of the learning one
};
/// Writes the simulated camera's clean frame at `at_W` (facing the painting) as
/// OUT/render.png.
int RunRenderCommand(const RenderCommand& c);

}  // namespace cwp
