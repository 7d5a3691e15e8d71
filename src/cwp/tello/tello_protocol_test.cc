#include "cwp/tello/tello_protocol.h"

#include <gtest/gtest.h>

#include <random>
#include <string>

#include "cwp/core/error.h"
#include "cwp/tello/pose_source.h"

namespace cwp {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(TelloState, ParsesTheSdkExamplePacket) {
  const auto p = ParseTelloState(
      "pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;templ:66;temph:68;tof:6553;h:0;bat:87;baro:118.26;"
      "time:0;"
      "agx:7.00;agy:0.00;agz:-997.00;\r\n");
  ASSERT_TRUE(p.ok) << p.error;
  EXPECT_FALSE(p.state.has_mission_pad);
  EXPECT_EQ(p.state.battery_pct, 87);
  EXPECT_EQ(p.state.tof_cm, 6553);
  EXPECT_DOUBLE_EQ(p.state.baro_m, 118.26);
  EXPECT_DOUBLE_EQ(p.state.accel_mg.z(), -997.0);
  EXPECT_EQ(p.state.templ_c, 66);
  EXPECT_EQ(p.unknown_keys, 0);
}

TEST(TelloState, ParsesTheEduMissionPadFields) {
  const auto p = ParseTelloState(
      "mid:3;x:-12;y:40;z:95;mpry:1,-2,179;pitch:1;roll:-2;yaw:-179;vgx:3;vgy:-1;vgz:0;templ:70;"
      "temph:72;"
      "tof:102;h:90;bat:55;baro:101.02;time:21;agx:-3.00;agy:1.00;agz:-1001.00;\r\n");
  ASSERT_TRUE(p.ok) << p.error;
  EXPECT_TRUE(p.state.has_mission_pad);
  EXPECT_EQ(p.state.mid, 3);
  EXPECT_EQ(p.state.pad_xyz_cm, Eigen::Vector3d(-12, 40, 95));
  EXPECT_EQ(p.state.mpry_deg, Eigen::Vector3d(1, -2, 179));
  EXPECT_EQ(p.state.yaw_deg, -179);
  EXPECT_EQ(p.state.vg_dm_s, Eigen::Vector3d(3, -1, 0));
}

TEST(TelloState, UnknownKeysAreCountedAndIgnored) {
  const auto p = ParseTelloState("pitch:0;roll:0;yaw:0;h:10;bat:50;wifi:90;newkey:abc;");
  ASSERT_TRUE(p.ok) << p.error;
  EXPECT_EQ(p.unknown_keys, 2);
}

TEST(TelloState, RejectsMalformedPacketsWithAReason) {
  const char* bad[] = {
      "",                                            // missing keys
      "pitch:0;roll:0;yaw:0;h:10;",                  // no bat
      "pitch:0;roll:0;yaw:0;h:10;bat:x;",            // not a number
      "pitch:0;roll:0;yaw:0;h:10;bat:nan;",          // not finite (letters refused)
      "pitch:0;roll:0;yaw:0;h:10;bat:1e999;",        // overflows to inf
      "pitch:0;roll:0;yaw:0;h:10;bat:50;bat:51;",    // twice
      "pitch:0;roll:0;yaw:0;h:10;bat:50;garbage;",   // no ':'
      "pitch:0;roll:0;yaw:0;h:10;bat:50;:5;",        // empty key
      "mpry:1,2;pitch:0;roll:0;yaw:0;h:10;bat:50;",  // mpry needs three
      "pitch:0;roll:0;yaw:0;h:10;bat:50;\x01;",      // control byte
      "pitch:0;roll:0\r\nyaw:0;h:10;bat:50;",        // line break inside
  };
  for (const char* b : bad) {
    const auto p = ParseTelloState(b);
    EXPECT_FALSE(p.ok) << "accepted: " << b;
    EXPECT_FALSE(p.error.empty()) << b;
  }
  EXPECT_FALSE(ParseTelloState(std::string(3000, 'a')).ok);
  EXPECT_FALSE(ParseTelloState(std::string_view("pitch:0\0;roll:0;", 16)).ok);
}

TEST(TelloState, FormatThenParseGivesTheState) {
  TelloState s;
  s.has_mission_pad = true;
  s.mid = 1;
  s.pad_xyz_cm = {10, -20, 80};
  s.mpry_deg = {0, 1, 2};
  s.pitch_deg = -3, s.roll_deg = 4, s.yaw_deg = 170;
  s.vg_dm_s = {2, -3, 1};
  s.tof_cm = 95, s.h_cm = 85, s.battery_pct = 64, s.baro_m = 101.25, s.motor_time_s = 33;
  s.accel_mg = {1.5, -2.25, -999.75};
  const auto p = ParseTelloState(FormatTelloState(s));
  ASSERT_TRUE(p.ok) << p.error;
  EXPECT_EQ(p.state.mid, 1);
  EXPECT_EQ(p.state.pad_xyz_cm, s.pad_xyz_cm);
  EXPECT_EQ(p.state.vg_dm_s, s.vg_dm_s);
  EXPECT_EQ(p.state.battery_pct, 64);
  EXPECT_DOUBLE_EQ(p.state.baro_m, 101.25);
  EXPECT_DOUBLE_EQ(p.state.accel_mg.y(), -2.25);
}

// Fuzz: seeded random bytes, random printable text, and mutations of valid packets.
// The parser must never crash and must either accept with the required keys or
// reject with a reason.
TEST(TelloState, FuzzedPacketsNeverCrashTheParser) {
  std::mt19937_64 rng(20261216);
  const std::string valid = FormatTelloState(TelloState{});
  std::uniform_int_distribution<int> byte(0, 255), len(0, 300), pick(0, 5);
  const std::string alphabet = "pitchrolyawvgxzbtemphfdsm:;,.-0123456789 \r\n";
  long accepted = 0;
  for (int i = 0; i < 200000; ++i) {
    std::string s;
    switch (pick(rng) % 3) {
      case 0:
        for (int k = len(rng); k > 0; --k) s.push_back(static_cast<char>(byte(rng)));
        break;
      case 1:
        for (int k = len(rng); k > 0; --k) s.push_back(alphabet[byte(rng) % alphabet.size()]);
        break;
      default: {
        s = valid;
        for (int m = 1 + pick(rng); m > 0; --m) {
          const size_t at = static_cast<size_t>(byte(rng)) % (s.size() + 1);
          switch (pick(rng)) {
            case 0:
              if (at < s.size()) s.erase(at, 1);
              break;
            case 1:
              s.insert(at, 1, alphabet[byte(rng) % alphabet.size()]);
              break;
            case 2:
              if (at < s.size()) s[at] = static_cast<char>(byte(rng));
              break;
            case 3:
              s = s.substr(0, at);
              break;
            default:
              s.insert(at, s.substr(0, std::min<size_t>(at, 20)));
              break;
          }
        }
      }
    }
    const auto p = ParseTelloState(s);
    if (p.ok) {
      ++accepted;
      EXPECT_TRUE(std::isfinite(p.state.battery_pct) && std::isfinite(p.state.h_cm));
    } else {
      EXPECT_FALSE(p.error.empty());
    }
    // The other parsers see the same inputs.
    const TelloCommand c = ParseTelloCommand(s);
    if (c.kind == TelloCommand::Kind::kInvalid) {
      EXPECT_FALSE(c.error.empty());
    }
    if (c.kind == TelloCommand::Kind::kRc) {
      for (int v : c.rc) EXPECT_LE(std::abs(v), 100);
    }
    (void)ClassifyTelloReply(s);
    std::string err;
    if (!ParsePosePacket(s, &err)) {
      EXPECT_FALSE(err.empty());
    }
  }
  EXPECT_GT(accepted, 1000);  // mutations of valid packets are often still valid
}

TEST(TelloCommand, ParsesTheCommandsCwpSends) {
  using K = TelloCommand::Kind;
  EXPECT_EQ(ParseTelloCommand("command").kind, K::kCommand);
  EXPECT_EQ(ParseTelloCommand("streamon").kind, K::kStreamOn);
  EXPECT_EQ(ParseTelloCommand("takeoff\r\n").kind, K::kTakeoff);
  EXPECT_EQ(ParseTelloCommand("land").kind, K::kLand);
  EXPECT_EQ(ParseTelloCommand("emergency").kind, K::kEmergency);
  EXPECT_EQ(ParseTelloCommand("battery?").kind, K::kQuery);
  const TelloCommand rc = ParseTelloCommand("rc -10 20 -30 100");
  ASSERT_EQ(rc.kind, K::kRc);
  EXPECT_EQ(rc.rc, (std::array<int, 4>{-10, 20, -30, 100}));
  EXPECT_TRUE(rc.error.empty());
  // A malformed rc is still rc (the drone never answers rc), with its error and
  // the sticks at zero.
  for (const char* bad :
       {"rc", "rc 1 2 3", "rc 1 2 3 101", "rc a b c d", "rc 1.5 0 0 0", "rc 1 2 3 4 5"}) {
    const TelloCommand c = ParseTelloCommand(bad);
    EXPECT_EQ(c.kind, K::kRc) << bad;
    EXPECT_FALSE(c.error.empty()) << bad;
    EXPECT_EQ(c.rc, (std::array<int, 4>{0, 0, 0, 0})) << bad;
  }
  for (const char* bad : {"fly", "speed 5", "speed 101", "speed x", "wifi"})
    EXPECT_EQ(ParseTelloCommand(bad).kind, K::kInvalid) << bad;
  EXPECT_EQ(ParseTelloCommand("stop").kind, K::kStop);
  const TelloCommand sp = ParseTelloCommand("speed 60");
  ASSERT_EQ(sp.kind, K::kSetSpeed);
  EXPECT_EQ(sp.speed_cm_s, 60);
  for (const char* q : {"speed?", "battery?", "time?", "wifi?", "sdk?", "sn?"}) {
    const TelloCommand c = ParseTelloCommand(q);
    EXPECT_EQ(c.kind, K::kQuery) << q;
    EXPECT_EQ(c.query, q);
  }
  EXPECT_EQ((RcCommand{{1, -2, 3, 0}}.ToString()), "rc 1 -2 3 0");
}

TEST(TelloState, AbsurdValuesAreRejectedWithTheirRange) {
  const std::string ok =
      "pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;templ:66;temph:68;tof:6553;h:0;bat:87;"
      "baro:118.26;time:0;agx:7.00;agy:0.00;agz:-997.00;\r\n";
  ASSERT_TRUE(ParseTelloState(ok).ok);
  auto with = [&](const std::string& key, const std::string& value) {
    std::string p = ok;
    const std::size_t at = p.rfind(";" + key + ":") == std::string::npos
                               ? p.find(key + ":")
                               : p.rfind(";" + key + ":") + 1;
    const std::size_t end = p.find(';', at);
    return p.replace(at, end - at, key + ":" + value);
  };
  const TelloStateParse bat = ParseTelloState(with("bat", "255"));
  EXPECT_FALSE(bat.ok);
  EXPECT_EQ(bat.error, "value of 'bat' 255 outside its plausible range [0, 100]");
  const TelloStateParse h = ParseTelloState(with("h", "-1000"));
  EXPECT_FALSE(h.ok);
  EXPECT_EQ(h.error, "value of 'h' -1000 outside its plausible range [-500, 3000]");
  EXPECT_FALSE(ParseTelloState(with("vgx", "1e6")).ok);
  EXPECT_FALSE(ParseTelloState(with("yaw", "720")).ok);
  EXPECT_FALSE(ParseTelloState(with("bat", "-1")).ok);
  EXPECT_FALSE(ParseTelloState("mid:99;x:0;y:0;z:0;mpry:0,0,0;" + ok).ok);
  EXPECT_FALSE(ParseTelloState("mid:1;x:0;y:0;z:0;mpry:0,0,400;" + ok).ok);
  // The edges are plausible.
  EXPECT_TRUE(ParseTelloState(with("bat", "100")).ok);
  EXPECT_TRUE(ParseTelloState(with("h", "-500")).ok);
  EXPECT_TRUE(ParseTelloState(with("tof", "10000")).ok);
}

TEST(TelloReply, ClassifiesReplies) {
  EXPECT_EQ(ClassifyTelloReply("ok"), TelloReply::kOk);
  EXPECT_EQ(ClassifyTelloReply("ok\r\n"), TelloReply::kOk);
  EXPECT_EQ(ClassifyTelloReply("error"), TelloReply::kError);
  EXPECT_EQ(ClassifyTelloReply("error Motor stop"), TelloReply::kError);
  EXPECT_EQ(ClassifyTelloReply("87"), TelloReply::kValue);
  EXPECT_EQ(ClassifyTelloReply(""), TelloReply::kInvalid);
  EXPECT_EQ(ClassifyTelloReply(std::string("\xff\xfe", 2)), TelloReply::kInvalid);
}

TEST(RcMapping, FacingThePaintingForwardIsMinusX) {
  RcMapping m;  // heading pi, 100 rc per m/s
  // Forward (towards the painting, -x_W) at 0.3 m/s: b = 30.
  EXPECT_EQ(m.ToRc({-0.3, 0, 0}).v, (std::array<int, 4>{0, 30, 0, 0}));
  // The drone's right is +y_W when it faces -x_W.
  EXPECT_EQ(m.ToRc({0, 0.2, 0}).v, (std::array<int, 4>{20, 0, 0, 0}));
  EXPECT_EQ(m.ToRc({0, 0, -0.45}).v, (std::array<int, 4>{0, 0, -45, 0}));
  // Saturation and non-finite input.
  EXPECT_EQ(m.ToRc({-5, 0, 0}).v[1], 100);
  EXPECT_TRUE(m.ToRc({NAN, 0, 0}).IsZero());
  m.rc_limit = 40;
  EXPECT_EQ(m.ToRc({0, 0, 1}).v[2], 40);
}

TEST(RcMapping, VelocityRoundTripAtAnyHeading) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-0.8, 0.8), h(-kPi, kPi);
  for (int i = 0; i < 1000; ++i) {
    RcMapping m;
    m.heading_rad = h(rng);
    m.rc_per_m_s_xy = 80;
    m.rc_per_m_s_z = 120;
    const Eigen::Vector3d v(u(rng), u(rng), u(rng));
    const Eigen::Vector3d back = m.ToVelocity(m.ToRc(v));
    EXPECT_LT((back - v).cwiseAbs().maxCoeff(), 0.5 / 80 * 1.5) << v.transpose();
    // The state's velocity convention round-trips too.
    TelloState s;
    s.vg_dm_s = StateVelocityDm(v, m.heading_rad);
    EXPECT_LT((StateVelocityW(s, m.heading_rad) - v).norm(), 1e-12);
  }
  RcMapping bad;
  bad.rc_per_m_s_xy = 0;
  EXPECT_THROW(bad.Validate(), Error);
}

