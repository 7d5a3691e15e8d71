#pragma once
// One real flight through the Tello link and the safety layer (issue 6, part 3):
// connect (command, streamon, first frame), takeoff, servo segments with any
// controller, land — with every tick recorded and every safety decision kept.
// `cwp fly` runs one servo segment with the learned image controller;
// `cwp collect-real` runs two segments per start (reposition, then PBVS to r*,
// recorded) in one flight.
//
// Control tick (control_rate_hz, flight clock = TelloLink::Now):
//  1. newest decoded frame, state and pose. Frozen camera detection: a new
//     frame is fresh video when it differs from the last fresh one by at least
//     frozen_frame_mad (mean absolute difference on every 4th pixel of every 4th
//     row, gray levels), or when the state says the drone is not moving
//     (< 0.1 m/s: a still camera in a still scene may repeat its picture).
//     A frame that stays the same while the drone moves is not fresh, so a
//     frozen camera ends like lost video (hover, then land); once the video was
//     stale for lost_hover_s it stays stale until the picture changes. (A
//     frozen stream re-encoded by H.264 still differs frame to frame by up to
//     ~1.7 gray levels from rate control, so consecutive frames cannot tell.);
//  2. the controller is called when there is a new frame (image controllers),
//     at the first tick of a segment, or every tick when need_video is false;
//     its output carries its time;
//  3. SafetyMonitor::Decide; FLY/HOVER send rc, LAND ends the segment and the
//     flight lands, EMERGENCY sends `emergency` at once;
//  4. the recorder gets the tick.
// Position for the geofence: motion capture when fresh, else the EDU mission
// pad, else dead reckoning from the state's velocity (from the takeoff point;
// it drifts, so the geofence is approximate without a pose source).
#include <atomic>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cwp/core/image.h"
#include "cwp/tello/pose_source.h"
#include "cwp/tello/safety.h"
#include "cwp/tello/tello_link.h"

namespace cwp {

enum class PositionSource { kNone = 0, kMocap = 1, kMissionPad = 2, kEstimate = 3 };
const char* PositionSourceName(PositionSource s);

struct FlightObservation {
  double t_s = 0;                               ///< flight clock
  std::shared_ptr<const GrayImage> frame;       ///< newest decoded frame (null before the first)
  double frame_t_s = -1e300;                    ///< when it was decoded
  long frame_index = 0;
  bool new_frame = false;                       ///< a frame not seen by an earlier tick
  std::optional<TimedState> state;
  std::optional<Eigen::Vector3d> position_W;    ///< [m], see PositionSource
  PositionSource position_source = PositionSource::kNone;
  std::optional<Eigen::Quaterniond> q_WB;       ///< from motion capture, when given
};

struct ControllerOutput {
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();  ///< wanted velocity [m/s], W
  double ood_score = std::numeric_limits<double>::quiet_NaN();
  bool converged = false;   ///< the controller's own criterion holds at this tick
  double metric = std::numeric_limits<double>::quiet_NaN();  ///< its distance to the goal (|e|, or |p - r*| [m])
  GrayImage image;          ///< what it looked at (learning resolution), for the record
};

/// Returns std::nullopt when it has nothing to act on (no frame, no position).
using FlightController = std::function<std::optional<ControllerOutput>(const FlightObservation&)>;

/// One tick, as recorded.
struct FlightTick {
  FlightObservation obs;
  std::optional<ControllerOutput> output;       ///< the controller's latest output
  double output_t_s = -1e300;
  SafetyDecision decision;
  std::string segment;                          ///< label of the servo segment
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
  int connect_attempts = 3;             ///< `command` retries
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

struct SegmentResult {
  std::string label;
  bool converged = false;
  double time_to_converge_s = -1;       ///< from the segment start; -1 when not converged
  double duration_s = 0;
  std::string end_reason;               ///< "converged", "time limit", "safety: land (battery ...)", ...
  bool stopped = false;                 ///< the safety layer ended the flight
  int ticks = 0, fly_ticks = 0, hover_ticks = 0;
};

struct FlightSummary {
  bool connected = false, took_off = false, landed = false, emergency = false;
  std::string end_reason;
  double duration_s = 0;                ///< connect to end
  std::vector<SegmentResult> segments;
  std::vector<SafetyEvent> events;
  TelloLinkStats link;
  int max_abs_rc = 0;                   ///< largest |rc| value sent
  long mocap_packets = 0, mocap_errors = 0;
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
  /// the position after takeoff.
  void Takeoff();
  /// Servos with `controller` until converged (converge_hold_s), `time_limit_s`
  /// or a safety stop. `geofence_centre_W`, if given, moves the fence.
  SegmentResult Servo(const std::string& label, const FlightController& controller, double time_limit_s,
                      const TickRecorder& recorder = {});
  /// Lands (a second operator abort turns it into `emergency`). Safe to call
  /// when not flying (does nothing) and more than once.
  void Land();
  /// True while airborne and no stop was decided.
  bool can_continue() const { return flying_ && !stopped_; }
  FlightSummary summary() const;
  SafetyMonitor& safety() { return safety_; }
  /// The position used at the last tick (for collect-real's start positions).
  std::optional<Eigen::Vector3d> last_position() const { return last_position_; }
  FlightObservation Observe();

 private:
  void Emergency(const std::string& why);
  int aborts() const { return aborts_ ? aborts_->load() : 0; }

  TelloLink& link_;
  FlightOptions options_;
  MocapPoseSource* mocap_;
  const std::atomic<int>* aborts_;
  SafetyMonitor safety_;
  FlightSummary summary_;
  bool flying_ = false, stopped_ = false;
  double t_connect_ = 0;
  // Freshness of the video (a repeated identical frame is not fresh).
  long last_frame_index_ = 0;
  std::shared_ptr<const GrayImage> reference_frame_;  // the last fresh frame
  bool video_frozen_ = false;
  double fresh_video_t_ = -1e300;
  // Dead reckoning.
  Eigen::Vector3d estimate_W_ = Eigen::Vector3d::Zero();
  double estimate_t_ = -1;
  double last_state_t_ = -1e300;
  std::optional<Eigen::Vector3d> last_position_;
};

}  // namespace cwp
