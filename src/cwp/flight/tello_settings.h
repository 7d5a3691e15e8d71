#pragma once
// The configuration of the flight commands, each section declared once
// (core/options_table.h): "tello" (link, rc, safety, flight, pose) of `cwp fly`,
// `cwp collect-real` and `cwp tello-emulator`; "collect_real"; "emulator".
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cwp/core/options_table.h"
#include "cwp/flightdata/collect.h"
#include "cwp/tello/emulator.h"
#include "cwp/tello/flight.h"
#include "cwp/tello/pose_source.h"
#include "cwp/tello/tello_link.h"

namespace cwp {

/// The "tello" section.
struct TelloSettings {
  TelloLinkOptions link;
  FlightOptions flight;  ///< with safety, rc and the mission pad
  double time_limit_s = 30.0;
  double converge_radius_m = 0.05;
  std::string pose_source = "none";  ///< mocap | mission_pad | none
  std::string mocap_ip = "0.0.0.0";
  int mocap_port = 9091;
  SenderFilter mocap_sender{"127.0.0.1", 0};  ///< the mocap bridge (others' poses are dropped)
  nlohmann::json ToJson() const;
};
const OptionsTable<TelloSettings>& TelloSettingsTable();

/// Reads and validates the "tello" section of `config` (read from `path`);
/// `drone_ip` (--drone), when not empty, replaces tello.link.drone_ip.
TelloSettings ParseTelloSettings(const nlohmann::json& config, const std::filesystem::path& path,
                                 const std::string& drone_ip = "");

/// The "collect_real" section of `cwp collect-real`.
struct CollectRealSettings {
  int max_starts = 0;                ///< 0: every start of the scenario's grid
  double reposition_radius_m = 0.1;  ///< a start counts as reached within this
  double reposition_time_s = 15.0;   ///< time to reach a start
  bool images = true;                ///< record camera frames
  bool store_full_resolution = false;
};
const OptionsTable<CollectRealSettings>& CollectRealSettingsTable();

/// The "emulator" section of `cwp tello-emulator`: the emulated drone and how
/// its camera is rendered.
struct EmulatorSettings {
  TelloEmulatorOptions emulator;
  double noise_sigma = 2.0;   ///< sensor noise of every frame [grey levels]
  double render_scale = 0.5;  ///< the scene is rendered at this fraction of the video size
};
const OptionsTable<EmulatorSettings>& EmulatorSettingsTable();

/// `config` read from `path`, or {} when `path` is empty.
nlohmann::json LoadConfigOrEmpty(const std::filesystem::path& path);
/// The "collect" section (scenario, PBVS) of a flight config; defaults when absent.
CollectOptions CollectOptionsOf(const nlohmann::json& config, const std::filesystem::path& path);

}  // namespace cwp
