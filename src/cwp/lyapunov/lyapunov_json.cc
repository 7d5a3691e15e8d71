#include "cwp/lyapunov/lyapunov_json.h"

#include <cstdio>
#include <limits>

#include "cwp/core/file_util.h"
#include "cwp/core/json_write.h"

namespace cwp {
using json = nlohmann::json;

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}  // namespace

const OptionsTable<LyapunovOptions>& LyapunovOptionsTable() {
  static const OptionsTable<LyapunovOptions> t = [] {
    using O = LyapunovOptions;
    OptionsTable<O> t("lyapunov");
    t.Enum("form", &O::form,
           {{"difference", LyapunovForm::kDifference}, {"derivative", LyapunovForm::kDerivative}},
           "difference: V(x_i+1) - V(x_i) of consecutive samples (Algorithm 1); derivative: "
           "2 x'P xdot of measured derivatives");
    t.Enum("solver", &O::solver,
           {{"dense", LyapunovSolver::kDenseIpm}, {"sdpa", LyapunovSolver::kSdpa}},
           "the SDP solver of each working set: the built-in dense interior-point method or SDPA");
    t.Field("w", &O::w, "weight of sigma against eta/rho in the objective (dimensionless)",
            JsonRange::ClosedOpen(0, kInf));
    t.Field("eta_tolerance", &O::eta_tolerance, "certification margin on eta/rho (dimensionless)",
            JsonRange::Open(0, kInf));
    t.Field("sigma_tolerance", &O::sigma_tolerance,
            "margin on lambda_min(P) for positive definiteness", JsonRange::ClosedOpen(0, 1));
    t.Field("sdpa_epsilon", &O::sdpa_epsilon,
            "SDPA's epsilonStar and epsilonDash; the dense method's gap and feasibility",
            JsonRange::Open(0, 1e-2));
    t.Field("sdpa_max_iterations", &O::sdpa_max_iterations,
            "solver iterations per working-set solve", JsonRange::Closed(1, 100000));
    t.Field("initial_working_set", &O::initial_working_set,
            "constraints in the first solve; 0: automatic", JsonRange::Closed(0, 10'000'000));
    t.Field("max_rounds", &O::max_rounds, "constraint-generation rounds",
            JsonRange::Closed(1, 10000));
    t.Field("generation_tolerance", &O::generation_tolerance,
            "largest violation of rate_i/rho constraint generation leaves",
            JsonRange::Open(0, kInf));
    t.Field("min_state_norm", &O::min_state_norm,
            "samples with |x| below this are excluded (the noise floor, state units)",
            JsonRange::ClosedOpen(0, kInf));
    t.Field("min_state_norm_relative", &O::min_state_norm_relative,
            "samples with |x| below this fraction of the largest |x| are excluded",
            JsonRange::ClosedOpen(0, 1));
    t.Field("num_threads", &O::num_threads, "SDPA threads (sdpa only); 0: all cores",
            JsonRange::Closed(0, 1024));
    return t;
  }();
  return t;
}

const OptionsTable<PolicyEvaluationOptions>& PolicyEvaluationOptionsTable() {
  static const OptionsTable<PolicyEvaluationOptions> t = [] {
    using O = PolicyEvaluationOptions;
    OptionsTable<O> t("policy evaluation");
    t.Sub("lyapunov", &O::lyapunov, LyapunovOptionsTable(), "the Lyapunov program of V = x'Px");
    t.Enum("form", &O::form, {{"norm", DecreaseForm::kNorm}, {"rate", DecreaseForm::kRate}},
           "the decrease certified: norm D <= -eta |x|^2, rate D <= -eta V");
    t.FieldOrWord("ridge", &O::ridge, "cross-validated", -1.0,
                  "ridge of the D-function's least squares, or chosen by cross-validation",
                  JsonRange::ClosedOpen(0, kInf));
    t.Field("cv_folds", &O::cv_folds, "folds of the ridge's cross-validation",
            JsonRange::Closed(2, 1000));
    t.Field("holdout_every", &O::holdout_every,
            "every n-th trajectory held out of the fit (0: none; 1 is refused by Validate)",
            JsonRange::Closed(0, 1'000'000));
    t.Field("bisection_steps", &O::bisection_steps, "rate form: bisection steps on eta",
            JsonRange::Closed(1, 60));
    return t;
  }();
  return t;
}

json ToJson(const LyapunovOptions& o) { return LyapunovOptionsTable().Write(o); }

