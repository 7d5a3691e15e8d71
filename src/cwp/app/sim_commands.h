#pragma once
// The simulator's subcommands (issue 3): collect, export-csv, contact-sheet,
// evaluate. Each throws cwp::Error for bad input before writing any output.
#include <filesystem>
#include <string>

namespace cwp {

struct CollectCommand {
  std::filesystem::path config, out;
  std::string scene;      ///< overrides the painting image (--scene FILE)
  bool no_images = false; ///< numeric data only
  bool quiet = false;
};
/// `cwp collect --config FILE --out DATA.h5`. The config is JSON:
///   {"collect": {CollectOptions fields, see flightdata/collect.h},
///    "camera": {"preset": "tello"|"tello_calibrated"|"paper", "width": 64, "height": 48,
///               "store_full_resolution": false},
///    "scene": {"texture": FILE, "painting_width_m": 1.8}}
/// every key optional. Ctrl-C stops after the current trajectory and leaves no
/// DATA.h5 (the writer removes DATA.h5.part).
int RunCollectCommand(const CollectCommand& c);

/// `cwp export-csv --data DATA.h5 --out D.csv`: x = p - r*, u = v_cmd.
int RunExportCsvCommand(const std::filesystem::path& data, const std::filesystem::path& out);

/// `cwp contact-sheet --data DATA.h5 --out SHEET.png [--traj K] [--frames N]`:
/// N frames evenly spaced along trajectory K.
int RunContactSheetCommand(const std::filesystem::path& data, const std::filesystem::path& out,
                           int trajectory, int frames);

struct EvaluateCommand {
  std::string controller = "pbvs";  ///< "pbvs" (true position) or "photometric" (images)
  std::string vehicle = "quadrotor";
  std::string preset = "real";
  int random_starts = 20;
  unsigned long long seed = 1;
  std::filesystem::path out;
  bool quiet = false;
};
/// `cwp evaluate --controller pbvs --out DIR`: the harness on the training grid and
/// held-out random starts; DIR/evaluation.json and DIR/evaluation.csv.
int RunEvaluateCommand(const EvaluateCommand& c);

}  // namespace cwp
