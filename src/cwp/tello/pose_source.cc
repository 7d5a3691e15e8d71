#include "cwp/tello/pose_source.h"

#include <cmath>
#include <cstdio>
#include <vector>

namespace cwp {

std::optional<PoseSample> ParsePosePacket(std::string_view text, std::string* error) {
  auto fail = [&](const std::string& why) -> std::optional<PoseSample> {
    if (error) *error = why;
    return std::nullopt;
  };
  if (text.size() > 512) return fail("pose datagram longer than 512 bytes");
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.remove_suffix(1);
  for (char c : text)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7e)
      return fail("pose datagram is not printable ASCII");
  std::vector<std::string_view> f;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t sp = text.find(' ', pos);
    const std::size_t end = sp == std::string_view::npos ? text.size() : sp;
    f.push_back(text.substr(pos, end - pos));
    if (sp == std::string_view::npos) break;
    pos = sp + 1;
  }
  if (f.size() < 2 || f[0] != "cwp-pose")
    return fail("pose datagram does not start with 'cwp-pose'");
  if (f[1] != "1")
    return fail("pose format version '" + std::string(f[1].substr(0, 10)) +
                "' (this reader knows 1)");
  if (f.size() != 6 && f.size() != 10)
    return fail("pose datagram has " + std::to_string(f.size()) + " fields (6 or 10 expected)");
  double v[8] = {};
  for (std::size_t i = 2; i < f.size(); ++i) {
    if (f[i].empty() || !ParseFiniteNumber(f[i], &v[i - 2]))
      return fail("pose field " + std::to_string(i) + " '" + std::string(f[i].substr(0, 20)) +
                  "' is not a finite number");
  }
  PoseSample p;
  p.sender_t_s = v[0];
  p.p_W = Eigen::Vector3d(v[1], v[2], v[3]);
  if (f.size() == 10) {
    Eigen::Quaterniond q(v[4], v[5], v[6], v[7]);
    const double n = q.norm();
    if (!(std::abs(n - 1) < 1e-3))
      return fail("pose quaternion is not unit (norm " + std::to_string(n) + ")");
    q.normalize();
    p.q_WB = q;
  }
  return p;
}

std::string FormatPosePacket(double t_s, const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
  char b[256];
  std::snprintf(b, sizeof b, "cwp-pose 1 %.4f %.5f %.5f %.5f %.6f %.6f %.6f %.6f\n", t_s, p.x(),
                p.y(), p.z(), q.w(), q.x(), q.y(), q.z());
  return b;
}

MocapPoseSource::MocapPoseSource(const std::string& ip, int port, const SenderFilter& sender,
                                 std::function<double()> clock)
    : socket_(std::make_unique<UdpSocket>(ip, port)), clock_(std::move(clock)), sender_(sender) {
  ValidateEndpoint("mocap sender", sender_.ip, sender_.port);
  thread_ = std::thread([this] {
    std::vector<std::uint8_t> buf;
    UdpEndpoint from;
    while (!stop_) {
      if (!socket_->Receive(&buf, 0.05, &from)) continue;
      if (!sender_.Accepts(from)) {
        std::lock_guard<std::mutex> lock(mutex_);
        dropped_.Note(from);
        continue;
      }
      ++packets_;
      std::string err;
      const auto p = ParsePosePacket(
          std::string_view(reinterpret_cast<const char*>(buf.data()), buf.size()), &err);
      std::lock_guard<std::mutex> lock(mutex_);
      if (!p) {
        ++errors_;
        last_error_ = err;
        continue;
      }
      if (latest_ && !(p->sender_t_s > latest_->pose.sender_t_s)) {
        ++stale_;
        continue;
      }
      latest_ = TimedPose{clock_(), *p};
    }
  });
}

DroppedDatagrams MocapPoseSource::dropped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return dropped_;
}

MocapPoseSource::~MocapPoseSource() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

std::optional<TimedPose> MocapPoseSource::latest() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return latest_;
}

std::string MocapPoseSource::last_error() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_error_;
}

std::optional<Eigen::Vector3d> MissionPadPosition(const TelloState& s, const MissionPad& pad) {
  if (!s.has_mission_pad || s.mid < 1) return std::nullopt;
  if (!s.pad_xyz_cm.allFinite()) return std::nullopt;
  const Eigen::Vector3d d = s.pad_xyz_cm / 100.0;
  const double c = std::cos(pad.yaw_rad), sn = std::sin(pad.yaw_rad);
  return pad.origin_W + Eigen::Vector3d(c * d.x() - sn * d.y(), sn * d.x() + c * d.y(), d.z());
}

}  // namespace cwp