json ToJson(const LyapunovSummary& s) {
  return {
      {"P", MatrixToJson(s.P)},
      {"eta", JsonFinite(s.eta)},
      {"eta_solver", JsonFinite(s.eta_solver)},
      {"a", JsonFinite(s.a)},
      {"sigma", JsonFinite(s.sigma)},
      {"rho", JsonFinite(s.rho)},
      {"k1", JsonFinite(s.k1)},
      {"k2", JsonFinite(s.k2)},
      {"alpha", JsonFinite(s.alpha)},
      {"lambda", JsonFinite(s.lambda)},
      {"certified", s.certified},
      {"satisfied_fraction", JsonFinite(s.satisfied_fraction)},
      {"solver_status", s.solver_status},
      {"num_constraints", s.num_constraints},
      {"num_excluded", s.num_excluded},
      {"state_norm_floor", s.state_norm_floor},
      {"working_set_size", s.working_set_size},
      {"rounds", s.rounds},
      {"sdpa_iterations", s.sdpa_iterations},
      {"solve_seconds", s.solve_seconds},
      {"num_violations", s.num_violations},
      {"worst",
       [&] {
         json w = json::array();
         for (const auto& m : s.worst)
           w.push_back(
               {{"trajectory", m.trajectory}, {"sample", m.sample}, {"rate", JsonFinite(m.rate)}});
         return w;
       }()},
      {"bound", "|x(t)| <= alpha |x(0)| exp(-lambda t) on the data (Theorem 1)"}};
}

json ToJson(const PolicyEvaluationOptions& o) { return PolicyEvaluationOptionsTable().Write(o); }

json ToJson(const PolicyEvaluation& e) {
  json worst = json::array();
  for (const auto& w : e.worst)
    worst.push_back({{"trajectory", w.trajectory},
                     {"sample", w.sample},
                     {"t", w.t},
                     {"rate", JsonFinite(w.rate)}});
  return {{"certificate",
           "D-function: D(x,u) = x'Qx + 2x'Ru fitted to the measured dV/dt of every pair, "
           "decreasing at the policy's actions on every state (docs/policy-evaluation.md)"},
          {"form", DecreaseFormName(e.form)},
          {"P", MatrixToJson(e.P)},
          {"Q", MatrixToJson(e.d.Q)},
          {"R", MatrixToJson(e.d.R)},
          {"eta", JsonFinite(e.eta)},
          {"eta_norm", JsonFinite(e.eta_norm)},
          {"eta_rate", JsonFinite(e.eta_rate)},
          {"median_rate", JsonFinite(e.median_rate)},
          {"a", JsonFinite(-e.sigma)},
          {"sigma", JsonFinite(e.sigma)},
          {"rho", JsonFinite(e.rho)},
          {"k1", JsonFinite(e.k1)},
          {"k2", JsonFinite(e.k2)},
          {"alpha", JsonFinite(e.alpha)},
          {"lambda", JsonFinite(e.lambda)},
          {"settling_bound_s", JsonFinite(e.settling_bound_s)},
          {"certified", e.certified},
          {"region",
           {{"fraction", JsonFinite(e.region_fraction)},
            {"level", JsonFinite(e.region_level)},
            {"eta", JsonFinite(e.region_eta)},
            {"settling_bound_s", JsonFinite(e.region_settling_bound_s)},
            {"P", MatrixToJson(e.region_P)},
            {"what",
             "the largest sublevel set {V_r < level * max V_r} of the data's states on "
             "which D certifies the decrease"}}},
          {"satisfied_fraction", JsonFinite(e.satisfied_fraction)},
          {"num_violations", e.num_violations},
          {"worst", worst},
          {"b", JsonFinite(e.b)},
          {"b_rms", JsonFinite(e.b_rms)},
          {"vdot_rms", JsonFinite(e.vdot_rms)},
          {"b_heldout", JsonFinite(e.b_heldout)},
          {"b_rms_heldout", JsonFinite(e.b_rms_heldout)},
          {"heldout_satisfied_fraction", JsonFinite(e.heldout_satisfied_fraction)},
          {"num_pairs", e.num_pairs},
          {"num_heldout_pairs", e.num_heldout_pairs},
          {"num_states", e.num_states},
          {"num_heldout_states", e.num_heldout_states},
          {"num_excluded", e.num_excluded},
          {"state_norm_floor", e.state_norm_floor},
          {"ridge", e.ridge},
          {"cv_rms", JsonFinite(e.cv_rms)},
          {"action_excitation", JsonFinite(e.action_excitation)},
          {"solver_status", e.solver_status},
          {"rounds", e.rounds},
          {"iterations", e.iterations},
          {"solves", e.solves},
          {"seconds", e.seconds},
          {"bound", "|x(t)| <= alpha |x(0)| exp(-lambda t) where D is right (Theorem 1)"}};
}

void WriteMarginsCsv(const std::filesystem::path& path, const Dataset& data,
                     const LyapunovSummary& s) {
  std::string out = "traj,sample,t,rate,margin\n";
  char buf[160];
  for (const auto& m : s.margins) {
    const auto& tr = data.trajectories.at(m.trajectory);
    std::snprintf(buf, sizeof(buf), ",%d,%.9g,%.9g,%.9g\n", m.sample, tr.t(m.sample), m.rate,
                  m.margin);
    out += tr.label;
    out += buf;
  }
  WriteFileAtomic(path, out);
}

}  // namespace cwp
