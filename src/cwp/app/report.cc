#include "cwp/app/report.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>

#include "cwp/core/file_util.h"
#include "cwp/version.h"

namespace cwp {
using json = nlohmann::json;

namespace {
// JSON has no inf/nan: write them as null.
json Num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
const char* FormName(LyapunovForm f) {
  return f == LyapunovForm::kDifference ? "difference" : "derivative";
}
}  // namespace

nlohmann::json ProvenanceJson(const std::string& command) {
  return {{"program", kProgram}, {"command", command}};
}

json MatrixToJson(const Eigen::MatrixXd& m) {
  json rows = json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    json row = json::array();
    for (Eigen::Index j = 0; j < m.cols(); ++j) row.push_back(Num(m(i, j)));
    rows.push_back(row);
  }
  return rows;
}

bool StderrIsTerminal() { return isatty(fileno(stderr)) != 0; }

std::string FormatDuration(double s) {
  char buf[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s >= 3600)
    std::snprintf(buf, sizeof(buf), "%dh%02dm", static_cast<int>(s / 3600),
                  static_cast<int>(s / 60) % 60);
  else if (s >= 60)
    std::snprintf(buf, sizeof(buf), "%dm%02ds", static_cast<int>(s / 60), static_cast<int>(s) % 60);
  else
    std::snprintf(buf, sizeof(buf), "%.0fs", s);
  return buf;
}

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
      {"eta", Num(s.eta)},
      {"eta_solver", Num(s.eta_solver)},
      {"a", Num(s.a)},
      {"sigma", Num(s.sigma)},
      {"rho", Num(s.rho)},
      {"k1", Num(s.k1)},
      {"k2", Num(s.k2)},
      {"alpha", Num(s.alpha)},
      {"lambda", Num(s.lambda)},
      {"certified", s.certified},
      {"satisfied_fraction", Num(s.satisfied_fraction)},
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
           w.push_back({{"trajectory", m.trajectory}, {"sample", m.sample}, {"rate", Num(m.rate)}});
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
    worst.push_back(
        {{"trajectory", w.trajectory}, {"sample", w.sample}, {"t", w.t}, {"rate", Num(w.rate)}});
  return {{"certificate",
           "D-function: D(x,u) = x'Qx + 2x'Ru fitted to the measured dV/dt of every pair, "
           "decreasing at the policy's actions on every state (docs/policy-evaluation.md)"},
          {"form", DecreaseFormName(e.form)},
          {"P", MatrixToJson(e.P)},
          {"Q", MatrixToJson(e.d.Q)},
          {"R", MatrixToJson(e.d.R)},
          {"eta", Num(e.eta)},
          {"eta_norm", Num(e.eta_norm)},
          {"eta_rate", Num(e.eta_rate)},
          {"median_rate", Num(e.median_rate)},
          {"a", Num(-e.sigma)},
          {"sigma", Num(e.sigma)},
          {"rho", Num(e.rho)},
          {"k1", Num(e.k1)},
          {"k2", Num(e.k2)},
          {"alpha", Num(e.alpha)},
          {"lambda", Num(e.lambda)},
          {"settling_bound_s", Num(e.settling_bound_s)},
          {"certified", e.certified},
          {"region",
           {{"fraction", Num(e.region_fraction)},
            {"level", Num(e.region_level)},
            {"eta", Num(e.region_eta)},
            {"settling_bound_s", Num(e.region_settling_bound_s)},
            {"P", MatrixToJson(e.region_P)},
            {"what",
             "the largest sublevel set {V_r < level * max V_r} of the data's states on "
             "which D certifies the decrease"}}},
          {"satisfied_fraction", Num(e.satisfied_fraction)},
          {"num_violations", e.num_violations},
          {"worst", worst},
          {"b", Num(e.b)},
          {"b_rms", Num(e.b_rms)},
          {"vdot_rms", Num(e.vdot_rms)},
          {"b_heldout", Num(e.b_heldout)},
          {"b_rms_heldout", Num(e.b_rms_heldout)},
          {"heldout_satisfied_fraction", Num(e.heldout_satisfied_fraction)},
          {"num_pairs", e.num_pairs},
          {"num_heldout_pairs", e.num_heldout_pairs},
          {"num_states", e.num_states},
          {"num_heldout_states", e.num_heldout_states},
          {"num_excluded", e.num_excluded},
          {"state_norm_floor", e.state_norm_floor},
          {"ridge", e.ridge},
          {"cv_rms", Num(e.cv_rms)},
          {"action_excitation", Num(e.action_excitation)},
          {"solver_status", e.solver_status},
          {"rounds", e.rounds},
          {"iterations", e.iterations},
          {"solves", e.solves},
          {"seconds", e.seconds},
          {"bound", "|x(t)| <= alpha |x(0)| exp(-lambda t) where D is right (Theorem 1)"}};
}

