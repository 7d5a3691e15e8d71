#include "cwp/tello/tello_config.h"

#include <cmath>

namespace cwp {

namespace {
constexpr int kPort = 65535;
const JsonRange kHeading = JsonRange::Closed(-2 * M_PI, 2 * M_PI);
}  // namespace

const OptionsTable<TelloLinkOptions>& TelloLinkOptionsTable() {
  static const OptionsTable<TelloLinkOptions> t = [] {
    using L = TelloLinkOptions;
    OptionsTable<L> t("tello.link");
    t.Field("drone_ip", &L::drone_ip, "the drone's address (its own Wi-Fi: 192.168.10.1)");
    t.Field("drone_command_port", &L::drone_command_port, "the drone's command port",
            JsonRange::Closed(1, kPort));
    t.Field("local_ip", &L::local_ip, "where state and video are received");
    t.Field("local_command_port", &L::local_command_port,
            "where replies come back (0: any free port)", JsonRange::Closed(0, kPort));
    t.Field("state_port", &L::state_port, "state datagrams (0: any free port)",
            JsonRange::Closed(0, kPort));
    t.Field("video_port", &L::video_port, "H.264 video (0: any free port)",
            JsonRange::Closed(0, kPort));
    t.Field("reply_timeout_s", &L::reply_timeout_s, "reply wait of ordinary commands [s]",
            JsonRange::OpenClosed(0, 60));
    t.Field("motion_timeout_s", &L::motion_timeout_s, "reply wait of takeoff and land [s]",
            JsonRange::OpenClosed(0, 120));
    t.Field("keepalive_s", &L::keepalive_s,
            "`command` is sent after this long without a send [s] (the drone lands after 15 s)",
            JsonRange::Open(0, 15));
    t.Field("state_source_port", &L::state_source_port,
            "state accepted only from drone_ip and this port (0: any port)",
            JsonRange::Closed(0, kPort));
    t.Field("video_source_port", &L::video_source_port,
            "video accepted only from drone_ip and this port (0: any port)",
            JsonRange::Closed(0, kPort));
    t.Field("late_reply_s", &L::late_reply_s, "a timed-out command's reply is owed this long [s]",
            JsonRange::Closed(0, 30));
    t.Field("duplicate_window_s", &L::duplicate_window_s,
            "quiet time after a reply before the next command [s]", JsonRange::Closed(0, 1));
    return t;
  }();
  return t;
}

const OptionsTable<RcMapping>& RcMappingTable() {
  static const OptionsTable<RcMapping> t = [] {
    OptionsTable<RcMapping> t("tello.rc");
    t.Field("rc_per_m_s_xy", &RcMapping::rc_per_m_s_xy, "rc units per m/s, lateral and forward",
            JsonRange::OpenClosed(0, 1000));
    t.Field("rc_per_m_s_z", &RcMapping::rc_per_m_s_z, "rc units per m/s, vertical",
            JsonRange::OpenClosed(0, 1000));
    t.Field("heading_rad", &RcMapping::heading_rad, "the drone's forward axis in W [rad]",
            kHeading);
    return t;
  }();
  return t;
}

const OptionsTable<SafetyOptions>& SafetyOptionsTable() {
  static const OptionsTable<SafetyOptions> t = [] {
    using S = SafetyOptions;
    OptionsTable<S> t("tello.safety");
    t.Vector3("geofence_half_size_m", &S::geofence_half_size_m,
              "half sizes of the geofence box around the hover point after takeoff [m]",
              JsonRange::OpenClosed(0, 50));
    t.Field("geofence_margin_m", &S::geofence_margin_m, "beyond the box by more: land [m]",
            JsonRange::Closed(0, 10));
    t.Field("max_speed_m_s", &S::max_speed_m_s, "speed limit of every command sent [m/s]",
            JsonRange::OpenClosed(0, 5));
    t.Field("max_output_m_s", &S::max_output_m_s,
            "a controller output faster than this is broken: hover [m/s]",
            JsonRange::OpenClosed(0, 100));
    t.Field("stale_output_s", &S::stale_output_s, "controller output older: hover [s]",
            JsonRange::OpenClosed(0, 10));
    t.Field("lost_hover_s", &S::lost_hover_s, "state or video older: hover [s]",
            JsonRange::OpenClosed(0, 10));
    t.Field("lost_land_s", &S::lost_land_s, "state or video older: land [s]",
            JsonRange::Open(0, 15));
    t.Field("min_battery_pct", &S::min_battery_pct, "battery below: land [%]",
            JsonRange::ClosedOpen(0, 100));
    t.Field("ood_threshold", &S::ood_threshold,
            "latent out-of-distribution score above: hover (1: the edge of the data)",
            JsonRange::OpenClosed(0, 1e6));
    t.Field("max_hover_s", &S::max_hover_s, "a hover longer than this: land [s]",
            JsonRange::Open(0, 15));
    return t;
  }();
  return t;
}

const OptionsTable<TelloEmulatorFaults>& TelloEmulatorFaultsTable() {
  static const OptionsTable<TelloEmulatorFaults> t = [] {
    using F = TelloEmulatorFaults;
    OptionsTable<F> t("emulator.faults");
    t.Field("state_loss", &F::state_loss, "probability of dropping a state datagram",
            JsonRange::Closed(0, 1));
    t.Field("video_loss", &F::video_loss, "probability of dropping a video datagram",
            JsonRange::Closed(0, 1));
    t.Field("delay_s", &F::delay_s, "added to every state and video datagram [s]",
            JsonRange::Closed(0, 10));
    t.Field("state_silent", &F::state_silent, "no state at all");
    t.Field("video_silent", &F::video_silent, "no video at all");
    t.Field("frozen_frame", &F::frozen_frame, "the camera repeats its last frame");
    t.Field("battery_pct", &F::battery_pct, "forces the battery level [%] (null: not forced)",
            JsonRange::Closed(0, 100));
    t.Field("ignore_commands", &F::ignore_commands, "no replies, commands not executed");
    t.Field("reply_delay_s", &F::reply_delay_s, "every reply is sent this late [s]",
            JsonRange::Closed(0, 30));
    t.Field("duplicate_replies", &F::duplicate_replies, "every reply is sent twice, 10 ms apart");
    t.Field("drop_emergencies", &F::drop_emergencies, "the next N `emergency` datagrams are lost",
            JsonRange::Closed(0, 1000000));
    t.Field("mocap_silent", &F::mocap_silent, "no motion-capture poses");
    t.Field("mocap_frozen", &F::mocap_frozen, "the motion-capture stream repeats its last packet");
    return t;
  }();
  return t;
}

const OptionsTable<TelloEmulatorOptions>& TelloEmulatorConfigTable() {
  static const OptionsTable<TelloEmulatorOptions> t = [] {
    using E = TelloEmulatorOptions;
    OptionsTable<E> t("emulator");
    t.Vector3("ground_W", &E::ground_W, "where the drone sits before takeoff, W [m]",
              JsonRange::Closed(-100, 100));
    t.Field("takeoff_height_m", &E::takeoff_height_m, "height gained by takeoff [m]",
            JsonRange::OpenClosed(0, 10));
    t.Field(
        "video_fps", [](auto& e) -> auto& { return e.video.fps; }, "video frame rate [1/s]",
        JsonRange::OpenClosed(0, 120));
    t.Field(
        "video_bitrate_kbps", [](auto& e) -> auto& { return e.video.bitrate_kbps; },
        "H.264 target bit rate [kbit/s]", JsonRange::Closed(1, 100000));
    t.Field(
        "gop", [](auto& e) -> auto& { return e.video.gop; }, "frames between keyframes",
        JsonRange::Closed(1, 10000));
    t.Field("auto_land_s", &E::auto_land_s, "lands after this long without a command [s]",
            JsonRange::OpenClosed(0, 3600));
    t.Field("battery_pct", &E::battery_pct, "battery at start [%]", JsonRange::Closed(0, 100));
    t.Field("mission_pad", &E::mission_pad, "report mission pad 1 when over it (EDU)");
    t.Vector3("pad_W", &E::pad_W, "the mission pad's origin, W [m]", JsonRange::Closed(-100, 100));
    t.Field("seed", &E::seed, "seed of the datagram losses");
    t.Sub("faults", &E::faults, TelloEmulatorFaultsTable(), "injected faults");
    return t;
  }();
  return t;
}

}  // namespace cwp
