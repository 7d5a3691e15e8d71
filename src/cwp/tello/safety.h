#pragma once
// The safety layer between every controller and the Tello link.
// Pure logic, no I/O: at each control tick the flight loop hands it what it
// knows (the controller's latest output and its age, the ages of the newest
// state packet and video frame, the battery, the position when a pose source
// or estimate exists, operator aborts) and sends exactly what it decides.
//
// Rules, first match wins (times in seconds of the flight clock):
//  1. aborts >= 2: EMERGENCY (motors off); aborts == 1: LAND.
//  2. a decision to land or to stop the motors is latched: it is never undone.
//  3. battery known and below min_battery_pct: LAND.
//  4. state, video or (when the flight has a pose source) pose older than
//     lost_land_s: LAND; older than lost_hover_s: HOVER. A frozen stream
//     counts as lost (its age is that of its last fresh datum).
//  5. position known and outside the geofence box by more than
//     geofence_margin_m: LAND.
//  6. no controller output, or one older than stale_output_s: HOVER (watchdog).
//  7. non-finite output, or |v| > max_output_m_s: HOVER (bad output).
//  8. out-of-distribution score above ood_threshold: HOVER.
//  9. otherwise FLY: the command's speed is clipped to max_speed_m_s, and, when
//     the position is outside the geofence box (within the margin), every
//     component that points further out is removed.
// Between servo segments rules 1-5 hold and the drone hovers otherwise (no
// controller is running; this hover is not timed).
// Any HOVER that lasts longer than max_hover_s turns into LAND. HOVER sends
// `rc 0 0 0 0`. rc values never exceed the mapping of max_speed_m_s.
// Every change of (action, reason) is an event, kept in order.
#include <Eigen/Core>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "cwp/tello/tello_protocol.h"

namespace cwp {

struct SafetyOptions {
  /// Half sizes of the geofence box (x, y, z) [m] around its centre (the hover
  /// point after takeoff, unless the flight sets another one).
  Eigen::Vector3d geofence_half_size_m{1.0, 1.5, 0.8};
  double geofence_margin_m = 0.3;  ///< beyond the box by more: land
  double max_speed_m_s = 0.5;      ///< speed limit of every command sent
  double max_output_m_s = 3.0;     ///< a controller output faster than this is broken
  double stale_output_s = 0.3;     ///< watchdog on the controller's output
  double lost_hover_s = 0.5;       ///< state or video older: hover
  double lost_land_s = 2.0;        ///< state or video older: land
  double min_battery_pct = 20.0;
  double ood_threshold =
      1.5;  ///< ood score above: hover (NaN scores are ignored; 1 = edge of the data)
  double max_hover_s = 5.0;  ///< a hover longer than this: land
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

enum class SafetyAction { kFly = 0, kHover = 1, kLand = 2, kEmergency = 3 };
const char* SafetyActionName(SafetyAction a);

struct SafetyInputs {
  double t_s = 0;                            ///< now
  std::optional<Eigen::Vector3d> command_W;  ///< controller's latest output [m/s], W
  double command_time_s = -1e300;            ///< when it was produced
  double ood_score = std::numeric_limits<double>::quiet_NaN();
  double state_time_s = -1e300;  ///< newest state packet
  double video_time_s = -1e300;  ///< newest decoded frame
  double battery_pct = std::numeric_limits<double>::quiet_NaN();
  std::optional<Eigen::Vector3d> position_W;  ///< [m], when known
  /// Newest fresh pose of the flight's pose source (motion capture);
  /// std::nullopt when the flight has none (then not checked).
  std::optional<double> pose_time_s;
  bool between_segments = false;  ///< no controller is running
  int aborts = 0;                 ///< operator aborts so far
};

struct SafetyDecision {
  SafetyAction action = SafetyAction::kHover;
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();  ///< velocity sent [m/s] (zero unless kFly)
  RcCommand rc;                                   ///< what is sent for kFly / kHover
  std::string reason;                             ///< why (e.g. "video lost for 0.62 s")
};

struct SafetyEvent {
  double t_s = 0;
  SafetyAction action = SafetyAction::kHover;
  std::string reason;
};

class SafetyMonitor {
 public:
  /// `mapping.rc_limit` is lowered to what max_speed_m_s needs.
  SafetyMonitor(const SafetyOptions& options, const RcMapping& mapping,
                const Eigen::Vector3d& geofence_centre_W);
  SafetyDecision Decide(const SafetyInputs& in);
  const std::vector<SafetyEvent>& events() const { return events_; }
  const RcMapping& mapping() const { return mapping_; }
  const Eigen::Vector3d& geofence_centre_W() const { return centre_; }
  void set_geofence_centre_W(const Eigen::Vector3d& c) { centre_ = c; }
  const SafetyOptions& options() const { return options_; }

 private:
  SafetyDecision Make(double t, SafetyAction a, std::string reason, const Eigen::Vector3d& v);
  SafetyOptions options_;
  RcMapping mapping_;
  Eigen::Vector3d centre_;
  std::optional<SafetyAction> latched_;
  std::string latched_reason_;
  double hover_since_s_ = -1;
  std::vector<SafetyEvent> events_;
};

}  // namespace cwp
