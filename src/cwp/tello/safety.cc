#include "cwp/tello/safety.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "cwp/core/error.h"

namespace cwp {
namespace {
std::string Fmt(const char* f, double a, double b = 0) {
  char buf[160];
  std::snprintf(buf, sizeof buf, f, a, b);
  return buf;
}
}  // namespace

const char* SafetyActionName(SafetyAction a) {
  switch (a) {
    case SafetyAction::kFly:
      return "fly";
    case SafetyAction::kHover:
      return "hover";
    case SafetyAction::kLand:
      return "land";
    case SafetyAction::kEmergency:
      return "emergency";
  }
  return "?";
}

void SafetyOptions::Validate() const {
  CWP_THROW_IF(!(geofence_half_size_m.minCoeff() > 0) || !geofence_half_size_m.allFinite(),
               "safety.geofence_half_size_m must be > 0 on every axis");
  CWP_THROW_IF(!(geofence_margin_m >= 0), "safety.geofence_margin_m must be >= 0, got ",
               geofence_margin_m);
  CWP_THROW_IF(!(max_speed_m_s > 0 && max_speed_m_s <= 5),
               "safety.max_speed_m_s must be in (0, 5], got ", max_speed_m_s);
  CWP_THROW_IF(!(max_output_m_s >= max_speed_m_s),
               "safety.max_output_m_s must be >= max_speed_m_s, got ", max_output_m_s);
  CWP_THROW_IF(!(stale_output_s > 0), "safety.stale_output_s must be > 0, got ", stale_output_s);
  CWP_THROW_IF(!(lost_hover_s > 0), "safety.lost_hover_s must be > 0, got ", lost_hover_s);
  CWP_THROW_IF(!(lost_land_s > lost_hover_s), "safety.lost_land_s must be > lost_hover_s, got ",
               lost_land_s);
  CWP_THROW_IF(!(min_battery_pct >= 0 && min_battery_pct < 100),
               "safety.min_battery_pct must be in [0, 100), got ", min_battery_pct);
  CWP_THROW_IF(!(ood_threshold > 0), "safety.ood_threshold must be > 0, got ", ood_threshold);
  CWP_THROW_IF(!(max_hover_s > 0), "safety.max_hover_s must be > 0, got ", max_hover_s);
}

SafetyMonitor::SafetyMonitor(const SafetyOptions& options, const RcMapping& mapping,
                             const Eigen::Vector3d& geofence_centre_W)
    : options_(options), mapping_(mapping), centre_(geofence_centre_W) {
  options_.Validate();
  mapping_.Validate();
  CWP_THROW_IF(!centre_.allFinite(), "geofence centre is not finite");
  const double per = std::max(mapping_.rc_per_m_s_xy, mapping_.rc_per_m_s_z);
  mapping_.rc_limit =
      std::min(mapping_.rc_limit, static_cast<int>(std::ceil(options_.max_speed_m_s * per)));
}

SafetyDecision SafetyMonitor::Make(double t, SafetyAction a, std::string reason,
                                   const Eigen::Vector3d& v) {
  SafetyDecision d;
  d.action = a;
  d.reason = std::move(reason);
  if (a == SafetyAction::kFly) {
    d.v_W = v;
    d.rc = mapping_.ToRc(v);
  }
  if (a == SafetyAction::kHover) {
    if (hover_since_s_ < 0) hover_since_s_ = t;
    if (t - hover_since_s_ > options_.max_hover_s) {
      d.action = SafetyAction::kLand;
      d.reason = "hovering for " + Fmt("%.1f s", t - hover_since_s_) + " (" + d.reason + ")";
    }
  } else {
    hover_since_s_ = -1;
  }
  if (d.action == SafetyAction::kLand || d.action == SafetyAction::kEmergency) {
    latched_ = d.action;
    latched_reason_ = d.reason;
    d.rc = RcCommand{};
    d.v_W.setZero();
  }
  if (events_.empty() || events_.back().action != d.action || events_.back().reason != d.reason)
    events_.push_back({t, d.action, d.reason});
  return d;
}

// Long: the safety policy as one ordered list of rules, most severe first; the
// first that applies decides, so their precedence is read top to bottom here.
SafetyDecision SafetyMonitor::Decide(const SafetyInputs& in) {
  const double t = in.t_s;
  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
  if (in.aborts >= 2) return Make(t, SafetyAction::kEmergency, "second operator abort", zero);
  if (latched_ == SafetyAction::kEmergency)
    return Make(t, SafetyAction::kEmergency, latched_reason_, zero);
  if (in.aborts == 1 && latched_ != SafetyAction::kLand)
    return Make(t, SafetyAction::kLand, "operator abort", zero);
  if (latched_) return Make(t, *latched_, latched_reason_, zero);
  if (std::isfinite(in.battery_pct) && in.battery_pct < options_.min_battery_pct)
    return Make(t, SafetyAction::kLand,
                Fmt("battery %.0f%% below %.0f%%", in.battery_pct, options_.min_battery_pct), zero);
  const double state_age = t - in.state_time_s, video_age = t - in.video_time_s;
  auto age_text = [](double a) {
    return a > 1e6 ? std::string("never received") : Fmt("lost for %.2f s", a);
  };
  if (state_age > options_.lost_land_s)
    return Make(t, SafetyAction::kLand, "state " + age_text(state_age), zero);
  if (video_age > options_.lost_land_s)
    return Make(t, SafetyAction::kLand, "video " + age_text(video_age), zero);
  if (state_age > options_.lost_hover_s)
    return Make(t, SafetyAction::kHover, "state " + age_text(state_age), zero);
  if (video_age > options_.lost_hover_s)
    return Make(t, SafetyAction::kHover, "video " + age_text(video_age), zero);
  if (in.pose_time_s) {
    const double pose_age = t - *in.pose_time_s;
    if (pose_age > options_.lost_land_s)
      return Make(t, SafetyAction::kLand, "pose " + age_text(pose_age), zero);
    if (pose_age > options_.lost_hover_s)
      return Make(t, SafetyAction::kHover, "pose " + age_text(pose_age), zero);
  }
  Eigen::Vector3d outside = Eigen::Vector3d::Zero();  // signed excess beyond the box, per axis
  if (in.position_W) {
    const Eigen::Vector3d d = *in.position_W - centre_;
    for (int k = 0; k < 3; ++k) {
      const double h = options_.geofence_half_size_m[k];
      outside[k] = d[k] > h ? d[k] - h : (d[k] < -h ? d[k] + h : 0.0);
    }
    if (outside.cwiseAbs().maxCoeff() > options_.geofence_margin_m)
      return Make(t, SafetyAction::kLand,
                  Fmt("geofence: %.2f m outside the box (margin %.2f m)",
                      outside.cwiseAbs().maxCoeff(), options_.geofence_margin_m),
                  zero);
  }
  if (in.between_segments) {
    hover_since_s_ = -1;  // not timed: Make() would start the hover clock
    SafetyDecision d;
    d.action = SafetyAction::kHover;
    d.reason = "between segments";
    if (events_.empty() || events_.back().action != d.action || events_.back().reason != d.reason)
      events_.push_back({t, d.action, d.reason});
    return d;
  }
  if (!in.command_W)
    return Make(t, SafetyAction::kHover, "watchdog: no controller output yet", zero);
  if (t - in.command_time_s > options_.stale_output_s)
    return Make(t, SafetyAction::kHover,
                Fmt("watchdog: controller output %.2f s old", t - in.command_time_s), zero);
  const Eigen::Vector3d& v = *in.command_W;
  if (!v.allFinite()) return Make(t, SafetyAction::kHover, "bad output: not finite", zero);
  if (v.norm() > options_.max_output_m_s)
    return Make(t, SafetyAction::kHover,
                Fmt("bad output: %.2f m/s above %.2f m/s", v.norm(), options_.max_output_m_s),
                zero);
  if (std::isfinite(in.ood_score) && in.ood_score > options_.ood_threshold)
    return Make(t, SafetyAction::kHover,
                Fmt("image out of distribution: score %.2f above %.2f", in.ood_score,
                    options_.ood_threshold),
                zero);
  Eigen::Vector3d cmd = v;
  std::string reason = "ok";
  if (cmd.norm() > options_.max_speed_m_s) {
    cmd *= options_.max_speed_m_s / cmd.norm();
    reason = "speed limited";
  }
  for (int k = 0; k < 3; ++k)
    if (outside[k] * cmd[k] > 0) {
      cmd[k] = 0;
      reason = "geofence: outward command removed";
    }
  return Make(t, SafetyAction::kFly, reason, cmd);
}

}  // namespace cwp
