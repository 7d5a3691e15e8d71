// The Python module `cwp` (pybind11): the Lyapunov program, offline D-learning and
// its policy and D-function, the trajectory CSV and HDF5 flight-dataset readers,
// and the multicopter simulator as a Gymnasium-style environment. Arrays are
// numpy float64 (images uint8); the long calls release the GIL.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <Eigen/Core>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "cwp/core/dataset.h"
#include "cwp/core/error.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/dlearning/dlearning_json.h"
#include "cwp/flightdata/collect.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/lyapunov/lyapunov_program.h"
#include "cwp/sim/scenario.h"
#include "cwp/sim/vehicle.h"
#include "cwp/systems/linear_trajectories.h"
#include "cwp/version.h"

namespace py = pybind11;
namespace fs = std::filesystem;

namespace cwp {
namespace {

// nlohmann::json -> Python objects, through the json module: the same keys and
// values as the command-line outputs.
py::object ToPython(const nlohmann::json& j) {
  return py::module_::import("json").attr("loads")(j.dump());
}

Trajectory MakeTrajectory(const Eigen::VectorXd& t, const Eigen::MatrixXd& x,
                          const std::optional<Eigen::MatrixXd>& u,
                          const std::optional<Eigen::MatrixXd>& xdot, const std::string& label) {
  Trajectory tr;
  tr.label = label;
  tr.t = t;
  tr.x = x;
  tr.u = u ? *u : Eigen::MatrixXd(x.rows(), 0);
  if (xdot) tr.xdot = *xdot;
  CWP_THROW_IF(tr.x.rows() != tr.t.size(), "Trajectory ", label, ": x has ", tr.x.rows(),
               " rows but t has ", tr.t.size(), " samples");
  CWP_THROW_IF(tr.u.rows() != tr.t.size(), "Trajectory ", label, ": u has ", tr.u.rows(),
               " rows but t has ", tr.t.size(), " samples");
  CWP_THROW_IF(xdot && (tr.xdot.rows() != tr.x.rows() || tr.xdot.cols() != tr.x.cols()),
               "Trajectory ", label, ": xdot must have the shape of x");
  return tr;
}

Dataset MakeDataset(const std::vector<Trajectory>& trajectories) {
  CWP_THROW_IF(trajectories.empty(), "Dataset: at least one trajectory is required");
  Dataset d;
  d.n = static_cast<int>(trajectories[0].x.cols());
  d.m = static_cast<int>(trajectories[0].u.cols());
  d.has_xdot = true;
  for (const auto& tr : trajectories) d.has_xdot = d.has_xdot && tr.xdot.size() > 0;
  d.trajectories = trajectories;
  d.Validate("Dataset");
  return d;
}

// A (N x n) array, or one state (n) as a (1 x n) array.
Eigen::MatrixXd Rows(const Eigen::MatrixXd& a, int n, const char* what) {
  if (a.cols() == 1 && a.rows() == n && n != 1) return a.transpose();
  CWP_THROW_IF(a.cols() != n, what, ": expected shape (N, ", n, ") or (", n, "), got (", a.rows(),
               ", ", a.cols(), ")");
  return a;
}

py::array_t<std::uint8_t> ImagesArray(const std::vector<GrayImage>& images) {
  if (images.empty()) return py::array_t<std::uint8_t>();
  const auto h = images[0].height, w = images[0].width;
  py::array_t<std::uint8_t> a({static_cast<py::ssize_t>(images.size()), static_cast<py::ssize_t>(h),
                               static_cast<py::ssize_t>(w)});
  auto* out = a.mutable_data();
  for (const auto& im : images) {
    std::memcpy(out, im.pixels.data(), im.pixels.size());
    out += im.pixels.size();
  }
  return a;
}

struct LearnResult {
  DLearningResult r;
};

/// Hovering in front of the painting (the paper's task) with the simulator's
/// vehicles: observation x = p_WB - r* [m] (W), action v_cmd [m/s] (W) clipped
/// to the PBVS bound per axis, reward -(|x|^2 + action_weight |u|^2) per step.
/// terminated: the vehicle left the region of 3 x the start box around r*;
/// truncated: max_steps steps. Starts are uniform in the scenario's box (or given).
class HoverEnv {
 public:
  HoverEnv(const std::string& vehicle, const std::string& preset, double dt, int max_steps,
           double action_weight, std::uint64_t seed)
      : dt_(dt), max_steps_(max_steps), action_weight_(action_weight), seed_(seed) {
    CWP_THROW_IF(!(dt > 0.0) || dt > 1.0, "HoverEnv: dt must be in (0, 1] s, got ", dt);
    CWP_THROW_IF(max_steps < 1, "HoverEnv: max_steps must be >= 1, got ", max_steps);
    CWP_THROW_IF(!(action_weight >= 0.0), "HoverEnv: action_weight must be >= 0");
    CWP_THROW_IF(preset != "real" && preset != "sim", "HoverEnv: preset must be 'real' or 'sim', ",
                 "got '", preset, "'");
    options_.vehicle = vehicle;
    options_.scenario =
        preset == "sim" ? ScenarioOptions::Simulation() : ScenarioOptions::RealFlight();
    options_.seed = seed;
    options_.Validate();
    r_star_ = TargetPosition(options_.scenario);
  }