json ToJson(const IterationRecord& r) {
  json j = {{"k", r.k},
            {"num_trajectories", r.num_trajectories},
            {"num_d_samples", r.num_d_samples},
            {"eta", Num(r.eta)},
            {"eta_norm", Num(r.eta_norm)},
            {"eta_rate", Num(r.eta_rate)},
            {"median_rate", Num(r.median_rate)},
            {"a", Num(r.a)},
            {"certified", r.certified},
            {"satisfied_fraction", Num(r.satisfied_fraction)},
            {"region_fraction", Num(r.region_fraction)},
            {"settling_bound_s", Num(r.settling_bound_s)},
            {"solver_status", r.solver_status},
            {"b", Num(r.b)},
            {"b_rms", Num(r.b_rms)},
            {"b_rms_heldout", Num(r.b_rms_heldout)},
            {"heldout_satisfied_fraction", Num(r.heldout_satisfied_fraction)},
            {"trust_region", Num(r.trust_region)},
            {"eta_policy_before", Num(r.eta_policy_before)},
            {"eta_policy", Num(r.eta_policy)},
            {"policy_satisfied_fraction", Num(r.policy_satisfied_fraction)},
            {"policy_loss", Num(r.policy_loss)},
            {"drift", Num(r.drift)},
            {"candidate_eta", Num(r.candidate_eta)},
            {"candidate_certified", r.candidate_certified},
            {"policy_accepted", r.policy_accepted},
            {"seconds", r.seconds}};
  if (r.closed_loop_converged_fraction >= 0) {
    j["closed_loop_converged_fraction"] = r.closed_loop_converged_fraction;
    j["closed_loop_median_settling_time"] = Num(r.closed_loop_median_settling_time);
    j["candidate_converged_fraction"] = r.candidate_converged_fraction;
    j["candidate_median_settling_time"] = Num(r.candidate_median_settling_time);
  }
  return j;
}

json ToJson(const DLearningOptions& o) {
  return {
      {"hidden", o.hidden},
      {"layers", o.layers},
      {"evaluation", ToJson(o.evaluation)},
      {"policy_steps", o.policy_steps},
      {"policy_learning_rate", o.policy_learning_rate},
      {"trust_region", o.trust_region < 0 ? json("derived from the data") : json(o.trust_region)},
      {"trust_weight", o.trust_weight},
      {"mean_weight", o.mean_weight},
      {"target_quantile", o.target_quantile},
      {"softmin_temperature", o.softmin_temperature},
      {"bc_steps", o.bc_steps},
      {"batch_size", o.batch_size},
      {"max_iterations", o.max_iterations},
      {"stop_tolerance", o.stop_tolerance},
      {"seed", o.seed}};
}

json ToJson(const ClosedLoopSummary& s) {
  return {{"count", s.count},
          {"converged_fraction", Num(s.converged_fraction)},
          {"median_settling_time", Num(s.median_settling_time)},
          {"median_decay_rate", Num(s.median_decay_rate)},
          {"median_final_norm", Num(s.median_final_norm)},
          {"max_overshoot", Num(s.max_overshoot)}};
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

void WriteJson(const std::filesystem::path& path, const json& j) {
  WriteFileAtomic(path, j.dump(2) + "\n");
}

json WithFormat(json j, const std::string& format, int schema_version) {
  j["format"] = format;
  j["schema_version"] = schema_version;
  return j;
}

std::string ProgressLine(const IterationRecord& r, int max_iterations, double elapsed_s) {
  char buf[512];
  const double per_iter = elapsed_s / (r.k + 1);
  std::snprintf(buf, sizeof(buf),
                "iteration %d/%d  c_k: eta=%.4g 1/s %s (%.1f%% of states, region %.1f%%, T2%% <= "
                "%.3g s), D fit rms %.3g (held-out %.3g)  "
                "candidate: eta %.4g 1/s%s (trust %.3g, drift %.3g)  %.1f s, ETA <= %.0f s",
                r.k + 1, max_iterations, r.eta, r.certified ? "certified" : "not certified",
                100 * r.satisfied_fraction, 100 * r.region_fraction, r.settling_bound_s, r.b_rms,
                r.b_rms_heldout, r.candidate_eta,
                r.policy_accepted ? " kept" : " rejected, trust region halved", r.trust_region,
                r.drift, elapsed_s, per_iter * (max_iterations - r.k - 1));
  std::string line = buf;
  if (r.closed_loop_converged_fraction >= 0) {
    std::snprintf(buf, sizeof(buf), "  closed loop: %.0f%% converged, settling %.2f s",
                  100 * r.candidate_converged_fraction, r.candidate_median_settling_time);
    line += buf;
  }
  return line;
}

}  // namespace cwp
