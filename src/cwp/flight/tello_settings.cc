#include "cwp/flight/tello_settings.h"

#include <cmath>

#include "cwp/core/error.h"
#include "cwp/pipeline/camera_setup.h"
#include "cwp/tello/tello_config.h"
#include "cwp/tello/udp.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// "tello.flight": fields of the flight and of the settings themselves.
const OptionsTable<TelloSettings>& TelloFlightTable() {
  static const OptionsTable<TelloSettings> t = [] {
    using T = TelloSettings;
    OptionsTable<T> t("tello.flight");
    t.Field(
        "control_rate_hz", [](auto& s) -> auto& { return s.flight.control_rate_hz; },
        "controller calls per second [1/s]", JsonRange::OpenClosed(0, 100));
    t.Field("time_limit_s", &T::time_limit_s, "time of a servo segment [s]",
            JsonRange::OpenClosed(0, 1800));
    t.Field(
        "converge_hold_s", [](auto& s) -> auto& { return s.flight.converge_hold_s; },
        "converged outputs this long in a row end a segment [s]", JsonRange::Closed(0, 600));
    t.Field("converge_radius_m", &T::converge_radius_m,
            "converged within this of r* [m] (by motion capture, or its latent image)",
            JsonRange::OpenClosed(0, 10));
    t.Field(
        "first_frame_timeout_s", [](auto& s) -> auto& { return s.flight.first_frame_timeout_s; },
        "wait for the first video frame after streamon [s]", JsonRange::OpenClosed(0, 120));
    t.Field(
        "frozen_frame_mad", [](auto& s) -> auto& { return s.flight.frozen_frame_mad; },
        "mean absolute difference below which frames count as frozen (0: off)",
        JsonRange::Closed(0, 255));
    t.Field(
        "watchdog_rate_hz", [](auto& s) -> auto& { return s.flight.watchdog_rate_hz; },
        "watchdog ticks per second (each sends rc while flying) [1/s]", JsonRange::Closed(5, 100));
    t.Field(
        "emergency_attempts", [](auto& s) -> auto& { return s.flight.emergency_attempts; },
        "`emergency` sent until confirmed, at most this often", JsonRange::Closed(1, 100));
    t.Field(
        "emergency_reply_s", [](auto& s) -> auto& { return s.flight.emergency_reply_s; },
        "wait for each `emergency` reply [s]", JsonRange::OpenClosed(0, 2));
    return t;
  }();
  return t;
}

// "tello.pose": where positions come from.
const OptionsTable<TelloSettings>& TelloPoseTable() {
  static const OptionsTable<TelloSettings> t = [] {
    using T = TelloSettings;
    OptionsTable<T> t("tello.pose");
    t.Choice("source", &T::pose_source, {"mocap", "mission_pad", "none"},
             "positions from motion capture, the EDU's mission pad, or none (images only)");
    t.Field("mocap_ip", &T::mocap_ip, "where motion-capture poses are received");
    t.Field("mocap_port", &T::mocap_port, "their UDP port", JsonRange::Closed(1, 65535));
    t.Field(
        "mocap_sender_ip", [](auto& s) -> auto& { return s.mocap_sender.ip; },
        "poses are accepted only from this address");
    t.Field(
        "mocap_sender_port", [](auto& s) -> auto& { return s.mocap_sender.port; },
        "and this port (0: any)", JsonRange::Closed(0, 65535));
    t.Vector3(
        "pad_origin_W", [](auto& s) -> auto& { return s.flight.pad.origin_W; },
        "the mission pad's origin, W [m]", JsonRange::Closed(-100, 100));
    t.Field(
        "pad_yaw_rad", [](auto& s) -> auto& { return s.flight.pad.yaw_rad; },
        "rotation of the pad's axes about z_W [rad]", JsonRange::Closed(-2 * M_PI, 2 * M_PI));
    return t;
  }();
  return t;
}

