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
    case PositionSource::kNone:
      return "none";
    case PositionSource::kMocap:
      return "mocap";
    case PositionSource::kMissionPad:
      return "mission pad";
    case PositionSource::kEstimate:
      return "estimate";
  }
  return "?";
}

void FlightOptions::Validate() const {
  CWP_THROW_IF(!(control_rate_hz > 0 && control_rate_hz <= 100),
               "flight.control_rate_hz must be in (0, 100], got ", control_rate_hz);
  CWP_THROW_IF(!(first_frame_timeout_s > 0), "flight.first_frame_timeout_s must be > 0");
  CWP_THROW_IF(!(pose_timeout_s > 0), "flight.pose_timeout_s must be > 0");
  CWP_THROW_IF(!(converge_hold_s >= 0), "flight.converge_hold_s must be >= 0");
  CWP_THROW_IF(!(frozen_frame_mad >= 0), "flight.frozen_frame_mad must be >= 0");
  CWP_THROW_IF(connect_attempts < 1, "flight.connect_attempts must be >= 1");
  CWP_THROW_IF(!(watchdog_rate_hz >= 5 && watchdog_rate_hz <= 100),
               "flight.watchdog_rate_hz must be in [5, 100], got ", watchdog_rate_hz);
  CWP_THROW_IF(emergency_attempts < 1 || emergency_attempts > 100,
               "flight.emergency_attempts must be in [1, 100], got ", emergency_attempts);
  CWP_THROW_IF(!(emergency_reply_s > 0 && emergency_reply_s <= 2),
               "flight.emergency_reply_s must be in (0, 2], got ", emergency_reply_s);
  safety.Validate();
  rc.Validate();
}

TelloFlight::TelloFlight(TelloLink& link, const FlightOptions& options, MocapPoseSource* mocap,
                         const std::atomic<int>* aborts)
    : link_(link),
      options_(options),
      mocap_(mocap),
      aborts_(aborts),
      safety_(options.safety, options.rc, Eigen::Vector3d::Zero()) {
  options_.Validate();
}

TelloFlight::~TelloFlight() {
  try {
    Land();
  } catch (...) {
  }
  StopWatchdog();
}

