#pragma once
// Trajectory data: samples (t, x, u) grouped by trajectory, and its CSV form.
//
// CSV format (how users bring their own logs):
//   header  traj,t,x1,...,xn[,dx1,...,dxn],u1,...,um   (n, m read from the header;
//           the optional dx columns give measured state derivatives xdot, used by
//           the continuous form of the Lyapunov program)
//   rows    one sample each; rows of one trajectory are contiguous; `traj` is any
//           label without a comma; t [s] strictly increasing within a trajectory.
// Every trajectory has at least two samples. Cells are finite decimal numbers.
#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

namespace cwp {

/// One trajectory of N samples. Row i of `x`, `u`, `xdot` is the sample at t(i).
struct Trajectory {
  std::string label;     ///< the CSV `traj` cell
  Eigen::VectorXd t;     ///< sample times [s], (N), strictly increasing
  Eigen::MatrixXd x;     ///< states, (N x n)
  Eigen::MatrixXd u;     ///< actions, (N x m); m may be 0
  Eigen::MatrixXd xdot;  ///< state derivatives, (N x n), or (0 x 0) when not measured

  int size() const { return static_cast<int>(t.size()); }
};

/// A set of trajectories of one system: state dimension n, action dimension m.
struct Dataset {
  int n = 0;              ///< state dimension
  int m = 0;              ///< action dimension
  bool has_xdot = false;  ///< every trajectory carries xdot
  std::vector<Trajectory> trajectories;

  /// Total number of samples over all trajectories.
  int num_samples() const;
  /// Number of consecutive pairs (i, i+1) within trajectories.
  int num_pairs() const;
  /// Throws cwp::Error if shapes disagree, times do not increase, a value is not
  /// finite, or a trajectory has fewer than two samples. `what` names the data.
  void Validate(const std::string& what = "dataset") const;
  /// Appends the trajectories of `other` (same n, m) to this one.
  void Append(const Dataset& other);
};

/// Reads a dataset from CSV. Throws cwp::Error with "FILE:LINE:COLUMN: what is
/// wrong" for every malformed input (see the format above).
Dataset ReadCsv(const std::filesystem::path& path);
/// Parses CSV text; `name` is used in error messages in place of a file name.
Dataset ParseCsv(const std::string& text, const std::string& name);
/// Formats a dataset as CSV (17 significant digits, round-trips exactly).
std::string FormatCsv(const Dataset& data);
/// Writes a dataset to CSV atomically (temp file + rename).
void WriteCsv(const std::filesystem::path& path, const Dataset& data);

}  // namespace cwp