TEST(PosePacket, ParsesTheDocumentedFormat) {
  std::string err;
  auto p = ParsePosePacket("cwp-pose 1 12.5 1.5 -0.25 1.4\n", &err);
  ASSERT_TRUE(p) << err;
  EXPECT_EQ(p->p_W, Eigen::Vector3d(1.5, -0.25, 1.4));
  EXPECT_FALSE(p->q_WB);
  p = ParsePosePacket(
      FormatPosePacket(3.0, {1, 2, 3},
                       Eigen::Quaterniond(Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitZ()))),
      &err);
  ASSERT_TRUE(p) << err;
  ASSERT_TRUE(p->q_WB);
  EXPECT_NEAR(std::abs(p->q_WB->z()), 1.0, 1e-6);
  for (const char* bad :
       {"cwp-pose 2 0 0 0 0", "pose 1 0 0 0 0", "cwp-pose 1 0 0 0", "cwp-pose 1 0 0 0 x",
        "cwp-pose 1 0 0 0 0 2 0 0 0", "cwp-pose 1 0 0 0 0 1 0 0"}) {
    EXPECT_FALSE(ParsePosePacket(bad, &err)) << bad;
    EXPECT_FALSE(err.empty());
  }
}

TEST(MissionPad, PositionFromThePadFields) {
  TelloState s;
  s.has_mission_pad = true;
  s.mid = 2;
  s.pad_xyz_cm = {50, -20, 100};
  MissionPad pad;
  pad.origin_W = {1.5, 0, 0.2};
  pad.yaw_rad = kPi / 2;
  const auto p = MissionPadPosition(s, pad);
  ASSERT_TRUE(p);
  EXPECT_LT((*p - Eigen::Vector3d(1.5 + 0.2, 0.5, 1.2)).norm(), 1e-12);
  s.mid = -1;
  EXPECT_FALSE(MissionPadPosition(s, pad));
}

}  // namespace
}  // namespace cwp