void TelloFlight::Connect() {
  t_connect_ = link_.Now();
  CommandResult r;
  for (int k = 0; k < options_.connect_attempts && !r.ok; ++k) {
    CWP_THROW_IF(aborts() > 0, "aborted by the operator before connecting");
    r = link_.Send("command");
  }
  CWP_THROW_IF(!r.ok, "the drone at ", link_.options().drone_ip, ":",
               link_.options().drone_command_port, " did not accept 'command' (", r.error,
               "); is this computer on the Tello's Wi-Fi?");
  if (options_.need_video) {
    const CommandResult s = link_.Send("streamon");
    CWP_THROW_IF(!s.ok, "the drone did not accept 'streamon' (", s.error, ")");
    const double t0 = link_.Now();
    while (!link_.frame()) {
      CWP_THROW_IF(aborts() > 0, "aborted by the operator before takeoff");
      CWP_THROW_IF(link_.Now() - t0 > options_.first_frame_timeout_s,
                   "no video frame decoded within ", options_.first_frame_timeout_s,
                   " s of 'streamon' (", link_.stats().video_datagrams,
                   " video datagrams received on port ", link_.options().video_port, ")");
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  summary_.connected = true;
}

void TelloFlight::Track(double now) {
  const std::optional<TimedState> state = link_.state();
  if (auto f = link_.frame(); f && f->index != tracked_frame_index_) {
    const bool moving = state && now - state->t_s < options_.safety.lost_hover_s &&
                        StateVelocityW(state->state, options_.rc.heading_rad).norm() >= 0.1;
    if (!reference_frame_ || options_.frozen_frame_mad <= 0 ||
        SubsampledMad(*f->image, *reference_frame_) >= options_.frozen_frame_mad) {
      reference_frame_ = f->image;
      tracking_.fresh_video_t = f->t_s;
      video_frozen_ = false;
    } else if (!moving && !video_frozen_) {
      tracking_.fresh_video_t = f->t_s;
    }
    tracked_frame_index_ = f->index;
  }
  if (now - tracking_.fresh_video_t > options_.safety.lost_hover_s && reference_frame_)
    video_frozen_ = true;
  // Dead reckoning on every new state packet.
  if (state && state->t_s != last_state_t_) {
    const Eigen::Vector3d v = StateVelocityW(state->state, options_.rc.heading_rad);
    if (estimate_t_ >= 0) estimate_W_ += v * std::min(0.5, state->t_s - estimate_t_);
    estimate_t_ = state->t_s;
    last_state_t_ = state->t_s;
  }
  tracking_.position_W.reset();
  tracking_.q_WB.reset();
  tracking_.position_source = PositionSource::kNone;
  if (mocap_) {
    if (auto p = mocap_->latest()) {
      tracking_.pose_t = p->t_s;
      if (now - p->t_s <= options_.pose_timeout_s) {
        tracking_.position_W = p->pose.p_W;
        tracking_.q_WB = p->pose.q_WB;
        tracking_.position_source = PositionSource::kMocap;
      }
    }
  }
  if (!tracking_.position_W && state && now - state->t_s <= options_.safety.lost_hover_s) {
    if (auto p = MissionPadPosition(state->state, options_.pad)) {
      tracking_.position_W = *p;
      tracking_.position_source = PositionSource::kMissionPad;
    }
  }
  if (!tracking_.position_W && estimate_t_ >= 0) {
    tracking_.position_W = estimate_W_;
    tracking_.position_source = PositionSource::kEstimate;
  }
  // A pose source resets the estimate, so switching to it later is continuous.
  if (tracking_.position_W && tracking_.position_source != PositionSource::kEstimate)
    estimate_W_ = *tracking_.position_W;
  if (tracking_.position_W) last_position_ = tracking_.position_W;
}

FlightObservation TelloFlight::Observe() {
  FlightObservation o;
  o.t_s = link_.Now();
  o.state = link_.state();
  if (auto f = link_.frame()) {
    o.frame = f->image;
    o.frame_index = f->index;
    o.frame_t_s = f->t_s;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  if (!watchdog_.joinable()) Track(o.t_s);  // no watchdog yet: track here
  if (o.frame && o.frame_index != observed_frame_index_) {
    o.new_frame = true;
    observed_frame_index_ = o.frame_index;
  }
  o.position_W = tracking_.position_W;
  o.position_source = tracking_.position_source;
  o.q_WB = tracking_.q_WB;
  return o;
}

void TelloFlight::EmergencyNow(const std::string& why) {
  // Repeated until the drone confirms: one datagram may be lost.
  bool confirmed = false;
  for (int k = 0; k < options_.emergency_attempts && !confirmed; ++k) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++summary_.emergency_sent;
    }
    confirmed = link_.SendUrgent("emergency", options_.emergency_reply_s).ok;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  flying_ = false;
  stopped_ = true;
  summary_.emergency = true;
  summary_.end_reason =
      "emergency: " + why +
      (confirmed
           ? ""
           : " (not confirmed after " + std::to_string(options_.emergency_attempts) + " attempts)");
  changed_.notify_all();
}

void TelloFlight::Takeoff() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    CWP_THROW_IF(!summary_.connected, "takeoff before Connect()");
  }
  CWP_THROW_IF(aborts() > 0, "aborted by the operator before takeoff");
  if (auto s = link_.state()) {
    const double bat = s->state.battery_pct;
    CWP_THROW_IF(bat < options_.safety.min_battery_pct, "battery at ", bat,
                 "% is below safety.min_battery_pct ", options_.safety.min_battery_pct,
                 "%: not taking off");
  }
  const CommandResult r = link_.Send("takeoff", -1, [this] { return aborts() > 0; });
  if (!r.ok) {
    if (r.error.rfind("timeout", 0) == 0 || r.error == "cancelled") {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        flying_ = true;  // it may be in the air: land it
      }
      LandNow();
      const FlightSummary s = summary();
      const std::string after =
          s.emergency ? "motors stopped" : (s.landed ? "landed" : "landing not confirmed");
      if (r.error == "cancelled") throw Error("aborted by the operator during takeoff; " + after);
      throw Error("takeoff failed: " + r.error + "; " + after);
    }
    throw Error("takeoff failed: " + r.error);
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    flying_ = true;
    summary_.took_off = true;
  }
  Observe();
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  const FlightObservation o = Observe();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (o.position_W) safety_.set_geofence_centre_W(*o.position_W);
  }
  StartWatchdog();
}

