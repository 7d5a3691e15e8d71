#pragma once
// Evaluation harness: runs any velocity controller in closed
// loop on a simulated vehicle from the scenario's training grid and from held-out
// random starts in the same box, and summarises every run.
//
// Closed loop (one run). The control period is dt = 1 / control_rate_hz. At step
// k = 0, 1, ..., with t_k = k dt:
//   1. the observation is formed from the current vehicle state (the camera frame
//      render_fn(state), empty when render_fn is empty; the true state, for
//      baselines only — learned image controllers must not read it);
//   2. v_cmd = controller(observation) [m/s, W]; a non-finite command throws;
//   3. the vehicle advances by dt holding v_cmd, reaching the state at t_{k+1}.
// The loop ends at the time limit (t = time_limit_s, i.e. round(time_limit_s /
// dt) steps), when stop_on_converge as soon as the run has converged, or when
// the vehicle has DIVERGED: ||p - r*|| > max(divergence_factor ||start - r*||,
// divergence_min_m) (it has left the flight area; a real flight would have hit
// the wall or the geofence), which ends it unconverged.
//
// Convergence criterion. Let e_k = ||p(t_k) - r*|| be the position error at the
// sample times (t_0 = start, up to the last state reached). The run has
// CONVERGED iff there is a sample time t_c with e_k <= converge_radius_m for
// every sample t_k in [t_c, t_c + converge_hold_s] and t_c + converge_hold_s <=
// time_limit_s. The time to converge is the smallest such t_c: the first entry
// into the radius after which the vehicle stays inside for the hold time.
// (With stop_on_converge = false the run continues to the time limit; a later
// exit from the radius does not undo convergence, the final error shows it.)
//
// Determinism. The starts (grid, then RandomStarts(scenario, random_starts,
// seed)) and every random source of the vehicle (the quadrotor of run i gets the
// seed Mix(seed, i); QuadrotorOptions::seed is ignored) derive from `seed`, and
// each run gets a fresh controller from the factory, so the same options,
// controller and renderer give identical results and identical output files —
// also with several threads.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "cwp/core/image.h"
#include "cwp/sim/scenario.h"
#include "cwp/sim/vehicle.h"

