#include "cwp/tello/flight_record.h"

#include <Eigen/Geometry>
#include <cmath>
#include <limits>

#include "cwp/core/error.h"

namespace cwp {
namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
}  // namespace

std::vector<std::string> RealFlightColumns() {
  return {"rc_a",        "rc_b",     "rc_c",     "rc_d",          "safety_action",
          "v_ctrl_x",    "v_ctrl_y", "v_ctrl_z", "ood_score",     "position_source",
          "battery_pct", "h_cm",     "tof_cm",   "state_age_s",   "video_age_s",
          "frame_index", "mid",      "pad_x_cm", "pad_y_cm",      "pad_z_cm",
          "pitch_deg",   "roll_deg", "yaw_deg",  "flight_time_s", "controller_metric"};
}

FlightRecorder::FlightRecorder(FlightDatasetWriter* writer,
                               std::function<GrayImage(const GrayImage&)> learn_image,
                               bool store_full, double heading_rad)
    : writer_(writer),
      learn_image_(std::move(learn_image)),
      store_full_(store_full),
      heading_rad_(heading_rad) {
  CWP_CHECK(writer_ != nullptr);
  writer_->SetExtraColumns(RealFlightColumns());
}

void FlightRecorder::Begin(const std::string& label, const Eigen::Vector3d& start_W) {
  CWP_THROW_IF(open_, "FlightRecorder::Begin('", label, "') inside '", label_, "'");
  open_ = true;
  label_ = label;
  start_ = start_W.allFinite() ? start_W : Eigen::Vector3d::Zero();
  frames_ = 0;
  begun_in_writer_ = false;
}

void FlightRecorder::Record(const FlightTick& k) {
  if (!open_) return;
  const FlightObservation& o = k.obs;
  const bool images = static_cast<bool>(learn_image_) || store_full_;
  if (images && !o.frame) return;
  if (!(o.t_s > last_t_)) return;
  GrayImage learn, full;
  if (learn_image_) {
    if (o.frame_index != cached_index_) {
      // The controller's own image of this frame when it made one at this tick.
      const bool seen = k.output && !k.output->image.empty() && k.output_t_s == o.t_s;
      cached_learn_ = seen ? k.output->image : learn_image_(*o.frame);
      cached_index_ = o.frame_index;
    }
    learn = cached_learn_;
  }
  if (store_full_) full = *o.frame;
  if (!begun_in_writer_) {
    writer_->BeginTrajectory(label_, start_);
    begun_in_writer_ = true;
  }
  if (o.position_W) last_p_ = *o.position_W;
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q =
      Eigen::Quaterniond(Eigen::AngleAxisd(heading_rad_, Eigen::Vector3d::UnitZ()));
  if (o.state) {
    const TelloState& s = o.state->state;
    v = StateVelocityW(s, heading_rad_);
    q = Eigen::AngleAxisd(heading_rad_ + s.yaw_deg * kDegToRad, Eigen::Vector3d::UnitZ()) *
        Eigen::AngleAxisd(s.pitch_deg * kDegToRad, Eigen::Vector3d::UnitY()) *
        Eigen::AngleAxisd(s.roll_deg * kDegToRad, Eigen::Vector3d::UnitX());
  }
  if (o.q_WB) q = *o.q_WB;
  std::vector<double> x(RealFlightColumns().size(), kNaN);
  for (int i = 0; i < 4; ++i) x[i] = k.decision.rc.v[i];
  x[4] = static_cast<double>(static_cast<int>(k.decision.action));
  if (k.output) {
    x[5] = k.output->v_W.x(), x[6] = k.output->v_W.y(), x[7] = k.output->v_W.z();
    x[8] = k.output->ood_score;
  }
  x[9] = static_cast<double>(static_cast<int>(o.position_source));
  if (o.state) {
    const TelloState& s = o.state->state;
    x[10] = s.battery_pct, x[11] = s.h_cm, x[12] = s.tof_cm, x[13] = o.t_s - o.state->t_s;
    x[16] = s.has_mission_pad ? s.mid : kNaN;
    if (s.has_mission_pad)
      x[17] = s.pad_xyz_cm.x(), x[18] = s.pad_xyz_cm.y(), x[19] = s.pad_xyz_cm.z();
    x[20] = s.pitch_deg, x[21] = s.roll_deg, x[22] = s.yaw_deg;
  }
  if (o.frame) x[14] = o.t_s - o.frame_t_s, x[15] = static_cast<double>(o.frame_index);
  x[23] = o.t_s;
  if (k.output) x[24] = k.output->metric;
  if (frames_ == 0) t0_ = o.t_s;
  writer_->AddFrame(o.t_s - t0_, last_p_, v, Eigen::Vector4d(q.w(), q.x(), q.y(), q.z()),
                    k.decision.v_W, learn, full, x);
  last_t_ = o.t_s;
  ++frames_;
  ++total_frames_;
}

long FlightRecorder::End() {
  if (!open_) return 0;
  open_ = false;
  if (begun_in_writer_) writer_->EndTrajectory();
  return frames_;
}

namespace {
nlohmann::json Dropped(const DroppedDatagrams& d) {
  return {{"count", d.count}, {"senders", d.senders}};
}
}  // namespace

nlohmann::json FlightSummaryJson(const FlightSummary& s) {
  nlohmann::json j;
  j["connected"] = s.connected;
  j["took_off"] = s.took_off;
  j["landed"] = s.landed;
  j["emergency"] = s.emergency;
  j["end_reason"] = s.end_reason;
  j["duration_s"] = s.duration_s;
  j["max_abs_rc"] = s.max_abs_rc;
  nlohmann::json seg = nlohmann::json::array();
  for (const auto& r : s.segments)
    seg.push_back({{"label", r.label},
                   {"converged", r.converged},
                   {"time_to_converge_s", r.time_to_converge_s},
                   {"duration_s", r.duration_s},
                   {"end_reason", r.end_reason},
                   {"ticks", r.ticks},
                   {"fly_ticks", r.fly_ticks},
                   {"hover_ticks", r.hover_ticks}});
  j["segments"] = seg;
  nlohmann::json ev = nlohmann::json::array();
  for (const auto& e : s.events)
    ev.push_back({{"t_s", e.t_s}, {"action", SafetyActionName(e.action)}, {"reason", e.reason}});
  j["safety_events"] = ev;
  const TelloLinkStats& l = s.link;
  j["link"] = {{"state_packets", l.state_packets},
               {"state_errors", l.state_errors},
               {"last_state_error", l.last_state_error},
               {"video_datagrams", l.video_datagrams},
               {"video_frames", l.video_frames},
               {"video_errors", l.video_errors},
               {"commands", l.commands},
               {"replies_ok", l.replies_ok},
               {"replies_error", l.replies_error},
               {"reply_timeouts", l.reply_timeouts},
               {"stray_replies", l.stray_replies},
               {"rc_sent", l.rc_sent},
               {"keepalives", l.keepalives},
               {"send_failures", l.send_failures},
               {"late_replies", l.late_replies},
               {"state_sender", l.state_sender},
               {"video_sender", l.video_sender},
               {"dropped",
                {{"state", Dropped(l.state_dropped)},
                 {"video", Dropped(l.video_dropped)},
                 {"replies", Dropped(l.replies_dropped)}}}};
  j["mocap"] = {{"packets", s.mocap_packets},
                {"errors", s.mocap_errors},
                {"stale", s.mocap_stale},
                {"dropped", Dropped(s.mocap_dropped)}};
  j["watchdog_ticks"] = s.watchdog_ticks;
  j["emergency_sent"] = s.emergency_sent;
  return j;
}

}  // namespace cwp
