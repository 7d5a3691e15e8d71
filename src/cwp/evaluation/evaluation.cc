#include "cwp/evaluation/evaluation.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <iomanip>
#include <limits>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <numeric>
#include <sstream>
#include <thread>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/hash.h"
#include "cwp/core/options_table.h"
#include "cwp/sim/sim_json.h"

namespace cwp {

using json = nlohmann::json;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

int TotalSteps(const EvaluationOptions& o) {
  return std::max(1, static_cast<int>(std::llround(o.time_limit_s * o.control_rate_hz)));
}

std::unique_ptr<Vehicle> MakeVehicle(const EvaluationOptions& o, std::uint64_t run_seed) {
  // The vehicle faces the painting (the camera looks at it).
  return MakeVehicle(o.vehicle, o.quadrotor_params, o.quadrotor_options, kFacingPaintingYaw,
                     run_seed);
}

double Median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

json Vec(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

// The options that made the results: the quadrotor's only when it flew (not its
// seed, replaced per run by RunSeed, nor its heading: it faces the painting), and
// not the thread count, which changes no result.
json OptionsJson(const EvaluationOptions& o) {
  json j = EvaluationOptionsTable().Write(o);
  j.erase("threads");
  if (o.vehicle != "quadrotor") {
    j.erase("quadrotor_params");
    j.erase("quadrotor_options");
  } else {
    j["quadrotor_options"].erase("seed");
    j["quadrotor_options"].erase("yaw_rad");
  }
  return j;
}

json SetJson(const SetSummary& s) {
  return {{"set", s.set},
          {"runs", s.runs},
          {"converged", s.converged},
          {"converged_relative", s.converged_relative},
          {"diverged", s.diverged},
          {"convergence_rate", s.convergence_rate},
          {"relative_convergence_rate", s.relative_convergence_rate},
          {"median_final_error_m", s.median_final_error_m},
          {"mean_final_error_m", s.mean_final_error_m},
          {"max_final_error_m", s.max_final_error_m},
          {"median_time_to_converge_s", s.median_time_to_converge_s},
          {"median_path_ratio", s.median_path_ratio}};
}

json RunJson(const RunResult& r) {
  json traj = json::object();
  json t = json::array(), p = json::array(), v = json::array(), e = json::array();
  bool any_feature = false;
  for (const auto& s : r.trajectory) {
    t.push_back(s.t);
    p.push_back(Vec(s.p));
    v.push_back(Vec(s.v_cmd));
    e.push_back(std::vector<double>(s.feature.data(), s.feature.data() + s.feature.size()));
    any_feature = any_feature || s.feature.size() > 0;
  }
  traj["t"] = std::move(t);
  traj["p"] = std::move(p);
  traj["v_cmd"] = std::move(v);
  // The controllers' recorded state (latent e), aligned with t; [] where none.
  if (any_feature) traj["feature"] = std::move(e);
  return {{"index", r.index},
          {"start_set", r.start_set},
          {"start_index", r.start_index},
          {"start", Vec(r.start)},
          {"final_error_m", r.final_error_m},
          {"converged", r.converged},
          {"converged_relative", r.converged_relative},
          {"time_to_converge_s", r.converged ? json(r.time_to_converge_s) : json(nullptr)},
          {"duration_s", r.duration_s},
          {"path_length_m", r.path_length_m},
          {"straight_line_m", r.straight_line_m},
          {"path_ratio", r.path_ratio},
          {"max_command_m_s", r.max_command_m_s},
          {"steps", r.steps},
          {"diverged", r.diverged},
          {"trajectory", std::move(traj)}};
}

double NumberOrNaN(const json& j) { return j.is_null() ? kNaN : j.get<double>(); }

Eigen::Vector3d Vec3(const json& j) {
  CWP_THROW_IF(!j.is_array() || j.size() != 3, "a 3-vector is ", j.dump());
  return {NumberOrNaN(j[0]), NumberOrNaN(j[1]), NumberOrNaN(j[2])};
}

// RunJson's inverse.
RunResult RunFromJson(const json& j) {
  RunResult r;
  r.index = j.at("index").get<int>();
  r.start_set = j.at("start_set").get<std::string>();
  r.start_index = j.at("start_index").get<int>();
  r.start = Vec3(j.at("start"));
  r.final_error_m = NumberOrNaN(j.at("final_error_m"));
  r.converged = j.at("converged").get<bool>();
  r.converged_relative = j.at("converged_relative").get<bool>();
  r.time_to_converge_s = r.converged ? NumberOrNaN(j.at("time_to_converge_s")) : -1.0;
  r.duration_s = NumberOrNaN(j.at("duration_s"));
  r.path_length_m = NumberOrNaN(j.at("path_length_m"));
  r.straight_line_m = NumberOrNaN(j.at("straight_line_m"));
  r.path_ratio = NumberOrNaN(j.at("path_ratio"));
  r.max_command_m_s = NumberOrNaN(j.at("max_command_m_s"));
  r.steps = j.at("steps").get<int>();
  r.diverged = j.at("diverged").get<bool>();
  const json& traj = j.at("trajectory");
  const json& t = traj.at("t");
  const json* feature = traj.contains("feature") ? &traj.at("feature") : nullptr;
  CWP_THROW_IF(traj.at("p").size() != t.size() || traj.at("v_cmd").size() != t.size() ||
                   (feature && feature->size() != t.size()),
               "run ", r.index, "'s trajectory has columns of different lengths");
  r.trajectory.resize(t.size());
  for (size_t k = 0; k < t.size(); ++k) {
    TrajectorySample& s = r.trajectory[k];
    s.t = t[k].get<double>();
    s.p = Vec3(traj.at("p")[k]);
    s.v_cmd = Vec3(traj.at("v_cmd")[k]);
    if (feature) {
      const auto e = (*feature)[k].get<std::vector<double>>();
      s.feature = Eigen::Map<const Eigen::VectorXd>(e.data(), static_cast<Eigen::Index>(e.size()));
    }
  }
  return r;
}

// The runs of `options` before they fly: the grid's starts, then the random
// and the extrapolation starts, each with its index and set.
std::vector<RunResult> PlannedRuns(const EvaluationOptions& options) {
  const auto grid =
      options.grid_starts ? GridStarts(options.scenario) : std::vector<Eigen::Vector3d>();
  const auto random = RandomStarts(options.scenario, options.random_starts, options.seed);
  const auto extra = ExtrapolationStarts(options.scenario, options.extrapolation_starts,
                                         options.seed, options.extrapolation_scale);
  std::vector<RunResult> runs(grid.size() + random.size() + extra.size());
  const size_t g_end = grid.size(), r_end = grid.size() + random.size();
  for (size_t i = 0; i < runs.size(); ++i) {
    runs[i].index = static_cast<int>(i);
    runs[i].start_set = i < g_end ? "grid" : i < r_end ? "random" : "extrapolation";
    runs[i].start_index = static_cast<int>(i < g_end ? i : i < r_end ? i - g_end : i - r_end);
    runs[i].start = i < g_end ? grid[i] : i < r_end ? random[i - g_end] : extra[i - r_end];
  }
  return runs;
}

// fn(0), ..., fn(count - 1) on `threads` threads; the exception of the lowest
// index is rethrown, as a serial loop would throw it.
void ForEachInParallel(int threads, size_t count, const std::function<void(size_t)>& fn) {
  if (threads <= 1) {
    for (size_t k = 0; k < count; ++k) fn(k);
    return;
  }
  std::atomic<size_t> next{0};
  std::vector<std::exception_ptr> errors(count);
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t)
    pool.emplace_back([&] {
      for (size_t k; (k = next.fetch_add(1)) < count;) {
        try {
          fn(k);
        } catch (...) {
          errors[k] = std::current_exception();
        }
      }
    });
  for (auto& th : pool) th.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace

const OptionsTable<EvaluationOptions>& EvaluationOptionsTable() {
  static const OptionsTable<EvaluationOptions> t = [] {
    using O = EvaluationOptions;
    const JsonRange positive = JsonRange::Open(0, kInf);
    const JsonRange non_negative = JsonRange::ClosedOpen(0, kInf);
    const JsonRange count = JsonRange::Closed(0, 10'000'000);
    OptionsTable<O> t("evaluation");
    t.Sub("scenario", &O::scenario, ScenarioOptionsTable(), "r*, the start box and its grid");
    t.Choice("vehicle", &O::vehicle, {"kinematic", "quadrotor"},
             "kinematic: the commanded velocity is flown; quadrotor: the rigid body and autopilot");
    t.Sub("quadrotor_params", &O::quadrotor_params, QuadrotorParamsTable(),
          "the airframe (vehicle quadrotor)");
    t.Sub("quadrotor_options", &O::quadrotor_options, QuadrotorOptionsTable(),
          "the autopilot and disturbances (vehicle quadrotor; the seed is replaced per run)");
    t.Field("control_rate_hz", &O::control_rate_hz, "controller and camera rate [Hz]", positive);
    t.Field("time_limit_s", &O::time_limit_s, "longest run [s]", positive);
    t.Field("converge_radius_m", &O::converge_radius_m, "converged within this of r* [m]",
            positive);
    t.Field("converge_hold_s", &O::converge_hold_s, "for this long [s]", non_negative);
    t.Field("grid_starts", &O::grid_starts, "fly the scenario's training grid");
    t.Field("random_starts", &O::random_starts, "held-out starts in the box", count);
    t.Field("extrapolation_starts", &O::extrapolation_starts,
            "starts outside the box, inside the box scaled by extrapolation_scale", count);
    t.Field("extrapolation_scale", &O::extrapolation_scale, "see extrapolation_starts",
            JsonRange::Open(1, kInf));
    t.Field("relative_fraction", &O::relative_fraction,
            "converged_relative: final error <= this fraction of the start's distance",
            non_negative);
    t.Field("relative_floor_m", &O::relative_floor_m, "or this distance [m]", non_negative);
    t.Field("seed", &O::seed, "every run's seed derives from it");
    t.Field("stop_on_converge", &O::stop_on_converge, "end a run once it has converged");
    t.Field("divergence_factor", &O::divergence_factor,
            "diverged: farther than this times the start's distance; 0: no check", non_negative);
    t.Field("divergence_min_m", &O::divergence_min_m, "and farther than this [m]", non_negative);
    t.Field("trajectory_stride", &O::trajectory_stride,
            "record every n-th step (0: none; the last state always)", count);
    t.Field("threads", &O::threads, "runs in parallel", JsonRange::Closed(1, 1024));
    return t;
  }();
  return t;
}

// The ranges are the table's; what is left relates fields to each other.
void EvaluationOptions::Validate() const {
  EvaluationOptionsTable().Check(*this);
  scenario.Validate();
  if (vehicle == "quadrotor") {
    quadrotor_params.Validate();
    quadrotor_options.Validate();
  }
  CWP_THROW_IF(!(time_limit_s * control_rate_hz >= 1), "evaluation time_limit_s=", time_limit_s,
               " s is shorter than one control period (", 1.0 / control_rate_hz, " s)");
  CWP_THROW_IF(!(converge_hold_s < time_limit_s), "evaluation converge_hold_s=", converge_hold_s,
               " s must be < time_limit_s=", time_limit_s, " s");
  CWP_THROW_IF(!grid_starts && random_starts == 0 && extrapolation_starts == 0,
               "evaluation: no starts (grid_starts is off and random_starts is 0)");
}

std::uint64_t RunSeed(std::uint64_t seed, int run_index) {
  return MixSeed(seed, static_cast<std::uint64_t>(run_index));
}

RunResult RunEpisode(const EvaluationOptions& o, const VelocityController& controller,
                     const RenderFn& render_fn, const Eigen::Vector3d& start,
                     std::uint64_t run_seed) {
  CWP_THROW_IF(!controller, "evaluation: empty controller");
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  const double dt = 1.0 / o.control_rate_hz;
  const int total_steps = TotalSteps(o);
  const double hold_eps = 1e-9;

  auto vehicle = MakeVehicle(o, run_seed);
  vehicle->Reset(start);

  RunResult r;
  r.start = start;
  r.straight_line_m = (start - r_star).norm();
  const double divergence_m =
      o.divergence_factor > 0
          ? std::max(o.divergence_factor * r.straight_line_m, o.divergence_min_m)
          : std::numeric_limits<double>::infinity();

  int entry_k = -1;  // first sample of the current streak inside the radius
  // Checks the sample at step k (state at t_k); returns true once converged.
  auto check = [&](int k, const Eigen::Vector3d& p) {
    if ((p - r_star).norm() <= o.converge_radius_m) {
      if (entry_k < 0) entry_k = k;
      if (!r.converged && (k - entry_k) * dt >= o.converge_hold_s - hold_eps) {
        r.converged = true;
        r.time_to_converge_s = entry_k * dt;
      }
    } else {
      entry_k = -1;
    }
    return r.converged;
  };

  Eigen::Vector3d p = vehicle->state().p_WB;
  bool done = check(0, p) && o.stop_on_converge;
  int k = 0;
  while (!done && k < total_steps) {
    Observation obs;
    obs.t = k * dt;
    obs.true_state = vehicle->state();
    obs.true_state.t = obs.t;
    if (render_fn) obs.image = render_fn(obs.true_state);
    const bool record = o.trajectory_stride > 0 && k % o.trajectory_stride == 0;
    Eigen::VectorXd feature;
    if (record) obs.feature = &feature;
    const Eigen::Vector3d v = controller(obs);
    CWP_THROW_IF(!v.allFinite(), "evaluation: controller returned a non-finite command (", v.x(),
                 ", ", v.y(), ", ", v.z(), ") at t=", obs.t, " s from start (", start.x(), ", ",
                 start.y(), ", ", start.z(), ")");
    r.max_command_m_s = std::max(r.max_command_m_s, v.norm());
    if (record) r.trajectory.push_back({obs.t, p, v, std::move(feature)});
    vehicle->Advance(v, dt);
    ++k;
    const Eigen::Vector3d p_next = vehicle->state().p_WB;
    r.path_length_m += (p_next - p).norm();
    p = p_next;
    done = check(k, p) && o.stop_on_converge;
    if ((p - r_star).norm() > divergence_m) {
      r.diverged = true;
      done = true;
    }
  }
  r.steps = k;
  r.duration_s = k * dt;
  r.final_error_m = (p - r_star).norm();
  r.converged_relative =
      !r.diverged &&
      r.final_error_m <= std::max(o.relative_fraction * r.straight_line_m, o.relative_floor_m);
  r.path_ratio = r.straight_line_m > 0 ? r.path_length_m / r.straight_line_m : kNaN;
  if (o.trajectory_stride > 0)
    r.trajectory.push_back({r.duration_s, p, Eigen::Vector3d::Zero(), {}});
  return r;
}

SetSummary Summarize(const std::vector<RunResult>& runs, const std::string& set) {
  SetSummary s;
  s.set = set;
  s.runs = static_cast<int>(runs.size());
  std::vector<double> err, ttc, ratio;
  for (const auto& r : runs) {
    err.push_back(r.final_error_m);
    ratio.push_back(r.path_ratio);
    if (r.diverged) ++s.diverged;
    if (r.converged) {
      ++s.converged;
      ttc.push_back(r.time_to_converge_s);
    }
    if (r.converged_relative) ++s.converged_relative;
  }
  s.convergence_rate = runs.empty() ? kNaN : static_cast<double>(s.converged) / s.runs;
  s.relative_convergence_rate =
      runs.empty() ? kNaN : static_cast<double>(s.converged_relative) / s.runs;
  s.median_final_error_m = Median(err);
  s.mean_final_error_m =
      err.empty() ? kNaN : std::accumulate(err.begin(), err.end(), 0.0) / err.size();
  s.max_final_error_m = err.empty() ? kNaN : *std::max_element(err.begin(), err.end());
  s.median_time_to_converge_s = Median(ttc);
  std::erase_if(ratio, [](double x) { return std::isnan(x); });
  s.median_path_ratio = Median(ratio);
  return s;
}

EvaluationSummary Evaluate(const EvaluationOptions& options,
                           const ControllerFactory& controller_factory, const RenderFn& render_fn,
                           const std::string& name, const EvaluationProgress& progress) {
  CameraFactory camera;
  if (render_fn) camera = [render_fn](int, std::uint64_t) { return render_fn; };
  return EvaluateWithCameras(options, controller_factory, camera, name, progress);
}

EvaluationSummary EvaluateWithCameras(const EvaluationOptions& options,
                                      const ControllerFactory& controller_factory,
                                      const CameraFactory& camera_factory, const std::string& name,
                                      const EvaluationProgress& progress,
                                      const EvaluationShard& shard) {
  options.Validate();
  CWP_THROW_IF(shard.size < 1 || shard.rank < 0 || shard.rank >= shard.size, "evaluation: rank ",
               shard.rank, " is outside a job of ", shard.size, " processes");
  CWP_THROW_IF(!controller_factory, "evaluation: empty controller factory for \"", name, "\"");

  EvaluationSummary summary;
  summary.name = name;
  summary.options = options;
  summary.r_star = TargetPosition(options.scenario);
  summary.vehicle_name = MakeVehicle(options, options.seed)->name();

  std::vector<RunResult> runs = PlannedRuns(options);
  std::vector<size_t> mine;  // the runs this process flies
  for (size_t i = 0; i < runs.size(); ++i)
    if (shard.Owns(static_cast<int>(i))) mine.push_back(i);
  std::mutex progress_mutex;
  int done = 0;
  auto run_one = [&](size_t i) {
    const VelocityController controller = controller_factory();
    const std::uint64_t run_seed = RunSeed(options.seed, static_cast<int>(i));
    const RenderFn render_fn =
        camera_factory ? camera_factory(static_cast<int>(i), run_seed) : RenderFn();
    RunResult r = RunEpisode(options, controller, render_fn, runs[i].start, run_seed);
    r.index = runs[i].index;
    r.start_set = runs[i].start_set;
    r.start_index = runs[i].start_index;
    runs[i] = std::move(r);
    if (progress) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      progress(++done, static_cast<int>(mine.size()));
    }
  };

  ForEachInParallel(std::min<int>(options.threads, std::max<size_t>(1, mine.size())), mine.size(),
                    [&](size_t k) { run_one(mine[k]); });
  summary.runs = std::move(runs);
  if (shard.size == 1) SummarizeSets(&summary);  // a shard's: by MergeShardRuns at rank 0
  return summary;
}

void SummarizeSets(EvaluationSummary* summary) {
  std::vector<RunResult> grid, random, extrapolation;
  for (const RunResult& r : summary->runs)
    (r.start_set == "grid" ? grid : r.start_set == "random" ? random : extrapolation).push_back(r);
  summary->grid = Summarize(grid, "grid");
  summary->random = Summarize(random, "random");
  summary->extrapolation = Summarize(extrapolation, "extrapolation");
  summary->overall = Summarize(summary->runs, "overall");
}

std::string ShardRunsJsonString(const EvaluationSummary& summary, const EvaluationShard& shard) {
  json runs = json::array();
  for (const RunResult& r : summary.runs)
    if (shard.Owns(r.index)) runs.push_back(RunJson(r));
  return runs.dump();
}

void MergeShardRuns(const std::string& text, const EvaluationShard& shard, const std::string& what,
                    EvaluationSummary* summary) {
  json runs;
  try {
    runs = json::parse(text);
    CWP_THROW_IF(!runs.is_array(), "not an array of runs");
    for (const json& j : runs) {
      RunResult r = RunFromJson(j);
      CWP_THROW_IF(
          r.index < 0 || r.index >= static_cast<int>(summary->runs.size()) || !shard.Owns(r.index),
          "run ", r.index, " is not one of its runs");
      summary->runs[static_cast<size_t>(r.index)] = std::move(r);
    }
  } catch (const std::exception& e) {
    throw Error(what + ": " + e.what());
  }
  SummarizeSets(summary);
}

std::string EvaluationJsonString(const EvaluationSummary& s) {
  json j;
  j["format"] = "cwp-evaluation";
  j["version"] = 1;
  j["schema_version"] = 1;
  j["name"] = s.name;
  j["vehicle_name"] = s.vehicle_name;
  j["r_star"] = Vec(s.r_star);
  j["seed"] = s.options.seed;
  j["options"] = OptionsJson(s.options);
  j["camera"] = s.camera_json.empty() ? json(nullptr) : json::parse(s.camera_json);
  j["convergence_criterion"] =
      "converged iff ||p - r*|| <= converge_radius_m at every control sample during "
      "[t_c, t_c + converge_hold_s] with t_c + converge_hold_s <= time_limit_s; "
      "time_to_converge_s is the smallest such t_c";
  j["summary"] = {{"grid", SetJson(s.grid)},
                  {"random", SetJson(s.random)},
                  {"extrapolation", SetJson(s.extrapolation)},
                  {"overall", SetJson(s.overall)}};
  json runs = json::array();
  for (const auto& r : s.runs) runs.push_back(RunJson(r));
  j["runs"] = std::move(runs);
  return j.dump(1) + "\n";
}

std::string EvaluationCsvString(const EvaluationSummary& s) {
  std::ostringstream out;
  out << std::setprecision(17);
  out << "name,index,start_set,start_index,start_x,start_y,start_z,final_error_m,converged,"
         "time_to_converge_s,duration_s,path_length_m,straight_line_m,path_ratio,"
         "max_command_m_s,steps,diverged\n";
  auto name = s.name;
  if (name.find_first_of(",\"\n") != std::string::npos) {
    std::string q = "\"";
    for (char c : name) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    name = q + "\"";
  }
  for (const auto& r : s.runs) {
    out << name << ',' << r.index << ',' << r.start_set << ',' << r.start_index << ','
        << r.start.x() << ',' << r.start.y() << ',' << r.start.z() << ',' << r.final_error_m << ','
        << (r.converged ? 1 : 0) << ',';
    if (r.converged) out << r.time_to_converge_s;
    out << ',' << r.duration_s << ',' << r.path_length_m << ',' << r.straight_line_m << ','
        << r.path_ratio << ',' << r.max_command_m_s << ',' << r.steps << ',' << (r.diverged ? 1 : 0)
        << '\n';
  }
  return out.str();
}

void WriteEvaluationJson(const std::filesystem::path& path, const EvaluationSummary& summary) {
  WriteFileAtomic(path, EvaluationJsonString(summary));
}

void WriteEvaluationCsv(const std::filesystem::path& path, const EvaluationSummary& summary) {
  WriteFileAtomic(path, EvaluationCsvString(summary));
}

ControllerFactory MakePbvsController(const Eigen::Vector3d& r_star, const PbvsOptions& options) {
  CWP_THROW_IF(!r_star.allFinite(), "PBVS: non-finite r*");
  CWP_THROW_IF(!(options.gain > 0), "PBVS gain must be > 0, got ", options.gain);
  CWP_THROW_IF(!(options.v_max > 0), "PBVS v_max must be > 0, got ", options.v_max);
  return [r_star, options]() -> VelocityController {
    return [r_star, options](const Observation& obs) {
      return PbvsCommand(obs.true_state.p_WB, r_star, options);
    };
  };
}

}  // namespace cwp
