#include "cwp/tello/flight.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "cwp/core/error.h"

namespace cwp {
namespace {

// Mean absolute difference on every 4th pixel of every 4th row [gray levels];
// infinity for frames of different sizes.
double SubsampledMad(const GrayImage& a, const GrayImage& b) {
  if (a.width != b.width || a.height != b.height || a.pixels.empty()) return 1e9;
  double s = 0;
  long n = 0;
  for (int v = 0; v < a.height; v += 4)
    for (int u = 0; u < a.width; u += 4, ++n) s += std::abs(int(a.at(u, v)) - int(b.at(u, v)));
  return s / std::max(1L, n);
}

std::string Fmt(const char* f, double a) {
  char b[128];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

}  // namespace

const char* PositionSourceName(PositionSource s) {
  switch (s) {
    case PositionSource::kNone: return "none";
    case PositionSource::kMocap: return "mocap";
    case PositionSource::kMissionPad: return "mission pad";
    case PositionSource::kEstimate: return "estimate";
  }
  return "?";
}

void FlightOptions::Validate() const {
  CWP_THROW_IF(!(control_rate_hz > 0 && control_rate_hz <= 100), "flight.control_rate_hz must be in (0, 100], got ",
               control_rate_hz);
  CWP_THROW_IF(!(first_frame_timeout_s > 0), "flight.first_frame_timeout_s must be > 0");
  CWP_THROW_IF(!(pose_timeout_s > 0), "flight.pose_timeout_s must be > 0");
  CWP_THROW_IF(!(converge_hold_s >= 0), "flight.converge_hold_s must be >= 0");
  CWP_THROW_IF(!(frozen_frame_mad >= 0), "flight.frozen_frame_mad must be >= 0");
  CWP_THROW_IF(connect_attempts < 1, "flight.connect_attempts must be >= 1");
  safety.Validate();
  rc.Validate();
}

TelloFlight::TelloFlight(TelloLink& link, const FlightOptions& options, MocapPoseSource* mocap,
                         const std::atomic<int>* aborts)
    : link_(link), options_(options), mocap_(mocap), aborts_(aborts),
      safety_(options.safety, options.rc, Eigen::Vector3d::Zero()) {
  options_.Validate();
}

void TelloFlight::Connect() {
  t_connect_ = link_.Now();
  CommandResult r;
  for (int k = 0; k < options_.connect_attempts && !r.ok; ++k) {
    CWP_THROW_IF(aborts() > 0, "aborted by the operator before connecting");
    r = link_.Send("command");
  }
  CWP_THROW_IF(!r.ok, "the drone at ", link_.options().drone_ip, ":", link_.options().drone_command_port,
               " did not accept 'command' (", r.error, "); is this computer on the Tello's Wi-Fi?");
  if (options_.need_video) {
    const CommandResult s = link_.Send("streamon");
    CWP_THROW_IF(!s.ok, "the drone did not accept 'streamon' (", s.error, ")");
    const double t0 = link_.Now();
    while (!link_.frame()) {
      CWP_THROW_IF(aborts() > 0, "aborted by the operator before takeoff");
      CWP_THROW_IF(link_.Now() - t0 > options_.first_frame_timeout_s, "no video frame decoded within ",
                   options_.first_frame_timeout_s, " s of 'streamon' (", link_.stats().video_datagrams,
                   " video datagrams received on port ", link_.options().video_port, ")");
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  summary_.connected = true;
}

FlightObservation TelloFlight::Observe() {
  FlightObservation o;
  o.t_s = link_.Now();
  o.state = link_.state();
  if (auto f = link_.frame()) {
    o.frame = f->image;
    o.frame_index = f->index;
    o.frame_t_s = f->t_s;
    if (f->index != last_frame_index_) {
      const bool moving = o.state && o.t_s - o.state->t_s < options_.safety.lost_hover_s &&
                          StateVelocityW(o.state->state, options_.rc.heading_rad).norm() >= 0.1;
      if (!reference_frame_ || options_.frozen_frame_mad <= 0 ||
          SubsampledMad(*f->image, *reference_frame_) >= options_.frozen_frame_mad) {
        reference_frame_ = f->image;
        fresh_video_t_ = f->t_s;
        video_frozen_ = false;
      } else if (!moving && !video_frozen_) {
        fresh_video_t_ = f->t_s;
      }
      o.new_frame = true;
      last_frame_index_ = f->index;
    }
  }
  if (o.t_s - fresh_video_t_ > options_.safety.lost_hover_s && reference_frame_) video_frozen_ = true;
  // Dead reckoning on every new state packet.
  if (o.state && o.state->t_s != last_state_t_) {
    const Eigen::Vector3d v = StateVelocityW(o.state->state, options_.rc.heading_rad);
    if (estimate_t_ >= 0) estimate_W_ += v * std::min(0.5, o.state->t_s - estimate_t_);
    estimate_t_ = o.state->t_s;
    last_state_t_ = o.state->t_s;
  }
  if (mocap_) {
    if (auto p = mocap_->latest(); p && o.t_s - p->t_s <= options_.pose_timeout_s) {
      o.position_W = p->pose.p_W;
      o.q_WB = p->pose.q_WB;
      o.position_source = PositionSource::kMocap;
    }
  }
  if (!o.position_W && o.state && o.t_s - o.state->t_s <= options_.safety.lost_hover_s) {
    if (auto p = MissionPadPosition(o.state->state, options_.pad)) {
      o.position_W = *p;
      o.position_source = PositionSource::kMissionPad;
    }
  }
  if (!o.position_W && estimate_t_ >= 0) {
    o.position_W = estimate_W_;
    o.position_source = PositionSource::kEstimate;
  }
  // A pose source resets the estimate, so switching to it later is continuous.
  if (o.position_W && o.position_source != PositionSource::kEstimate) estimate_W_ = *o.position_W;
  if (o.position_W) last_position_ = o.position_W;
  return o;
}

void TelloFlight::Emergency(const std::string& why) {
  link_.SendImmediately("emergency");
  flying_ = false;
  stopped_ = true;
  summary_.emergency = true;
  summary_.end_reason = "emergency: " + why;
}

void TelloFlight::Takeoff() {
  CWP_THROW_IF(!summary_.connected, "takeoff before Connect()");
  CWP_THROW_IF(aborts() > 0, "aborted by the operator before takeoff");
  if (auto s = link_.state()) {
    const double bat = s->state.battery_pct;
    CWP_THROW_IF(bat < options_.safety.min_battery_pct, "battery at ", bat, "% is below safety.min_battery_pct ",
                 options_.safety.min_battery_pct, "%: not taking off");
  }
  const CommandResult r = link_.Send("takeoff", -1, [this] { return aborts() > 0; });
  if (!r.ok) {
    if (r.error.rfind("timeout", 0) == 0 || r.error == "cancelled") {
      flying_ = true;  // it may be in the air: land it
      Land();
      const std::string after = summary_.emergency ? "motors stopped" : (summary_.landed ? "landed" : "landing not confirmed");
      if (r.error == "cancelled") throw Error("aborted by the operator during takeoff; " + after);
      throw Error("takeoff failed: " + r.error + "; " + after);
    }
    throw Error("takeoff failed: " + r.error);
  }
  flying_ = true;
  summary_.took_off = true;
  Observe();
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  const FlightObservation o = Observe();
  if (o.position_W) safety_.set_geofence_centre_W(*o.position_W);
}

SegmentResult TelloFlight::Servo(const std::string& label, const FlightController& controller, double time_limit_s,
                                 const TickRecorder& recorder) {
  SegmentResult res;
  res.label = label;
  if (!flying_ || stopped_) {
    res.end_reason = "not flying";
    return res;
  }
  const double t0 = link_.Now();
  const auto period = std::chrono::duration<double>(1.0 / options_.control_rate_hz);
  auto next = std::chrono::steady_clock::now();
  std::optional<ControllerOutput> out;
  double out_t = -1e300;
  double converged_since = -1;
  while (true) {
    next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
    std::this_thread::sleep_until(next);
    FlightObservation o = Observe();
    const double t = o.t_s - t0;
    if (!options_.need_video || o.new_frame || !out) {
      if (auto y = controller(o)) {
        out = std::move(y);
        out_t = o.t_s;
      }
    }
    SafetyInputs in;
    in.t_s = o.t_s;
    if (out) {
      in.command_W = out->v_W;
      in.ood_score = out->ood_score;
    }
    in.command_time_s = out_t;
    in.state_time_s = o.state ? o.state->t_s : -1e300;
    in.video_time_s = options_.need_video ? fresh_video_t_ : o.t_s;
    in.battery_pct = o.state ? o.state->state.battery_pct : std::numeric_limits<double>::quiet_NaN();
    in.position_W = o.position_W;
    in.aborts = aborts();
    const SafetyDecision d = safety_.Decide(in);
    ++res.ticks;
    if (d.action == SafetyAction::kEmergency) {
      Emergency(d.reason);
    } else if (d.action == SafetyAction::kFly || d.action == SafetyAction::kHover) {
      link_.SendRc(d.rc);
      for (int v : d.rc.v) summary_.max_abs_rc = std::max(summary_.max_abs_rc, std::abs(v));
      (d.action == SafetyAction::kFly ? res.fly_ticks : res.hover_ticks)++;
    } else {
      stopped_ = true;
    }
    if (recorder) recorder(FlightTick{o, out, out_t, d, label});
    if (d.action == SafetyAction::kLand || d.action == SafetyAction::kEmergency) {
      res.stopped = true;
      res.end_reason = std::string("safety: ") + SafetyActionName(d.action) + " (" + d.reason + ")";
      break;
    }
    const bool conv = d.action == SafetyAction::kFly && out && out->converged && o.t_s - out_t < 0.5;
    if (conv) {
      if (converged_since < 0) converged_since = t;
      if (t - converged_since >= options_.converge_hold_s) {
        res.converged = true;
        res.time_to_converge_s = converged_since;
        res.end_reason = "converged";
        break;
      }
    } else {
      converged_since = -1;
    }
    if (t >= time_limit_s) {
      res.end_reason = Fmt("time limit %.1f s", time_limit_s);
      break;
    }
  }
  res.duration_s = link_.Now() - t0;
  if (!stopped_) link_.SendRc(RcCommand{});  // hover between segments
  summary_.segments.push_back(res);
  return res;
}

void TelloFlight::Land() {
  if (!flying_) return;
  link_.SendRc(RcCommand{});
  for (int attempt = 0; attempt < 3; ++attempt) {
    if (aborts() >= 2) {
      Emergency("second operator abort while landing");
      return;
    }
    const CommandResult r = link_.Send("land", -1, [this] { return aborts() >= 2; });
    if (r.ok) {
      flying_ = false;
      summary_.landed = true;
      if (summary_.end_reason.empty()) summary_.end_reason = "landed";
      return;
    }
    if (r.error == "cancelled") {
      Emergency("second operator abort while landing");
      return;
    }
    // "error ..." (e.g. already landing) or a lost reply: watch the state for
    // the ground (h <= 5 cm) up to the motion timeout, then send land again.
    const double t0 = link_.Now();
    while (link_.Now() - t0 < link_.options().motion_timeout_s) {
      if (aborts() >= 2) {
        Emergency("second operator abort while landing");
        return;
      }
      if (auto s = link_.state(); s && link_.Now() - s->t_s < 1.0 && s->state.h_cm <= 5) {
        flying_ = false;
        summary_.landed = true;
        if (summary_.end_reason.empty()) summary_.end_reason = "landed (no ok reply; the state says on the ground)";
        return;
      }
      if (!link_.state() || link_.Now() - link_.state()->t_s > 1.0) break;  // no state to watch
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  summary_.end_reason = "land was not confirmed after 3 attempts";
}

FlightSummary TelloFlight::summary() const {
  FlightSummary s = summary_;
  s.events = safety_.events();
  s.link = link_.stats();
  s.duration_s = link_.Now() - t_connect_;
  if (mocap_) {
    s.mocap_packets = mocap_->packets();
    s.mocap_errors = mocap_->errors();
  }
  if (s.end_reason.empty() && !s.segments.empty()) s.end_reason = s.segments.back().end_reason;
  return s;
}

}  // namespace cwp