void TelloFlight::StartWatchdog() {
  if (watchdog_.joinable()) return;
  watchdog_stop_ = false;
  watchdog_ = std::thread([this] { WatchdogLoop(); });
}

void TelloFlight::StopWatchdog() {
  watchdog_stop_ = true;
  if (watchdog_.joinable()) watchdog_.join();
}

void TelloFlight::WatchdogLoop() {
  const auto period = std::chrono::duration<double>(1.0 / options_.watchdog_rate_hz);
  auto next = std::chrono::steady_clock::now();
  while (!watchdog_stop_) {
    next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
    std::this_thread::sleep_until(next);
    if (std::chrono::steady_clock::now() > next + 4 * period)
      next = std::chrono::steady_clock::now();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      // On the ground or motors stopped: nothing left to guard. A landing that
      // was never confirmed ends the watchdog too: the drone lands by itself
      // 15 s after the last command.
      if (!flying_ || land_gave_up_) break;
    }
    WatchdogTick();
  }
}

void TelloFlight::WatchdogTick() {
  const double now = link_.Now();
  const std::optional<TimedState> state = link_.state();
  SafetyDecision d;
  bool land = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Track(now);
    ++watchdog_ticks_;
    SafetyInputs in;
    in.t_s = now;
    in.command_W = command_W_;
    in.ood_score = ood_score_;
    in.command_time_s = command_t_;
    in.state_time_s = state ? state->t_s : -1e300;
    in.video_time_s = options_.need_video ? tracking_.fresh_video_t : now;
    in.battery_pct = state ? state->state.battery_pct : std::numeric_limits<double>::quiet_NaN();
    in.position_W = tracking_.position_W;
    if (mocap_) in.pose_time_s = tracking_.pose_t;
    in.between_segments = !in_segment_;
    in.aborts = aborts();
    d = safety_.Decide(in);
    decision_ = d;
    land = d.action == SafetyAction::kLand || land_requested_;
    if (d.action == SafetyAction::kLand) stopped_ = true;
    changed_.notify_all();
  }
  if (d.action == SafetyAction::kEmergency) {
    EmergencyNow(d.reason);
  } else if (land) {
    LandNow();
  } else {
    link_.SendRc(d.rc);
    std::lock_guard<std::mutex> lock(mutex_);
    for (int v : d.rc.v) summary_.max_abs_rc = std::max(summary_.max_abs_rc, std::abs(v));
  }
}

// Long: one control loop tick by tick (observation, controller, safety, command,
// record, convergence and end tests) with its timing; the tick's steps share
// the segment's state.
SegmentResult TelloFlight::Servo(const std::string& label, const FlightController& controller,
                                 double time_limit_s, const TickRecorder& recorder) {
  SegmentResult res;
  res.label = label;
  if (!can_continue()) {
    res.end_reason = "not flying";
    return res;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    in_segment_ = true;
    command_W_.reset();
    command_t_ = -1e300;
    ood_score_ = std::numeric_limits<double>::quiet_NaN();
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
    if (std::chrono::steady_clock::now() > next + 4 * period)
      next = std::chrono::steady_clock::now();
    FlightObservation o = Observe();
    const double t = o.t_s - t0;
    if (!options_.need_video || o.new_frame || !out) {
      if (auto y = controller(o)) {
        out = std::move(y);
        out_t = o.t_s;
        std::lock_guard<std::mutex> lock(mutex_);
        command_W_ = out->v_W;
        command_t_ = out_t;
        ood_score_ = out->ood_score;
      }
    }
    SafetyDecision d;
    bool ended = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      d = decision_;
      ended = stopped_ || !flying_;
      ++res.ticks;
      (d.action == SafetyAction::kFly ? res.fly_ticks : res.hover_ticks)++;
    }
    if (recorder) recorder(FlightTick{o, out, out_t, d, label});
    if (ended) {
      const FlightSummary s = summary();
      std::string why = d.reason;
      SafetyAction a = s.emergency ? SafetyAction::kEmergency : SafetyAction::kLand;
      if (!s.events.empty()) {
        a = s.events.back().action;
        why = s.events.back().reason;
      }
      res.stopped = true;
      res.end_reason = std::string("safety: ") + SafetyActionName(a) + " (" + why + ")";
      break;
    }
    const bool conv =
        d.action == SafetyAction::kFly && out && out->converged && o.t_s - out_t < 0.5;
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
  std::lock_guard<std::mutex> lock(mutex_);
  in_segment_ = false;  // the watchdog hovers between segments
  summary_.segments.push_back(res);
  return res;
}

