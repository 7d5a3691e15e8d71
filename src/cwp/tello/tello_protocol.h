#pragma once
// The DJI Tello SDK 2.0 text protocol, without any I/O:
// the state packet parser (total: every input gives a state or an error), the
// command grammar the emulator accepts, reply classification, and the mapping
// from a velocity command in the world frame [m/s] to `rc a b c d` stick units.
//
// State packet (UDP, drone -> local port 8890, ~10 Hz): ASCII `key:value;` pairs,
// ended by "\r\n", e.g.
//   pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;templ:66;temph:68;tof:6553;h:0;bat:87;
//   baro:118.26;time:0;agx:7.00;agy:0.00;agz:-997.00;
// The EDU prefixes `mid:%d;x:%d;y:%d;z:%d;mpry:%d,%d,%d;` (mission pads). Units
// (SDK 2.0 user guide; vgx..vgz carry no unit there, dm/s by common report):
// angles [deg], vg* [dm/s], temperatures [degC], tof and h [cm], bat [%],
// baro [m], time [s] of motor-on, ag* [0.001 g], pad x, y, z [cm].
//
// rc (stick) command `rc a b c d`, each an integer in [-100, 100]: a = lateral
// (+ right), b = forward (+ forward), c = vertical (+ up), d = yaw rate (+ clockwise
// seen from above). The Tello sends no reply to rc.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace cwp {

/// One decoded state packet. Fields absent from the packet keep their defaults;
/// `has_mission_pad` tells whether the EDU fields were present.
struct TelloState {
  bool has_mission_pad = false;
  int mid = -2;                                  ///< mission pad id; -1 none seen, -2 detection off
  Eigen::Vector3d pad_xyz_cm{-200, -200, -200};  ///< drone relative to the pad [cm]
  Eigen::Vector3d mpry_deg = Eigen::Vector3d::Zero();  ///< attitude relative to the pad [deg]
  double pitch_deg = 0, roll_deg = 0, yaw_deg = 0;
  Eigen::Vector3d vg_dm_s = Eigen::Vector3d::Zero();  ///< vgx, vgy, vgz [dm/s]
  double templ_c = 0, temph_c = 0;
  double tof_cm = 0, h_cm = 0;
  double battery_pct = 0;
  double baro_m = 0;
  double motor_time_s = 0;
  Eigen::Vector3d accel_mg = Eigen::Vector3d::Zero();  ///< agx, agy, agz [0.001 g]
};

struct TelloStateParse {
  bool ok = false;
  TelloState state;
  std::string error;     ///< why the packet was rejected (empty when ok)
  int unknown_keys = 0;  ///< keys this parser does not know (ignored)
};

/// A finite decimal number spanning all of `s` (spaces and tabs around it
/// allowed; at most 32 characters; digits, sign, '.', 'e' only, so no locale,
/// "nan" or "inf" surprises). Total; false when it is not one.
bool ParseFiniteNumber(std::string_view s, double* out);

/// Parses one state packet. Total: never throws, never reads past `packet`.
/// Rejected (ok = false, `error` says why): longer than 2048 bytes, a byte that
/// is not printable ASCII (besides \r \n), a pair without ':', an empty key, a
/// known key twice, a value that is not a finite number (mpry: three of them,
/// comma separated), a value outside its plausible range, or a packet missing
/// any of pitch, roll, yaw, h, bat.
///
/// Plausible ranges (the SDK document names the fields and units, not their
/// ranges; these are physical bounds of the drone, wide enough for any flight):
///   mid [-2, 8] (-1 none, -2 detection off); pad x, y, z [-1000, 1000] cm;
///   mpry, pitch, roll, yaw [-180, 180] deg; vgx..vgz [-100, 100] dm/s (the
///   Tello flies at most 8 m/s); templ, temph [-40, 150] degC; tof [0, 10000] cm
///   (6553 reads "out of range"); h [-500, 3000] cm (relative to takeoff);
///   bat [0, 100] %; baro [-1000, 9000] m; time [0, 36000] s;
///   agx..agz [-16000, 16000] 0.001 g.
TelloStateParse ParseTelloState(std::string_view packet);

