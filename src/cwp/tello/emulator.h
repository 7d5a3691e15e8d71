#pragma once
// A Tello EDU on loopback: speaks the SDK 2.0 protocol of
// tello_link.h, backed by the simulator's dynamic Tello (Quadrotor::Tello under
// the velocity cascade) and a camera: frames from a RenderFn (the app passes
// the ViSP scene renderer at 960x720), encoded to H.264 by libx264 and split
// into 1460-byte datagrams like the drone's; state at 10 Hz; optional motion
// capture poses in the format of pose_source.h. It honours command, streamon,
// streamoff, takeoff, land, emergency, rc and a few queries, and lands by
// itself after 15 s without a command or below 10% battery, as the drone does.
// Replies follow the SDK 2.0 document: "ok" / "error ..." to control and set
// commands, a value to the read commands (speed?, battery?, time?, wifi?,
// sdk?, sn?), and nothing at all to rc, well formed or not.
//
// Faults can be switched at any time (SetFaults): datagram loss and delay on
// the state and video ports, silence on either, a frozen frame, a battery
// level, and a drone that stops replying to commands.
//
// The drone's body: rc (a, b, c) is read as a velocity through the same
// RcMapping the link uses (a stick-to-velocity model; the real Tello's stick
// law is not published), tracked by the quadrotor's velocity loop. Takeoff
// climbs from where the drone stands (ground_W before the first flight) by
// takeoff_height_m and replies "ok" there; land descends at 0.5 m/s to the
// floor height ground_W.z and replies "ok" on the ground.
#include <Eigen/Core>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "cwp/sim/vehicle.h"
#include "cwp/tello/h264.h"
#include "cwp/tello/tello_protocol.h"
#include "cwp/tello/udp.h"