namespace cwp {

/// What a controller sees at one control step.
struct Observation {
  double t = 0.0;           ///< time since the start of the run [s]
  GrayImage image;          ///< camera frame of the current state; empty when no camera
  VehicleState true_state;  ///< ground truth, for baselines (PBVS) only
  /// Optional output channel: a controller may store its internal state here
  /// (the latent controllers write e = s(I) - s(I*)); the harness records it with
  /// the trajectory sample of this step. Null when nothing is recorded.
  Eigen::VectorXd* feature = nullptr;
};

/// A controller: observation -> commanded velocity in W [m/s]. It may keep state.
using VelocityController = std::function<Eigen::Vector3d(const Observation&)>;
/// Creates a fresh controller instance; called once per run so runs are independent.
using ControllerFactory = std::function<VelocityController()>;

struct EvaluationOptions {
  ScenarioOptions scenario = ScenarioOptions::RealFlight();
  std::string vehicle = "kinematic";  ///< "kinematic" | "quadrotor"
  QuadrotorParams quadrotor_params = QuadrotorParams::Quad450();
  QuadrotorOptions quadrotor_options;  ///< its seed is replaced per run (see above)
  double control_rate_hz = 30.0;       ///< controller (and camera) rate
  double time_limit_s = 30.0;
  double converge_radius_m = 0.05;
  double converge_hold_s = 2.0;
  bool grid_starts = true;  ///< run the scenario's training grid
  int random_starts = 20;   ///< held-out starts (in addition to the grid)
  /// Extrapolation starts: outside the training box, inside the box scaled by
  /// extrapolation_scale (ExtrapolationStarts), after the random starts.
  int extrapolation_starts = 0;
  double extrapolation_scale = 1.5;
  /// The metric-learning visual-servoing rule, judged at the end of the run:
  /// converged_relative iff final error <= max(relative_fraction |start - r*|,
  /// relative_floor_m). With stop_on_converge = false and time_limit_s the
  /// horizon, every controller is judged at the same time.
  double relative_fraction = 0.1;
  double relative_floor_m = 0.01;
  std::uint64_t seed = 1;
  bool stop_on_converge = true;    ///< end a run once it has converged
  double divergence_factor = 3.0;  ///< see "diverged" above; 0 disables the check
  double divergence_min_m = 1.0;   ///< [m]
  int trajectory_stride = 3;       ///< record every n-th step (0: none); the last state always
  int threads = 1;  ///< runs in parallel (factory and render_fn must then be thread-safe)
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

template <class S>
class OptionsTable;  // core/options_table.h
/// Every field of EvaluationOptions, declared once: the range checks of
/// Validate, the "options" block of evaluation.json and docs/config-reference.md.
const OptionsTable<EvaluationOptions>& EvaluationOptionsTable();

struct TrajectorySample {
  double t = 0.0;                               ///< [s]
  Eigen::Vector3d p = Eigen::Vector3d::Zero();  ///< position at t [m]
  Eigen::Vector3d v_cmd =
      Eigen::Vector3d::Zero();  ///< command issued at t [m/s] (zero at the final state)
  Eigen::VectorXd
      feature;  ///< what the controller stored in Observation::feature at t (empty: nothing)
};

struct RunResult {
  int index = 0;                                    ///< position in EvaluationSummary::runs
  std::string start_set;                            ///< "grid" | "random" | "extrapolation"
  int start_index = 0;                              ///< index within its start set
  Eigen::Vector3d start = Eigen::Vector3d::Zero();  ///< [m], W
  double final_error_m = 0.0;                       ///< ||p - r*|| at the end of the run
  bool converged = false;
  bool converged_relative = false;   ///< final error within the relative rule (options)
  double time_to_converge_s = -1.0;  ///< t_c (see the criterion); -1 when not converged
  double duration_s = 0.0;           ///< simulated time of the run
  double path_length_m = 0.0;        ///< sum of ||p_{k+1} - p_k|| over control steps
  double straight_line_m = 0.0;      ///< ||start - r*||
  double path_ratio = 0.0;           ///< path_length / straight_line (NaN if straight_line is 0)
  double max_command_m_s = 0.0;      ///< max ||v_cmd||
  int steps = 0;                     ///< control steps executed
  bool diverged = false;             ///< ended early: left the flight area (see the header comment)
  std::vector<TrajectorySample> trajectory;
};

/// Aggregates of a set of runs. Medians of an even count average the middle two.
struct SetSummary {
  std::string set;  ///< "grid" | "random" | "extrapolation" | "overall"
  int runs = 0;
  int converged = 0;
  int converged_relative = 0;  ///< by the relative rule
  double relative_convergence_rate = 0.0;
  int diverged = 0;
  double convergence_rate = 0.0;  ///< converged / runs (NaN if no runs)
  double median_final_error_m = 0.0;
  double mean_final_error_m = 0.0;
  double max_final_error_m = 0.0;
  double median_time_to_converge_s = 0.0;  ///< over converged runs; NaN if none
  double median_path_ratio = 0.0;          ///< over all runs
};

struct EvaluationSummary {
  std::string name;          ///< controller name
  std::string vehicle_name;  ///< Vehicle::name()
  EvaluationOptions options;
  /// The camera / scene / stream configuration as JSON text (set by the caller;
  /// written into the JSON output as "camera"; empty: null).
  std::string camera_json;
  Eigen::Vector3d r_star = Eigen::Vector3d::Zero();
  std::vector<RunResult> runs;  ///< grid starts first, then random starts
  SetSummary grid, random, extrapolation, overall;
};

/// Runs one closed-loop episode from `start` (fields index/start_set/start_index
/// are left for the caller). `run_seed` seeds the vehicle's random sources.
RunResult RunEpisode(const EvaluationOptions& options, const VelocityController& controller,
                     const RenderFn& render_fn, const Eigen::Vector3d& start,
                     std::uint64_t run_seed);

/// Makes the camera of run `run_index` (seeded with `run_seed`): a fresh RenderFn
/// per run, so stateful camera streams (latency, frame drops) restart with the run.
/// Must be thread-safe when EvaluationOptions::threads > 1.
using CameraFactory = std::function<RenderFn(int run_index, std::uint64_t run_seed)>;

/// Called after each run with the number of runs done and the total (from one
/// thread at a time, in completion order).
using EvaluationProgress = std::function<void(int done, int total)>;

/// The runs one process of a distributed evaluation flies: run i when
/// i % size == rank (round robin, so every process gets grid, random and
/// extrapolation starts alike). One process: every run.
struct EvaluationShard {
  int rank = 0, size = 1;
  bool Owns(int run_index) const { return run_index % size == rank; }
};

/// Runs the training grid and the held-out random starts; see the header comment.
EvaluationSummary Evaluate(const EvaluationOptions& options,
                           const ControllerFactory& controller_factory, const RenderFn& render_fn,
                           const std::string& name, const EvaluationProgress& progress = {});
/// The same with one camera per run from `camera_factory` (empty: no camera).
/// With a `shard` of several processes only its runs are flown: the others keep
/// their start (index, start_set, start_index, start) and 0 steps, and the set
/// summaries are left empty; MergeShardRuns joins the processes' runs and
/// summarizes them.
EvaluationSummary EvaluateWithCameras(const EvaluationOptions& options,
                                      const ControllerFactory& controller_factory,
                                      const CameraFactory& camera_factory, const std::string& name,
                                      const EvaluationProgress& progress = {},
                                      const EvaluationShard& shard = {});

/// Aggregates runs (any subset) under the label `set`.
SetSummary Summarize(const std::vector<RunResult>& runs, const std::string& set);
/// Sets grid, random, extrapolation and overall from summary->runs.
void SummarizeSets(EvaluationSummary* summary);

/// The runs of `shard` as JSON text (every field, trajectories included; doubles
/// round-trip exactly): what a process of a distributed evaluation sends rank 0.
std::string ShardRunsJsonString(const EvaluationSummary& summary, const EvaluationShard& shard);
/// Puts the runs of ShardRunsJsonString(_, shard) text into summary->runs (each
/// at its index) and recomputes the set summaries. Throws cwp::Error naming
/// `what` when the text is not such runs or a run is not shard's or out of range.
void MergeShardRuns(const std::string& text, const EvaluationShard& shard, const std::string& what,
                    EvaluationSummary* summary);

/// The per-run seed of run i: a SplitMix64 mix of (seed, i).
std::uint64_t RunSeed(std::uint64_t seed, int run_index);

/// JSON: name, vehicle, r*, options (with seed), aggregates and every run with its
/// trajectory. Written atomically. NaN values appear as null.
void WriteEvaluationJson(const std::filesystem::path& path, const EvaluationSummary& summary);
/// CSV: a header line and one row per run (no trajectories). Written atomically.
void WriteEvaluationCsv(const std::filesystem::path& path, const EvaluationSummary& summary);
/// The strings the two writers produce.
std::string EvaluationJsonString(const EvaluationSummary& summary);
std::string EvaluationCsvString(const EvaluationSummary& summary);

/// Baseline c_0: PBVS on the true position, v = PbvsCommand(p_true, r*, options).
ControllerFactory MakePbvsController(const Eigen::Vector3d& r_star,
                                     const PbvsOptions& options = {});

}  // namespace cwp
