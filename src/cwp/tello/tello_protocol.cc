#include "cwp/tello/tello_protocol.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <set>
#include <string>

#include "cwp/core/error.h"

namespace cwp {
namespace {

constexpr std::size_t kMaxStatePacket = 2048;

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

}  // namespace

bool ParseFiniteNumber(std::string_view s, double* out) {
  s = Trim(s);
  if (s.empty() || s.size() > 32) return false;
  for (char c : s)
    if (!((c >= '0' && c <= '9') || c == '-' || c == '+' || c == '.' || c == 'e' || c == 'E'))
      return false;
  char buf[40];
  std::memcpy(buf, s.data(), s.size());
  buf[s.size()] = '\0';
  char* end = nullptr;
  const double v = std::strtod(buf, &end);
  if (end != buf + s.size() || !std::isfinite(v)) return false;
  *out = v;
  return true;
}

namespace {

bool ParseInt(std::string_view s, int* out) {
  double v = 0;
  if (!ParseFiniteNumber(s, &v) || v != std::floor(v) || std::abs(v) > 1e6) return false;
  *out = static_cast<int>(v);
  return true;
}

}  // namespace

namespace {

// A numeric field of the state packet: its key, its plausible range (see the
// header: a value outside is not a Tello's) and where it goes. "mid" (an
// integer) and "mpry" (three numbers) are read apart.
struct StateField {
  const char* key;
  double lo, hi;
  double& (*slot)(TelloState&);
};
constexpr StateField kStateFields[] = {
    {"x", -1000, 1000, [](TelloState& s) -> double& { return s.pad_xyz_cm.x(); }},
    {"y", -1000, 1000, [](TelloState& s) -> double& { return s.pad_xyz_cm.y(); }},
    {"z", -1000, 1000, [](TelloState& s) -> double& { return s.pad_xyz_cm.z(); }},
    {"pitch", -180, 180, [](TelloState& s) -> double& { return s.pitch_deg; }},
    {"roll", -180, 180, [](TelloState& s) -> double& { return s.roll_deg; }},
    {"yaw", -180, 180, [](TelloState& s) -> double& { return s.yaw_deg; }},
    {"vgx", -100, 100, [](TelloState& s) -> double& { return s.vg_dm_s.x(); }},
    {"vgy", -100, 100, [](TelloState& s) -> double& { return s.vg_dm_s.y(); }},
    {"vgz", -100, 100, [](TelloState& s) -> double& { return s.vg_dm_s.z(); }},
    {"templ", -40, 150, [](TelloState& s) -> double& { return s.templ_c; }},
    {"temph", -40, 150, [](TelloState& s) -> double& { return s.temph_c; }},
    {"tof", 0, 10000, [](TelloState& s) -> double& { return s.tof_cm; }},
    {"h", -500, 3000, [](TelloState& s) -> double& { return s.h_cm; }},
    {"bat", 0, 100, [](TelloState& s) -> double& { return s.battery_pct; }},
    {"baro", -1000, 9000, [](TelloState& s) -> double& { return s.baro_m; }},
    {"time", 0, 36000, [](TelloState& s) -> double& { return s.motor_time_s; }},
    {"agx", -16000, 16000, [](TelloState& s) -> double& { return s.accel_mg.x(); }},
    {"agy", -16000, 16000, [](TelloState& s) -> double& { return s.accel_mg.y(); }},
    {"agz", -16000, 16000, [](TelloState& s) -> double& { return s.accel_mg.z(); }},
};
constexpr double kMidRange[2] = {-2, 8}, kMpryRange[2] = {-180, 180};
// Keys every state packet carries.
constexpr const char* kRequiredKeys[] = {"pitch", "roll", "yaw", "h", "bat"};

// "" when the packet is short enough and printable ASCII (line ends aside), else why not.
std::string PacketBytesError(std::string_view packet) {
  if (packet.size() > kMaxStatePacket)
    return "packet of " + std::to_string(packet.size()) + " bytes (more than 2048)";
  for (std::size_t i = 0; i < packet.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(packet[i]);
    if (c == '\r' || c == '\n' || (c >= 0x20 && c <= 0x7e)) continue;
    char b[80];
    std::snprintf(b, sizeof b, "byte %zu is not printable ASCII (0x%02x)", i, c);
    return b;
  }
  return "";
}

// Three comma-separated numbers in the plausible range of mpry, or "" and why not.
std::string ParseMpry(std::string_view value, Eigen::Vector3d* mpry) {
  std::string_view rest = value;
  for (int k = 0; k < 3; ++k) {
    const std::size_t comma = rest.find(',');
    const std::string_view item = k < 2 ? rest.substr(0, comma) : rest;
    double a = 0;
    if ((k < 2 && comma == std::string_view::npos) || !ParseFiniteNumber(item, &a))
      return "mpry '" + std::string(value.substr(0, 40)) + "' is not three numbers";
    if (a < kMpryRange[0] || a > kMpryRange[1])
      return "mpry '" + std::string(value.substr(0, 40)) +
             "' outside its plausible range [-180, 180]";
    (*mpry)(k) = a;
    if (k < 2) rest = rest.substr(comma + 1);
  }
  return "";
}

// One "key:value" pair into `s`; "" or why it is refused. Unknown keys count.
std::string ParseStatePair(std::string_view pair, std::set<std::string, std::less<>>& seen,
                           TelloStateParse& r) {
  const std::size_t colon = pair.find(':');
  if (colon == std::string_view::npos)
    return "pair '" + std::string(pair.substr(0, 40)) + "' has no ':'";
  const std::string_view key = Trim(pair.substr(0, colon));
  const std::string_view value = pair.substr(colon + 1);
  if (key.empty()) return "empty key";
  const StateField* field = nullptr;
  for (const auto& f : kStateFields)
    if (key == f.key) field = &f;
  if (!field && key != "mid" && key != "mpry") {
    ++r.unknown_keys;
    return "";
  }
  if (!seen.emplace(key).second) return "key '" + std::string(key) + "' appears twice";
  if (key == "mpry") return ParseMpry(value, &r.state.mpry_deg);
  double v = 0;
  if (!ParseFiniteNumber(value, &v))
    return "value of '" + std::string(key) + "' is not a finite number: '" +
           std::string(Trim(value).substr(0, 40)) + "'";
  const double lo = field ? field->lo : kMidRange[0], hi = field ? field->hi : kMidRange[1];
  if (v < lo || v > hi) {
    char b[160];
    std::snprintf(b, sizeof b, "value of '%s' %g outside its plausible range [%g, %g]",
                  std::string(key).c_str(), v, lo, hi);
    return b;
  }
  if (field)
    field->slot(r.state) = v;
  else
    r.state.mid = static_cast<int>(v);
  return "";
}

}  // namespace

TelloStateParse ParseTelloState(std::string_view packet) {
  TelloStateParse r;
  auto fail = [&](std::string why) {
    r.ok = false;
    r.error = std::move(why);
    return r;
  };
  if (std::string why = PacketBytesError(packet); !why.empty()) return fail(why);
  while (!packet.empty() && (packet.back() == '\r' || packet.back() == '\n'))
    packet.remove_suffix(1);
  if (packet.find_first_of("\r\n") != std::string_view::npos)
    return fail("line break inside the packet");
  std::set<std::string, std::less<>> seen;
  std::size_t pos = 0;
  while (pos < packet.size()) {
    std::size_t end = packet.find(';', pos);
    if (end == std::string_view::npos) end = packet.size();
    const std::string_view pair = Trim(packet.substr(pos, end - pos));
    pos = end + 1;
    if (pair.empty()) continue;  // ";;" or the trailing ';'
    if (std::string why = ParseStatePair(pair, seen, r); !why.empty()) return fail(why);
  }
  for (const char* k : kRequiredKeys)
    if (!seen.count(k)) return fail(std::string("missing key '") + k + "'");
  r.state.has_mission_pad = seen.count("mid") > 0;
  r.ok = true;
  return r;
}

std::string FormatTelloState(const TelloState& s) {
  char buf[512];
  std::string out;
  auto i = [](double v) { return static_cast<long>(std::lround(v)); };
  if (s.has_mission_pad) {
    std::snprintf(buf, sizeof buf, "mid:%d;x:%ld;y:%ld;z:%ld;mpry:%ld,%ld,%ld;", s.mid,
                  i(s.pad_xyz_cm.x()), i(s.pad_xyz_cm.y()), i(s.pad_xyz_cm.z()), i(s.mpry_deg.x()),
                  i(s.mpry_deg.y()), i(s.mpry_deg.z()));
    out += buf;
  }
  std::snprintf(
      buf, sizeof buf,
      "pitch:%ld;roll:%ld;yaw:%ld;vgx:%ld;vgy:%ld;vgz:%ld;templ:%ld;temph:%ld;tof:%ld;h:%ld;"
      "bat:%ld;baro:%.2f;time:%ld;agx:%.2f;agy:%.2f;agz:%.2f;\r\n",
      i(s.pitch_deg), i(s.roll_deg), i(s.yaw_deg), i(s.vg_dm_s.x()), i(s.vg_dm_s.y()),
      i(s.vg_dm_s.z()), i(s.templ_c), i(s.temph_c), i(s.tof_cm), i(s.h_cm), i(s.battery_pct),
      s.baro_m, i(s.motor_time_s), s.accel_mg.x(), s.accel_mg.y(), s.accel_mg.z());
  out += buf;
  return out;
}

TelloCommand ParseTelloCommand(std::string_view text) {
  TelloCommand c;
  auto fail = [&](std::string why) {
    c.kind = TelloCommand::Kind::kInvalid;
    c.error = std::move(why);
    return c;
  };
  if (text.size() > 256) return fail("command longer than 256 bytes");
  for (char ch : text) {
    const unsigned char u = static_cast<unsigned char>(ch);
    if (u != '\r' && u != '\n' && (u < 0x20 || u > 0x7e))
      return fail("command is not printable ASCII");
  }
  while (!text.empty() && (text.back() == '\r' || text.back() == '\n')) text.remove_suffix(1);
  text = Trim(text);
  if (text == "command")
    c.kind = TelloCommand::Kind::kCommand;
  else if (text == "streamon")
    c.kind = TelloCommand::Kind::kStreamOn;
  else if (text == "streamoff")
    c.kind = TelloCommand::Kind::kStreamOff;
  else if (text == "takeoff")
    c.kind = TelloCommand::Kind::kTakeoff;
  else if (text == "land")
    c.kind = TelloCommand::Kind::kLand;
  else if (text == "emergency")
    c.kind = TelloCommand::Kind::kEmergency;
  else if (text == "stop")
    c.kind = TelloCommand::Kind::kStop;
  else if (text == "battery?" || text == "speed?" || text == "time?" || text == "wifi?" ||
           text == "sdk?" || text == "sn?") {
    c.kind = TelloCommand::Kind::kQuery;
    c.query = std::string(text);
  } else if (text.substr(0, 6) == "speed ") {
    int v = 0;
    if (!ParseInt(Trim(text.substr(6)), &v) || v < 10 || v > 100)
      return fail("speed needs an integer in [10, 100] cm/s, got '" +
                  std::string(text.substr(0, 60)) + "'");
    c.kind = TelloCommand::Kind::kSetSpeed;
    c.speed_cm_s = v;
  } else if (text == "rc" || text.substr(0, 3) == "rc ") {
    c.kind = TelloCommand::Kind::kRc;  // even when malformed: the drone never replies to rc
    std::string_view rest = text.size() > 3 ? text.substr(3) : std::string_view();
    for (int k = 0; k < 4; ++k) {
      rest = Trim(rest);
      const std::size_t sp = rest.find(' ');
      const std::string_view item = k < 3 ? rest.substr(0, sp) : rest;
      if ((k < 3 && sp == std::string_view::npos) || !ParseInt(item, &c.rc[k])) {
        c.rc = {0, 0, 0, 0};
        c.error = "rc needs four integers, got '" + std::string(text.substr(0, 60)) + "'";
        return c;
      }
      if (c.rc[k] < -100 || c.rc[k] > 100) {
        c.error = "rc value " + std::to_string(c.rc[k]) + " outside [-100, 100]";
        c.rc = {0, 0, 0, 0};
        return c;
      }
      if (k < 3) rest = rest.substr(sp + 1);
    }
  } else {
    return fail("unknown command '" + std::string(text.substr(0, 60)) + "'");
  }
  return c;
}

TelloReply ClassifyTelloReply(std::string_view text) {
  while (!text.empty() && (text.back() == '\r' || text.back() == '\n' || text.back() == '\0'))
    text.remove_suffix(1);
  if (text.empty() || text.size() > 256) return TelloReply::kInvalid;
  for (char ch : text) {
    const unsigned char u = static_cast<unsigned char>(ch);
    if (u < 0x20 || u > 0x7e) return TelloReply::kInvalid;
  }
  if (text == "ok") return TelloReply::kOk;
  if (text == "error" || text.substr(0, 6) == "error " || text.substr(0, 6) == "error:")
    return TelloReply::kError;
  const char f = text.front();
  if ((f >= '0' && f <= '9') || f == '-' || (f >= 'a' && f <= 'z') || (f >= 'A' && f <= 'Z'))
    return TelloReply::kValue;
  return TelloReply::kInvalid;
}

std::string RcCommand::ToString() const {
  return "rc " + std::to_string(v[0]) + " " + std::to_string(v[1]) + " " + std::to_string(v[2]) +
         " " + std::to_string(v[3]);
}

void RcMapping::Validate() const {
  CWP_THROW_IF(!(rc_per_m_s_xy > 0) || !std::isfinite(rc_per_m_s_xy),
               "rc.rc_per_m_s_xy must be > 0, got ", rc_per_m_s_xy);
  CWP_THROW_IF(!(rc_per_m_s_z > 0) || !std::isfinite(rc_per_m_s_z),
               "rc.rc_per_m_s_z must be > 0, got ", rc_per_m_s_z);
  CWP_THROW_IF(!std::isfinite(heading_rad), "rc.heading_rad must be finite");
  CWP_THROW_IF(rc_limit < 0 || rc_limit > 100, "rc.rc_limit must be in [0, 100], got ", rc_limit);
}

RcCommand RcMapping::ToRc(const Eigen::Vector3d& v_W) const {
  const double c = std::cos(heading_rad), s = std::sin(heading_rad);
  const double forward = c * v_W.x() + s * v_W.y();
  const double left = -s * v_W.x() + c * v_W.y();
  auto q = [&](double x) {
    if (!std::isfinite(x)) return 0;
    return static_cast<int>(std::clamp<double>(std::round(x), -rc_limit, rc_limit));
  };
  RcCommand rc;
  rc.v = {q(-left * rc_per_m_s_xy), q(forward * rc_per_m_s_xy), q(v_W.z() * rc_per_m_s_z), 0};
  return rc;
}

Eigen::Vector3d RcMapping::ToVelocity(const RcCommand& rc) const {
  const double forward = rc.v[1] / rc_per_m_s_xy;
  const double left = -rc.v[0] / rc_per_m_s_xy;
  const double c = std::cos(heading_rad), s = std::sin(heading_rad);
  return {c * forward - s * left, s * forward + c * left, rc.v[2] / rc_per_m_s_z};
}

Eigen::Vector3d StateVelocityW(const TelloState& s, double heading_rad) {
  const double forward = s.vg_dm_s.x() / 10.0, right = s.vg_dm_s.y() / 10.0,
               down = s.vg_dm_s.z() / 10.0;
  const double c = std::cos(heading_rad), sn = std::sin(heading_rad);
  const double left = -right;
  return {c * forward - sn * left, sn * forward + c * left, -down};
}

Eigen::Vector3d StateVelocityDm(const Eigen::Vector3d& v_W, double heading_rad) {
  const double c = std::cos(heading_rad), sn = std::sin(heading_rad);
  const double forward = c * v_W.x() + sn * v_W.y();
  const double left = -sn * v_W.x() + c * v_W.y();
  return {forward * 10.0, -left * 10.0, -v_W.z() * 10.0};
}

}  // namespace cwp