namespace cwp {

struct TelloEmulatorFaults {
  double state_loss = 0;      ///< probability of dropping a state datagram
  double video_loss = 0;      ///< probability of dropping a video datagram
  double delay_s = 0;         ///< added to every state and video datagram
  bool state_silent = false;  ///< no state at all
  bool video_silent = false;  ///< no video at all
  bool frozen_frame = false;  ///< the camera repeats its last frame
  double battery_pct = std::numeric_limits<double>::quiet_NaN();  ///< forces the battery level
  bool ignore_commands = false;    ///< no replies, commands not executed
  double reply_delay_s = 0;        ///< every reply is sent this late
  bool duplicate_replies = false;  ///< every reply is sent twice, 10 ms apart
  int drop_emergencies = 0;  ///< the next N `emergency` datagrams are lost (not executed, no reply)
  bool mocap_silent = false;  ///< no motion-capture poses
  bool mocap_frozen = false;  ///< the motion-capture stream repeats its last packet
  void Validate() const;
};

struct TelloEmulatorOptions {
  std::string ip = "127.0.0.1";         ///< the emulator's address (commands arrive here)
  int command_port = 8889;              ///< 0: any free port (see command_port())
  std::string client_ip = "127.0.0.1";  ///< where state and video go
  int state_port = 8890;
  int video_port = 11111;
  double state_rate_hz = 10.0;
  H264EncoderOptions video;  ///< 960x720, 30 fps, a keyframe every 30 frames
  int max_datagram = 1460;
  Eigen::Vector3d ground_W{1.9, 0.3, 0.7};  ///< where the drone sits before takeoff [m], W
  double takeoff_height_m = 0.8;
  RcMapping rc;  ///< rc -> velocity (and the heading held)
  QuadrotorParams params = QuadrotorParams::Tello();
  QuadrotorOptions quadrotor;  ///< yaw is set to rc.heading_rad
  double auto_land_s = 15.0;
  double battery_pct = 87.0;
  double battery_drain_pct_per_min = 7.0;  ///< ~13 min of flight from full
  bool mission_pad = true;                 ///< EDU: report pad 1 when over it
  Eigen::Vector3d pad_W{1.5, 0.0, 0.0};    ///< mission pad origin [m], axes those of W
  std::string mocap_ip = "127.0.0.1";
  int mocap_port = 0;  ///< 0: no motion-capture stream
  double mocap_rate_hz = 50.0;
  std::uint64_t seed = 1;  ///< datagram loss
  TelloEmulatorFaults faults;
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

/// What the emulated drone is doing.
enum class EmulatorPhase { kLanded, kTakingOff, kFlying, kLanding, kStopped };
const char* EmulatorPhaseName(EmulatorPhase p);

struct EmulatorSnapshot {
  double t_s = 0;  ///< emulator clock
  EmulatorPhase phase = EmulatorPhase::kLanded;
  VehicleState vehicle;  ///< true state (W)
  double battery_pct = 0;
  long frames_sent = 0;
  long state_sent = 0;
  int takeoffs = 0, landings = 0, emergencies = 0;
  std::string last_landing_reason;  ///< "land command", "auto-land: ...", "battery ..."
};

struct EmulatorCommand {
  double t_s = 0;
  std::string text;
  TelloCommand parsed;
};

class TelloEmulator {
 public:
  /// `render` gives the camera frame (video.width x video.height) of a state;
  /// empty: a mid-gray frame. Binds the command socket; throws cwp::Error when
  /// it cannot. Threads start with Start().
  TelloEmulator(const TelloEmulatorOptions& options, RenderFn render);
  ~TelloEmulator();
  TelloEmulator(const TelloEmulator&) = delete;
  TelloEmulator& operator=(const TelloEmulator&) = delete;
  void Start();
  void Stop();
  void SetFaults(const TelloEmulatorFaults& faults);
  EmulatorSnapshot Snapshot() const;
  std::vector<EmulatorCommand> Commands() const;  ///< every datagram received on the command port
  double Now() const;
  /// The bound command port (options' port, or the one picked for 0).
  int command_port() const { return command_socket_->local_port(); }
  /// The port state, video and motion capture are sent from.
  int out_port() const { return out_socket_->local_port(); }
  /// Where state and video go (before Start(): for clients on ports picked at run time).
  /// `mocap_port` > 0 also (re)directs the motion-capture stream.
  void SetClientPorts(int state_port, int video_port, int mocap_port = 0);

 private:
  void CommandLoop();
  void PhysicsLoop();
  void VideoLoop();
  void Reply(const UdpEndpoint& to, const std::string& text);
  void SendDueReplies();
  TelloState StateNow() const;  // under mutex_

  TelloEmulatorOptions options_;
  RenderFn render_;
  std::unique_ptr<UdpSocket> command_socket_, out_socket_;
  std::chrono::steady_clock::time_point start_;
  mutable std::mutex mutex_;
  Quadrotor quad_;
  EmulatorPhase phase_ = EmulatorPhase::kLanded;
  Eigen::Vector3d rc_velocity_W_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d takeoff_from_W_ = Eigen::Vector3d::Zero();
  bool sdk_ = false, stream_ = false;
  double last_command_s_ = 0, flight_time_s_ = 0, battery_pct_ = 0;
  std::optional<UdpEndpoint> pending_reply_;  // takeoff/land reply when done
  int speed_cm_s_ = 100;                      // `speed x`
  struct DelayedReply {
    double due_s;
    UdpEndpoint to;
    std::string text;
  };
  std::mutex reply_mutex_;  // the queue below (Reply is called with and without mutex_)
  std::deque<DelayedReply> replies_;
  double reply_delay_s_ = 0;
  bool duplicate_replies_ = false;
  double phase_start_s_ = 0;
  TelloEmulatorFaults faults_;
  EmulatorSnapshot counters_;
  std::vector<EmulatorCommand> commands_;
  std::mt19937_64 rng_;
  std::atomic<bool> stop_{false};
  std::thread command_thread_, physics_thread_, video_thread_;
};

}  // namespace cwp