/// The packet the drone would send for `s` (EDU fields first when
/// s.has_mission_pad), ended by "\r\n". ParseTelloState inverts it (to the
/// integer rounding of the integer fields).
std::string FormatTelloState(const TelloState& s);

/// A command the drone accepts on port 8889 (the subset cwp uses).
struct TelloCommand {
  enum class Kind {
    kInvalid,
    kCommand,
    kStreamOn,
    kStreamOff,
    kTakeoff,
    kLand,
    kEmergency,
    kStop,
    kRc,
    kSetSpeed,
    kQuery
  };
  Kind kind = Kind::kInvalid;
  std::array<int, 4> rc{0, 0, 0, 0};  ///< a, b, c, d for kRc
  int speed_cm_s = 0;                 ///< for kSetSpeed
  std::string query;                  ///< e.g. "battery?" for kQuery
  std::string error;                  ///< why it is invalid (also set for a malformed rc)
};
/// Parses a command datagram. Total: never throws. Anything starting with "rc"
/// is kRc (the drone never answers rc); a malformed one has `error` set and
/// zero sticks. rc needs exactly four integers in [-100, 100]; `speed x` an
/// integer in [10, 100]; the read commands are "speed?", "battery?", "time?",
/// "wifi?", "sdk?", "sn?".
TelloCommand ParseTelloCommand(std::string_view text);

/// Reply to a command (drone -> the command's sender).
enum class TelloReply { kOk, kError, kValue, kInvalid };
/// "ok" -> kOk; "error" or "error ..." -> kError; printable text starting with a
/// digit, '-' or a letter (a query answer such as "87" or "unknown command") ->
/// kValue; anything else (empty, binary, > 256 bytes) -> kInvalid. Total.
TelloReply ClassifyTelloReply(std::string_view text);

/// The stick command `rc a b c d`.
struct RcCommand {
  std::array<int, 4> v{0, 0, 0, 0};  ///< a lateral (+right), b forward, c up, d yaw
  bool IsZero() const { return v == std::array<int, 4>{0, 0, 0, 0}; }
  std::string ToString() const;  ///< "rc a b c d"
};

/// Velocity in W [m/s] -> rc units, and back (the emulator's inverse).
///
/// The drone's forward axis points at heading `heading_rad` in W (yaw about z_W;
/// the visual-servoing scenario faces the painting, heading pi). The body-frame
/// velocity is v_B = R_z(heading)^T v_W (FLU: forward, left, up); then
///   a = round(-v_left * rc_per_m_s_xy), b = round(v_forward * rc_per_m_s_xy),
///   c = round(v_up * rc_per_m_s_z), d = 0,
/// each clamped to [-rc_limit, rc_limit].
///
/// Calibration. The defaults (100 rc units = 1 m/s on each axis) are an assumed
/// mapping, not a measurement: no drone was available to this project. Measure
/// yours: hover, send `rc 0 30 0 0` for 2 s with motion capture, divide the
/// steady speed by 30, repeat for a and c, and put the results in the config
/// ("rc": {"rc_per_m_s_xy", "rc_per_m_s_z"}).
struct RcMapping {
  double rc_per_m_s_xy = 100.0;                 ///< rc units per m/s, lateral and forward
  double rc_per_m_s_z = 100.0;                  ///< rc units per m/s, vertical
  double heading_rad = 3.14159265358979323846;  ///< forward axis in W [rad]
  int rc_limit = 100;                           ///< |a|, |b|, |c|, |d| <= rc_limit (<= 100)
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
  RcCommand ToRc(const Eigen::Vector3d& v_W) const;
  /// The velocity in W [m/s] that rc stands for (d ignored).
  Eigen::Vector3d ToVelocity(const RcCommand& rc) const;
};

/// Velocity of a state packet in W [m/s], under the convention the emulator
/// uses and cwp assumes for the drone (not verified on one): vgx forward, vgy
/// right, vgz down, in dm/s, in the frame of the drone's heading `heading_rad`.
Eigen::Vector3d StateVelocityW(const TelloState& s, double heading_rad);
/// The inverse: vgx, vgy, vgz [dm/s] of a velocity in W [m/s].
Eigen::Vector3d StateVelocityDm(const Eigen::Vector3d& v_W, double heading_rad);

}  // namespace cwp