  py::tuple Reset(std::optional<std::uint64_t> seed, std::optional<Eigen::Vector3d> start) {
    if (seed) {
      seed_ = *seed;
      episode_ = 0;
    }
    const std::uint64_t episode_seed = seed_ * 1000003ULL + static_cast<std::uint64_t>(episode_);
    const Eigen::Vector3d p0 =
        start ? *start : RandomStarts(options_.scenario, 1, episode_seed).front();
    CollectOptions o = options_;
    o.seed = episode_seed;
    vehicle_ = MakeCollectVehicle(o, episode_);
    vehicle_->Reset(p0);
    ++episode_;
    steps_ = 0;
    py::dict info;
    info["start_W"] = p0;
    info["r_star_W"] = r_star_;
    return py::make_tuple(Observation(), info);
  }

  py::tuple Step(const Eigen::Vector3d& action) {
    CWP_THROW_IF(!vehicle_, "HoverEnv.step: call reset() first");
    CWP_THROW_IF(!action.allFinite(), "HoverEnv.step: the action is not finite");
    const double v_max = options_.pbvs.v_max;
    const Eigen::Vector3d u = action.cwiseMax(-v_max).cwiseMin(v_max);
    vehicle_->Advance(u, dt_);
    ++steps_;
    const Eigen::Vector3d x = Observation();
    const double reward = -(x.squaredNorm() + action_weight_ * u.squaredNorm());
    const Eigen::Vector3d half = options_.scenario.box_size_m / 2.0;
    const bool terminated = !x.allFinite() || (x.cwiseAbs().array() > 3.0 * half.array()).any();
    const bool truncated = !terminated && steps_ >= max_steps_;
    py::dict info;
    info["t_s"] = vehicle_->state().t;
    info["v_cmd"] = u;
    info["p_WB"] = Eigen::Vector3d(vehicle_->state().p_WB);
    return py::make_tuple(x, reward, terminated, truncated, info);
  }

  /// The admissible controller c_0 of the paper: PBVS on the true position.
  Eigen::Vector3d Pbvs(const Eigen::Vector3d& x) const {
    return PbvsCommand(x + r_star_, r_star_, options_.pbvs);
  }

  Eigen::Vector3d Observation() const { return vehicle_->state().p_WB - r_star_; }
  double dt() const { return dt_; }
  int max_steps() const { return max_steps_; }
  Eigen::Vector3d r_star() const { return r_star_; }
  Eigen::Vector3d action_bound() const { return Eigen::Vector3d::Constant(options_.pbvs.v_max); }
  Eigen::Vector3d start_box() const { return options_.scenario.box_size_m; }

 private:
  CollectOptions options_;
  double dt_;
  int max_steps_;
  double action_weight_;
  std::uint64_t seed_;
  int episode_ = 0;
  int steps_ = 0;
  Eigen::Vector3d r_star_;
  std::unique_ptr<Vehicle> vehicle_;
};

}  // namespace
}  // namespace cwp

