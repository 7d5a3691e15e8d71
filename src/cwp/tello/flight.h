#pragma once
// One real flight through the Tello link and the safety layer: connect
// (command, streamon, first frame), takeoff, servo segments with any
// controller, land — with every tick recorded and every safety decision kept.
// `cwp fly` runs one servo segment with the learned image controller;
// `cwp collect-real` runs two segments per start (reposition, then PBVS to r*,
// recorded) in one flight.
//
// Two threads. The watchdog (its own thread from takeoff to the ground, at
// watchdog_rate_hz) owns every decision that keeps the drone safe and is the
// only sender while airborne: each of its ticks reads the newest state, video
// and pose, runs SafetyMonitor::Decide on them and on the controller's latest
// posted output, and sends rc (FLY / HOVER), lands (LAND: `land`, retried and
// watched in the state) or stops the motors (EMERGENCY: repeated until the
// drone confirms). The caller's thread runs the controller: a slow or stuck
// policy only ages its output, which the watchdog turns into a hover after
// safety.stale_output_s and a landing after safety.max_hover_s.
//
// Control tick (control_rate_hz, flight clock = TelloLink::Now):
//  1. newest decoded frame, state and pose (the watchdog's tracking);
//  2. the controller is called when there is a new frame (image controllers),
//     at the first tick of a segment, or every tick when need_video is false;
//     its output, with its time, is posted to the watchdog;
//  3. the recorder gets the tick with the watchdog's latest decision;
//  4. a LAND or EMERGENCY decided by the watchdog ends the segment.
// Frozen camera detection (watchdog): a new frame is fresh video when it
// differs from the last fresh one by at least frozen_frame_mad (mean absolute
// difference on every 4th pixel of every 4th row, gray levels), or when the
// state says the drone is not moving (< 0.1 m/s: a still camera in a still
// scene may repeat its picture). A frame that stays the same while the drone
// moves is not fresh, so a frozen camera ends like lost video (hover, then
// land). (A frozen stream re-encoded by H.264 still differs frame to frame by
// up to ~1.7 gray levels from rate control, so consecutive frames cannot tell.)
// Position for the geofence: motion capture when fresh, else the EDU mission
// pad, else dead reckoning from the state's velocity (from the takeoff point;
// it drifts, so the geofence is approximate without a pose source). With a
// motion-capture source the pose is required: lost or frozen, it hovers, then
// lands (SafetyInputs::pose_time_s).
#include <Eigen/Core>
#include <atomic>
#include <condition_variable>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "cwp/core/image.h"
#include "cwp/tello/pose_source.h"
#include "cwp/tello/safety.h"
#include "cwp/tello/tello_link.h"

