#pragma once
// `cwp log` and `cwp compare`: exploratory logs of the built-in systems, and a
// learned policy flown beside c_0, its behaviour clone and the LQR optimum.
#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <string>

namespace cwp {

struct LogCommand {
  std::string system;  ///< linear | pendulum | multicopter
  std::filesystem::path
      out;  ///< directory: log.csv (the trajectories), log.json (the configuration)
  std::filesystem::path policy;      ///< log this learned policy instead of c_0 (optional)
  std::string exploration = "held";  ///< proportional | white | held | ou
  double noise = 0.1;                ///< exploration level (relative to the action bound)
  double hold_s = 0.5, tau_s = 0.5;
  int grid = 25;
  double horizon_s = 0, sample_period_s = 0;  ///< 0: the system's defaults
  std::uint64_t seed = 1;
  bool quiet = false;
};
/// Flies c_0 (or --policy) plus exploration noise from the system's training
/// grid and writes the log as CSV. Returns 0.
int RunLogCommand(const LogCommand& c);

struct CompareCommand {
  std::string system;
  std::filesystem::path
      policy;                 ///< a `cwp learn` directory (policy, initial_policy/, dfunction.json)
  std::filesystem::path out;  ///< DIR/compare.json
  int starts = 50;
  std::uint64_t seed = 7;
  double extrapolation = 1.25;  ///< held-out starts on the boundary of the box scaled by this
  double horizon_s = 0;         ///< 0: the system's default
  bool quiet = false;
};
/// Flies c_0, the behaviour clone, the learned policy and the LQR optimum
/// (J = int |x|^2 + |u|^2 dt on the linearization) from held-out starts inside
/// the training box and outside it; checks the learned D against the truth.
int RunCompareCommand(const CompareCommand& c);

}  // namespace cwp
