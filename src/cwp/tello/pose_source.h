#pragma once
// Where the drone is, for PBVS data collection and the geofence.
//
// Motion capture over UDP, in a simple text format any mocap bridge can emit
// (one datagram per pose, ASCII, fields separated by single spaces):
//
//   cwp-pose 1 <t_s> <x_m> <y_m> <z_m> [<qw> <qx> <qy> <qz>]\n
//
//  - "cwp-pose 1": format name and version;
//  - t_s: the sender's timestamp [s] (any epoch; only differences are used);
//  - x, y, z: position of the drone's body origin in the world frame W [m]
//    (z up; W is the frame of the scenario: the painting on the wall x = 0,
//    facing +x; a bridge converts from its own frame);
//  - optional unit quaternion (w, x, y, z) of the body (FLU) in W.
// Anything else is rejected (counted; never a crash).
//
// Mission-pad fallback (Tello EDU): the state's `mid`, `x`, `y`, `z` give the
// drone relative to a detected pad [cm]; with the pad's origin in W (axes those
// of W rotated by pad_yaw_rad), that is a position in W.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include "cwp/tello/tello_protocol.h"
#include "cwp/tello/udp.h"

namespace cwp {

struct PoseSample {
  double sender_t_s = 0;
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  std::optional<Eigen::Quaterniond> q_WB;
};

/// Parses one pose datagram; std::nullopt with *error set when malformed. Total.
std::optional<PoseSample> ParsePosePacket(std::string_view text, std::string* error);
/// The datagram for a pose (what the emulator's mocap stream sends).
std::string FormatPosePacket(double t_s, const Eigen::Vector3d& p_W,
                             const Eigen::Quaterniond& q_WB);

struct TimedPose {
  double t_s = 0;  ///< receiver clock (the `clock` given to the source) at arrival
  PoseSample pose;
};

/// Receives motion-capture poses on ip:port in a thread, only from `sender`
/// (the mocap bridge; others are dropped and counted). A pose whose sender
/// time stamp does not advance (a frozen or replayed stream) is counted as
/// stale and does not refresh latest(): its age keeps growing, so a frozen
/// stream ends like a lost one.
class MocapPoseSource {
 public:
  /// `clock` gives the time stamps of received poses (the flight clock).
  MocapPoseSource(const std::string& ip, int port, const SenderFilter& sender,
                  std::function<double()> clock);
  ~MocapPoseSource();
  MocapPoseSource(const MocapPoseSource&) = delete;
  MocapPoseSource& operator=(const MocapPoseSource&) = delete;
  std::optional<TimedPose> latest() const;
  int port() const { return socket_->local_port(); }  ///< bound port (for port 0)
  long packets() const { return packets_; }
  long errors() const { return errors_; }
  long stale() const { return stale_; }
  DroppedDatagrams dropped() const;
  std::string last_error() const;

 private:
  std::unique_ptr<UdpSocket> socket_;
  std::function<double()> clock_;
  mutable std::mutex mutex_;
  std::optional<TimedPose> latest_;
  std::string last_error_;
  DroppedDatagrams dropped_;
  SenderFilter sender_;
  std::atomic<long> packets_{0}, errors_{0}, stale_{0};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

struct MissionPad {
  /// [m]; the default puts the pad on the floor below r* of the scenario's
  /// presets (1.5 m in front of the painting), as the emulator does.
  Eigen::Vector3d origin_W{1.5, 0.0, 0.0};
  double yaw_rad = 0;  ///< rotation of the pad's axes about z_W
};
/// The drone's position in W from a state with a detected pad (mid >= 1);
/// std::nullopt when no pad is detected or detection is off.
std::optional<Eigen::Vector3d> MissionPadPosition(const TelloState& s, const MissionPad& pad);

}  // namespace cwp
