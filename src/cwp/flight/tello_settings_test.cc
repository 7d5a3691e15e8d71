#include "cwp/flight/tello_settings.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "cwp/core/error.h"

namespace cwp {
namespace {

using ::testing::HasSubstr;
using json = nlohmann::json;

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(TelloSettings, SectionsLandInTheirStructsAndWriteBackTheSameLayout) {
  const json config = json::parse(R"({"tello": {
      "link": {"drone_ip": "192.168.10.7", "reply_timeout_s": 2.5},
      "rc": {"rc_per_m_s_xy": 80},
      "safety": {"max_speed_m_s": 0.3, "geofence_half_size_m": [1, 2, 0.5]},
      "flight": {"time_limit_s": 12, "control_rate_hz": 20, "emergency_attempts": 4},
      "pose": {"source": "mocap", "mocap_port": 9100, "pad_yaw_rad": 0.5}}})");
  const TelloSettings t = ParseTelloSettings(config, "f.json");
  EXPECT_EQ(t.link.drone_ip, "192.168.10.7");
  EXPECT_EQ(t.link.reply_timeout_s, 2.5);
  EXPECT_EQ(t.flight.rc.rc_per_m_s_xy, 80);
  EXPECT_EQ(t.flight.safety.max_speed_m_s, 0.3);
  EXPECT_EQ(t.flight.safety.geofence_half_size_m, Eigen::Vector3d(1, 2, 0.5));
  EXPECT_EQ(t.time_limit_s, 12);
  EXPECT_EQ(t.flight.control_rate_hz, 20);
  EXPECT_EQ(t.flight.emergency_attempts, 4);
  EXPECT_EQ(t.pose_source, "mocap");
  EXPECT_EQ(t.mocap_port, 9100);
  EXPECT_EQ(t.flight.pad.yaw_rad, 0.5);
  // What the outputs record reads back to the same settings.
  const json written = t.ToJson();
  EXPECT_EQ(written["pose"]["source"], "mocap");
  EXPECT_EQ(written["flight"]["time_limit_s"], 12.0);
  EXPECT_EQ(ParseTelloSettings(json{{"tello", written}}, "again.json").ToJson(), written);
  // --drone replaces the configured address.
  EXPECT_EQ(ParseTelloSettings(config, "f.json", "10.0.0.2").link.drone_ip, "10.0.0.2");
}

TEST(TelloSettings, BadValuesAreOneLineNamingTheFileAndKey) {
  const auto bad = [](const char* text) {
    return ErrorOf([&] { ParseTelloSettings(json::parse(text), "f.json"); });
  };
  EXPECT_THAT(bad(R"({"tello": {"safety": {"max_speed_m_s": 9}}})"),
              HasSubstr("f.json: tello.safety.max_speed_m_s"));
  EXPECT_THAT(bad(R"({"tello": {"pose": {"source": "gps"}}})"),
              HasSubstr("tello.pose.source must be one of mocap, mission_pad, none, got 'gps'"));
  EXPECT_THAT(bad(R"({"tello": {"flight": {"emergency_attempts": 2.5}}})"),
              HasSubstr("tello.flight.emergency_attempts"));
  EXPECT_THAT(bad(R"({"tello": {"link": {"drone_port": 1}}})"), HasSubstr("drone_port"));
  EXPECT_THAT(bad(R"({"tello": {"link": {"keepalive_s": 15}}})"),
              HasSubstr("tello.link.keepalive_s"));
}

TEST(TelloSettings, EmulatorAndCollectRealSectionsAreStrict) {
  const EmulatorSettings e =
      EmulatorSettingsTable().Read(json::parse(R"({"video_fps": 15, "gop": 10, "render_scale": 1,
                      "faults": {"state_loss": 0.2, "battery_pct": 10}})"),
                                   "e.json", "emulator");
  EXPECT_EQ(e.emulator.video.fps, 15);
  EXPECT_EQ(e.emulator.video.gop, 10);
  EXPECT_EQ(e.render_scale, 1);
  EXPECT_EQ(e.emulator.faults.state_loss, 0.2);
  EXPECT_EQ(e.emulator.faults.battery_pct, 10);
  EXPECT_EQ(e.noise_sigma, 2.0);  // the default
  EXPECT_THAT(ErrorOf([] {
                EmulatorSettingsTable().Read(json::parse(R"({"faults": {"state_lost": 1}})"),
                                             "e.json", "emulator");
              }),
              HasSubstr("state_lost"));
  EXPECT_THAT(ErrorOf([] {
                EmulatorSettingsTable().Read(json::parse(R"({"render_scale": 0.01})"), "e.json",
                                             "emulator");
              }),
              HasSubstr("e.json: emulator.render_scale"));
  const CollectRealSettings c = CollectRealSettingsTable().Read(
      json::parse(R"({"max_starts": 3, "images": false})"), "c.json", "collect_real");
  EXPECT_EQ(c.max_starts, 3);
  EXPECT_FALSE(c.images);
  EXPECT_THAT(ErrorOf([] {
                CollectRealSettingsTable().Read(json::parse(R"({"reposition_time_s": 0})"),
                                                "c.json", "collect_real");
              }),
              HasSubstr("c.json: collect_real.reposition_time_s"));
}

}  // namespace
}  // namespace cwp