// Long: the module's declarations, one statement per exposed class, method and
// function with its docstring: the Python API read in one place.
PYBIND11_MODULE(_cwp, m) {
  using namespace cwp;
  m.doc() = "cwp: Control with Patterns (D-learning), C++ core";
  m.attr("__version__") = kVersion;
  py::register_exception<Error>(m, "Error", PyExc_ValueError);

  py::class_<Trajectory>(m, "Trajectory",
                         "One trajectory: t (N) [s], x (N, n), u (N, m), xdot (N, n) or empty")
      .def(py::init(&MakeTrajectory), py::arg("t"), py::arg("x"), py::arg("u") = py::none(),
           py::arg("xdot") = py::none(), py::arg("label") = "")
      .def_readonly("label", &Trajectory::label)
      .def_readonly("t", &Trajectory::t)
      .def_readonly("x", &Trajectory::x)
      .def_readonly("u", &Trajectory::u)
      .def_readonly("xdot", &Trajectory::xdot)
      .def("__len__", &Trajectory::size);

  py::class_<Dataset>(m, "Dataset", "Trajectories of the same state and action dimensions")
      .def(py::init(&MakeDataset), py::arg("trajectories"))
      .def_readonly("n", &Dataset::n)
      .def_readonly("m", &Dataset::m)
      .def_readonly("has_xdot", &Dataset::has_xdot)
      .def_readonly("trajectories", &Dataset::trajectories)
      .def_property_readonly("num_samples", &Dataset::num_samples)
      .def(
          "write_csv", [](const Dataset& d, const fs::path& p) { WriteCsv(p, d); },
          py::arg("path"));
  m.def("sample_linear_trajectories", &SampleLinearTrajectories, py::arg("A"),
        py::arg("num_trajectories"), py::arg("samples"), py::arg("dt"), py::arg("seed") = 1,
        py::arg("with_xdot") = true,
        "Trajectories of xdot = A x from seeded random starts on the unit sphere (m = 0)");
  m.def("read_csv", &ReadCsv, py::arg("path"),
        "Reads a trajectory CSV (traj,t,x1..xn[,dx1..dxn],u1..um; docs/data-format.md)");

  m.def(
      "solve_lyapunov",
      [](const Dataset& data, const std::string& form, const std::string& solver, double w,
         double eta_tolerance, double min_state_norm) {
        LyapunovOptions o;
        CWP_THROW_IF(form != "difference" && form != "derivative",
                     "solve_lyapunov: form must be 'difference' or 'derivative', got '", form, "'");
        CWP_THROW_IF(solver != "dense" && solver != "sdpa",
                     "solve_lyapunov: solver must be 'dense' or 'sdpa', got '", solver, "'");
        o.form = form == "derivative" ? LyapunovForm::kDerivative : LyapunovForm::kDifference;
        o.solver = solver == "sdpa" ? LyapunovSolver::kSdpa : LyapunovSolver::kDenseIpm;
        o.w = w;
        o.eta_tolerance = eta_tolerance;
        o.min_state_norm = min_state_norm;
        o.Validate();
        LyapunovSummary s;
        {
          py::gil_scoped_release release;
          s = SolveLyapunov(data, o);
        }
        py::dict out = ToPython(ToJson(s));
        out["P"] = s.P;
        out["report"] = s.BriefReport();
        return out;
      },
      py::arg("data"), py::arg("form") = "difference", py::arg("solver") = "dense",
      py::arg("w") = 0.1, py::arg("eta_tolerance") = 1e-6, py::arg("min_state_norm") = 0.0,
      "The strict program: V = x'Px decreasing along every pair of the data (lyapunov.json's "
      "fields as a dict, P as an array)");

  py::class_<Policy>(m, "Policy", "A learned policy u = c(x)")
      .def_static("load", &Policy::Load, py::arg("directory"))
      .def("save", &Policy::Save, py::arg("directory"))
      .def_property_readonly("state_dim", &Policy::state_dim)
      .def_property_readonly("action_dim", &Policy::action_dim)
      .def_property_readonly("action_bound", &Policy::action_bound)
      .def(
          "act",
          [](const Policy& p, const Eigen::MatrixXd& x) -> py::object {
            const bool one = x.cols() == 1 && x.rows() == p.state_dim() && p.state_dim() != 1;
            const Eigen::MatrixXd u = p.ActBatch(Rows(x, p.state_dim(), "Policy.act"));
            if (one) return py::cast(Eigen::VectorXd(u.row(0).transpose()));
            return py::cast(u);
          },
          py::arg("x"), "x (N, n) -> u (N, m); one state (n) -> (m)");

  py::class_<DFunction>(m, "DFunction", "D(x, u) = x'Qx + 2x'Ru ~ dV/dt for V = x'Px")
      .def_static("load", &DFunction::Load, py::arg("directory"))
      .def_property_readonly("P", &DFunction::P)
      .def("evaluate", &DFunction::Evaluate, py::arg("x"), py::arg("u"),
           "x (N, n), u (N, m) -> (N)");

  py::class_<LearnResult>(m, "LearnResult")
      .def_property_readonly("policy", [](const LearnResult& r) { return r.r.policy; })
      .def_property_readonly("initial_policy",
                             [](const LearnResult& r) { return r.r.initial_policy; })
      .def_property_readonly("d_function", [](const LearnResult& r) { return r.r.d_function; })
      .def_property_readonly("certified",
                             [](const LearnResult& r) { return r.r.evaluation.certified; })
      .def_property_readonly("eta", [](const LearnResult& r) { return r.r.evaluation.eta; })
      .def_property_readonly("evaluation",
                             [](const LearnResult& r) { return ToPython(ToJson(r.r.evaluation)); })
      .def_property_readonly(
          "initial_evaluation",
          [](const LearnResult& r) { return ToPython(ToJson(r.r.initial_evaluation)); })
      .def_property_readonly("iterations",
                             [](const LearnResult& r) {
                               py::list l;
                               for (const auto& it : r.r.iterations) l.append(ToPython(ToJson(it)));
                               return l;
                             })
      .def_property_readonly("stop_reason", [](const LearnResult& r) { return r.r.stop_reason; });

  m.def(
      "learn",
      [](const Dataset& data, std::uint64_t seed, int iterations, int hidden, int policy_steps,
         int bc_steps, int threads, const std::string& form) {
        DLearningOptions o;
        o.seed = seed;
        o.max_iterations = iterations;
        o.hidden = hidden;
        o.policy_steps = policy_steps;
        o.bc_steps = bc_steps;
        o.num_threads = threads;
        CWP_THROW_IF(form != "norm" && form != "rate",
                     "learn: form must be 'norm' or 'rate', got '", form, "'");
        o.evaluation.form = form == "norm" ? DecreaseForm::kNorm : DecreaseForm::kRate;
        o.Validate();
        py::gil_scoped_release release;
        return LearnResult{RunOffline(data, o)};
      },
      py::arg("data"), py::arg("seed") = 1, py::arg("iterations") = 5, py::arg("hidden") = 64,
      py::arg("policy_steps") = 500, py::arg("bc_steps") = 800, py::arg("threads") = 1,
      py::arg("form") = "rate",
      "Offline D-learning (Algorithm 1) on logged trajectories with actions (as `cwp learn`)");

  py::class_<FlightTrajectory>(m, "FlightTrajectory",
                               "One flight: t (N) [s], p_WB, v_WB (N, 3), q_WB (N, 4) w,x,y,z, "
                               "v_cmd (N, 3), images (N, H, W) uint8 or empty")
      .def_readonly("label", &FlightTrajectory::label)
      .def_readonly("start", &FlightTrajectory::start)
      .def_readonly("t", &FlightTrajectory::t)
      .def_readonly("p_WB", &FlightTrajectory::p_WB)
      .def_readonly("v_WB", &FlightTrajectory::v_WB)
      .def_readonly("q_WB", &FlightTrajectory::q_WB)
      .def_readonly("v_cmd", &FlightTrajectory::v_cmd)
      .def_readonly("extra", &FlightTrajectory::extra)
      .def_property_readonly("images",
                             [](const FlightTrajectory& t) { return ImagesArray(t.images); })
      .def("__len__", &FlightTrajectory::size);

  py::class_<FlightDataset>(m, "FlightDataset", "An HDF5 flight dataset (docs/data-format.md)")
      .def_readonly("seed", &FlightDataset::seed)
      .def_readonly("r_star", &FlightDataset::r_star)
      .def_readonly("trajectories", &FlightDataset::trajectories)
      .def_readonly("extra_columns", &FlightDataset::extra_columns)
      .def_property_readonly("config",
                             [](const FlightDataset& d) {
                               return py::module_::import("json").attr("loads")(d.config_json);
                             })
      .def_property_readonly("num_frames", &FlightDataset::num_frames)
      .def(
          "to_dataset",
          [](const FlightDataset& d, std::optional<Eigen::Vector3d> r_star) {
            return ToTrajectoryDataset(d, r_star);
          },
          py::arg("r_star") = py::none(), "x = p_WB - r*, u = v_cmd (as `cwp export-csv`)");
  m.def(
      "read_flight_dataset",
      [](const fs::path& path, bool images, bool full_resolution) {
        py::gil_scoped_release release;
        return ReadFlightDataset(path, !images           ? FrameImages::kNone
                                       : full_resolution ? FrameImages::kAll
                                                         : FrameImages::kLearning);
      },
      py::arg("path"), py::arg("images") = true, py::arg("full_resolution") = false);

  py::class_<HoverEnv>(m, "HoverEnv",
                       "Gymnasium-style environment: hover at r* in front of the painting")
      .def(py::init<const std::string&, const std::string&, double, int, double, std::uint64_t>(),
           py::arg("vehicle") = "quadrotor", py::arg("preset") = "real", py::arg("dt") = 1.0 / 30.0,
           py::arg("max_steps") = 600, py::arg("action_weight") = 0.1, py::arg("seed") = 0)
      .def("reset", &HoverEnv::Reset, py::arg("seed") = py::none(), py::arg("start") = py::none(),
           "-> (observation, info)")
      .def("step", &HoverEnv::Step, py::arg("action"),
           "-> (observation, reward, terminated, truncated, info)")
      .def("pbvs", &HoverEnv::Pbvs, py::arg("observation"), "the admissible controller c_0")
      .def_property_readonly("dt", &HoverEnv::dt)
      .def_property_readonly("max_steps", &HoverEnv::max_steps)
      .def_property_readonly("r_star", &HoverEnv::r_star)
      .def_property_readonly("action_bound", &HoverEnv::action_bound)
      .def_property_readonly("start_box", &HoverEnv::start_box);
}