const auto kSelf = [](auto& s) -> auto& { return s; };

}  // namespace

const OptionsTable<TelloSettings>& TelloSettingsTable() {
  static const OptionsTable<TelloSettings> t = [] {
    OptionsTable<TelloSettings> t("tello");
    t.Sub("link", &TelloSettings::link, TelloLinkOptionsTable(), "the link to the drone");
    t.Sub(
        "rc", [](auto& s) -> auto& { return s.flight.rc; }, RcMappingTable(),
        "velocity -> rc command");
    t.Sub(
        "safety", [](auto& s) -> auto& { return s.flight.safety; }, SafetyOptionsTable(),
        "the safety layer");
    t.Sub("flight", kSelf, TelloFlightTable(), "the flight");
    t.Sub("pose", kSelf, TelloPoseTable(), "positions");
    return t;
  }();
  return t;
}

json TelloSettings::ToJson() const { return TelloSettingsTable().Write(*this); }

TelloSettings ParseTelloSettings(const json& config, const fs::path& path,
                                 const std::string& drone_ip) {
  const json tello = config.is_object() ? config.value("tello", json::object()) : json::object();
  TelloSettings t = TelloSettingsTable().Read(tello, path.string(), "tello");
  if (!drone_ip.empty()) {
    ValidateEndpoint("--drone", drone_ip, 0);
    t.link.drone_ip = drone_ip;
  }
  try {
    t.link.Validate();
    t.flight.Validate();
    if (t.pose_source == "mocap") {
      ValidateEndpoint("tello.pose.mocap", t.mocap_ip, t.mocap_port);
      ValidateEndpoint("tello.pose.mocap_sender", t.mocap_sender.ip, t.mocap_sender.port);
    }
  } catch (const Error& e) {
    throw Error((path.empty() ? std::string("config") : path.string()) + ": " + e.what());
  }
  return t;
}

const OptionsTable<CollectRealSettings>& CollectRealSettingsTable() {
  static const OptionsTable<CollectRealSettings> t = [] {
    using C = CollectRealSettings;
    OptionsTable<C> t("collect_real");
    t.Field("max_starts", &C::max_starts, "starts flown (0: every start of the scenario's grid)",
            JsonRange::Closed(0, kMaxGridPoints));
    t.Field("reposition_radius_m", &C::reposition_radius_m,
            "a start counts as reached within this [m]", JsonRange::OpenClosed(0, 10));
    t.Field("reposition_time_s", &C::reposition_time_s, "time to reach a start [s]",
            JsonRange::OpenClosed(0, 600));
    t.Field("images", &C::images, "record camera frames");
    t.Field("store_full_resolution", &C::store_full_resolution,
            "also record the decoded full-resolution frames");
    return t;
  }();
  return t;
}

const OptionsTable<EmulatorSettings>& EmulatorSettingsTable() {
  static const OptionsTable<EmulatorSettings> t = [] {
    using E = EmulatorSettings;
    OptionsTable<E> t("emulator");
    t.Inline(&E::emulator, TelloEmulatorConfigTable());
    t.Field("noise_sigma", &E::noise_sigma, "sensor noise of every frame [grey levels]",
            JsonRange::ClosedOpen(0, 50));
    t.Field("render_scale", &E::render_scale,
            "the scene is rendered at this fraction of the video size and enlarged",
            JsonRange::OpenClosed(0.05, 1));
    return t;
  }();
  return t;
}

json LoadConfigOrEmpty(const fs::path& path) {
  return path.empty() ? json::object() : ParseConfig(path);
}

CollectOptions CollectOptionsOf(const json& config, const fs::path& path) {
  if (!config.contains("collect")) return {};
  try {
    return CollectOptionsFromJson(config["collect"]);
  } catch (const Error& e) {
    throw Error((path.empty() ? std::string("config") : path.string()) + ": " + e.what());
  }
}

}  // namespace cwp
