#include "cwp/lyapunov/lyapunov_json.h"

#include <cstdio>

#include "cwp/core/file_util.h"
#include "cwp/core/json_write.h"

namespace cwp {
using json = nlohmann::json;

namespace {
const char* FormName(LyapunovForm f) {
  return f == LyapunovForm::kDifference ? "difference" : "derivative";
}
}  // namespace

json ToJson(const LyapunovOptions& o) {
  return {{"form", FormName(o.form)},
          {"solver", o.solver == LyapunovSolver::kSdpa ? "sdpa" : "dense"},
          {"w", o.w},
          {"eta_tolerance", o.eta_tolerance},
          {"sigma_tolerance", o.sigma_tolerance},
          {"sdpa_epsilon", o.sdpa_epsilon},
          {"sdpa_max_iterations", o.sdpa_max_iterations},
          {"initial_working_set", o.initial_working_set},
          {"max_rounds", o.max_rounds},
          {"min_state_norm", o.min_state_norm},
          {"min_state_norm_relative", o.min_state_norm_relative}};
}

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

json ToJson(const PolicyEvaluationOptions& o) {
  return {{"lyapunov", ToJson(o.lyapunov)},
          {"form", DecreaseFormName(o.form)},
          {"ridge", o.ridge < 0 ? json("cross-validated") : json(o.ridge)},
          {"cv_folds", o.cv_folds},
          {"holdout_every", o.holdout_every},
          {"bisection_steps", o.bisection_steps}};
}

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