namespace cwp {

enum class PositionSource { kNone = 0, kMocap = 1, kMissionPad = 2, kEstimate = 3 };
const char* PositionSourceName(PositionSource s);

struct FlightObservation {
  double t_s = 0;                          ///< flight clock
  std::shared_ptr<const GrayImage> frame;  ///< newest decoded frame (null before the first)
  double frame_t_s = -1e300;               ///< when it was decoded
  long frame_index = 0;
  bool new_frame = false;  ///< a frame not seen by an earlier tick
  std::optional<TimedState> state;
  std::optional<Eigen::Vector3d> position_W;  ///< [m], see PositionSource
  PositionSource position_source = PositionSource::kNone;
  std::optional<Eigen::Quaterniond> q_WB;  ///< from motion capture, when given
};

struct ControllerOutput {
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();  ///< wanted velocity [m/s], W
  double ood_score = std::numeric_limits<double>::quiet_NaN();
  bool converged = false;  ///< the controller's own criterion holds at this tick
  double metric = std::numeric_limits<double>::quiet_NaN();  ///< its distance to the goal (|e|, or
                                                             ///< |p - r*| [m])
  GrayImage image;  ///< what it looked at (learning resolution), for the record
};

/// Returns std::nullopt when it has nothing to act on (no frame, no position).
using FlightController = std::function<std::optional<ControllerOutput>(const FlightObservation&)>;

/// One tick, as recorded.
struct FlightTick {
  FlightObservation obs;
  std::optional<ControllerOutput> output;  ///< the controller's latest output
  double output_t_s = -1e300;
  SafetyDecision decision;
  std::string segment;  ///< label of the servo segment
};
using TickRecorder = std::function<void(const FlightTick&)>;

struct FlightOptions {
  double control_rate_hz = 30.0;
  double first_frame_timeout_s = 10.0;  ///< after streamon
  bool need_video = true;               ///< image controllers; false: no video checks
  double pose_timeout_s = 0.3;          ///< older motion-capture poses are not used
  double converge_hold_s = 2.0;         ///< converged outputs this long in a row end a segment
  double frozen_frame_mad = 2.0;        ///< see "Frozen camera detection" (0 disables)
  SafetyOptions safety;
  RcMapping rc;
  MissionPad pad;
  int connect_attempts = 3;        ///< `command` retries
  double watchdog_rate_hz = 30.0;  ///< the watchdog's ticks (each sends rc while flying)
  int emergency_attempts = 10;     ///< `emergency` sent until confirmed, at most this often
  double emergency_reply_s = 0.2;  ///< wait for each `emergency` reply
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

struct SegmentResult {
  std::string label;
  bool converged = false;
  double time_to_converge_s = -1;  ///< from the segment start; -1 when not converged
  double duration_s = 0;
  std::string end_reason;  ///< "converged", "time limit", "safety: land (battery ...)", ...
  bool stopped = false;    ///< the safety layer ended the flight
  int ticks = 0, fly_ticks = 0, hover_ticks = 0;
};

struct FlightSummary {
  bool connected = false, took_off = false, landed = false, emergency = false;
  std::string end_reason;
  double duration_s = 0;  ///< connect to end
  std::vector<SegmentResult> segments;
  std::vector<SafetyEvent> events;
  TelloLinkStats link;
  int max_abs_rc = 0;  ///< largest |rc| value sent
  long mocap_packets = 0, mocap_errors = 0, mocap_stale = 0;
  DroppedDatagrams mocap_dropped;  ///< poses from senders other than the mocap bridge
  long watchdog_ticks = 0;
  int emergency_sent = 0;  ///< `emergency` datagrams sent
};

class TelloFlight {
 public:
  /// `mocap` may be null; `aborts` (operator aborts, e.g. counted by a SIGINT
  /// handler) may be null. Both must outlive the flight.
  TelloFlight(TelloLink& link, const FlightOptions& options, MocapPoseSource* mocap,
              const std::atomic<int>* aborts);
  /// command (retried), streamon, first frame. Throws cwp::Error naming what
  /// did not answer; nothing is flying then.
  void Connect();
  /// takeoff; throws cwp::Error when the drone refuses (after a land attempt
  /// when the reply timed out: it may be airborne). The geofence centre becomes
  /// the position after takeoff; the watchdog starts.
  void Takeoff();
  /// Servos with `controller` until converged (converge_hold_s), `time_limit_s`
  /// or a safety stop. `geofence_centre_W`, if given, moves the fence.
  SegmentResult Servo(const std::string& label, const FlightController& controller,
                      double time_limit_s, const TickRecorder& recorder = {});
  /// Lands (a second operator abort turns it into `emergency`): the watchdog
  /// lands and this waits for it. Safe to call when not flying (does nothing)
  /// and more than once.
  void Land();
  /// True while airborne and no stop was decided.
  bool can_continue() const;
  FlightSummary summary() const;
  /// The safety events so far (thread-safe copy).
  std::vector<SafetyEvent> events() const;
  /// The position of the last observation (for collect-real's start positions).
  std::optional<Eigen::Vector3d> last_position() const;
  /// The newest frame, state and pose (new_frame: not seen by an earlier call).
  FlightObservation Observe();
  ~TelloFlight();  ///< lands if still flying, stops the watchdog

 private:
  // What the watchdog tracks (under mutex_): video freshness, dead reckoning,
  // the position and the pose's freshness.
  struct Tracking {
    double fresh_video_t = -1e300;
    std::optional<Eigen::Vector3d> position_W;
    PositionSource position_source = PositionSource::kNone;
    std::optional<Eigen::Quaterniond> q_WB;
    double pose_t = -1e300;  // newest fresh motion-capture pose
  };
  void Track(double now);  // under mutex_
  void StartWatchdog();
  void StopWatchdog();
  void WatchdogLoop();
  void WatchdogTick();
  void LandNow();  // watchdog thread (or no watchdog)
  void EmergencyNow(const std::string& why);
  int aborts() const { return aborts_ ? aborts_->load() : 0; }

  TelloLink& link_;
  FlightOptions options_;
  MocapPoseSource* mocap_;
  const std::atomic<int>* aborts_;
  mutable std::mutex mutex_;  // everything below
  std::condition_variable changed_;
  SafetyMonitor safety_;
  FlightSummary summary_;
  bool flying_ = false, stopped_ = false;
  double t_connect_ = 0;
  // The controller's latest output, posted by the control thread.
  std::optional<Eigen::Vector3d> command_W_;
  double command_t_ = -1e300;
  double ood_score_ = std::numeric_limits<double>::quiet_NaN();
  bool in_segment_ = false;
  bool land_requested_ = false;
  bool land_gave_up_ = false;  // 3 land attempts without confirmation
  SafetyDecision decision_;    // the watchdog's latest
  long watchdog_ticks_ = 0;
  // Freshness of the video (a repeated identical frame is not fresh).
  long tracked_frame_index_ = 0;
  std::shared_ptr<const GrayImage> reference_frame_;  // the last fresh frame
  bool video_frozen_ = false;
  // Dead reckoning.
  Eigen::Vector3d estimate_W_ = Eigen::Vector3d::Zero();
  double estimate_t_ = -1;
  double last_state_t_ = -1e300;
  Tracking tracking_;
  long observed_frame_index_ = 0;  // the control thread's last frame
  std::optional<Eigen::Vector3d> last_position_;
  std::atomic<bool> watchdog_stop_{false};
  std::thread watchdog_;
};

}  // namespace cwp