void TelloFlight::Land() {
  std::unique_lock<std::mutex> lock(mutex_);
  if (!flying_) return;
  if (watchdog_.joinable() && std::this_thread::get_id() != watchdog_.get_id()) {
    // The watchdog lands; wait until it is done (it leaves its loop then).
    land_requested_ = true;
    changed_.wait(lock, [this] { return !flying_ || land_gave_up_; });
    lock.unlock();
    StopWatchdog();
    return;
  }
  lock.unlock();
  LandNow();
}

void TelloFlight::LandNow() {
  link_.SendRc(RcCommand{});
  auto finish = [this](bool landed, const std::string& why) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (landed) {
      flying_ = false;
      summary_.landed = true;
    }
    stopped_ = true;
    if (summary_.end_reason.empty() || !landed) summary_.end_reason = why;
    changed_.notify_all();
  };
  for (int attempt = 0; attempt < 3; ++attempt) {
    if (aborts() >= 2) {
      EmergencyNow("second operator abort while landing");
      return;
    }
    const CommandResult r = link_.Send("land", -1, [this] { return aborts() >= 2; });
    if (r.ok) {
      finish(true, "landed");
      return;
    }
    if (r.error == "cancelled") {
      EmergencyNow("second operator abort while landing");
      return;
    }
    // "error ..." (e.g. already landing) or a lost reply: watch the state for
    // the ground (h <= 5 cm) up to the motion timeout, then send land again.
    const double t0 = link_.Now();
    while (link_.Now() - t0 < link_.options().motion_timeout_s) {
      if (aborts() >= 2) {
        EmergencyNow("second operator abort while landing");
        return;
      }
      if (auto s = link_.state(); s && link_.Now() - s->t_s < 1.0 && s->state.h_cm <= 5) {
        finish(true, "landed (no ok reply; the state says on the ground)");
        return;
      }
      if (!link_.state() || link_.Now() - link_.state()->t_s > 1.0) break;  // no state to watch
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  land_gave_up_ = true;
  summary_.end_reason = "land was not confirmed after 3 attempts";
  changed_.notify_all();
}

bool TelloFlight::can_continue() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return flying_ && !stopped_;
}

std::optional<Eigen::Vector3d> TelloFlight::last_position() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_position_;
}

std::vector<SafetyEvent> TelloFlight::events() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return safety_.events();
}

FlightSummary TelloFlight::summary() const {
  std::lock_guard<std::mutex> lock(mutex_);
  FlightSummary s = summary_;
  s.events = safety_.events();
  s.link = link_.stats();
  s.duration_s = link_.Now() - t_connect_;
  s.watchdog_ticks = watchdog_ticks_;
  if (mocap_) {
    s.mocap_packets = mocap_->packets();
    s.mocap_errors = mocap_->errors();
    s.mocap_stale = mocap_->stale();
    s.mocap_dropped = mocap_->dropped();
  }
  if (s.end_reason.empty() && !s.segments.empty()) s.end_reason = s.segments.back().end_reason;
  return s;
}

}  // namespace cwp
