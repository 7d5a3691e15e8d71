#include "cwp/app/report.h"

#include <cmath>
#include <cstdio>

#include "cwp/core/file_util.h"

namespace cwp {
using json = nlohmann::json;

namespace {
// JSON has no inf/nan: write them as null.
json Num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
const char* FormName(LyapunovForm f) {
  return f == LyapunovForm::kDifference ? "difference" : "derivative";
}
}  // namespace

json MatrixToJson(const Eigen::MatrixXd& m) {
  json rows = json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    json row = json::array();
    for (Eigen::Index j = 0; j < m.cols(); ++j) row.push_back(Num(m(i, j)));
    rows.push_back(row);
  }
  return rows;
}

std::string FormatDuration(double s) {
  char buf[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s >= 3600)
    std::snprintf(buf, sizeof(buf), "%dh%02dm", static_cast<int>(s / 3600), static_cast<int>(s / 60) % 60);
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
  return {{"P", MatrixToJson(s.P)},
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
          {"bound", "|x(t)| <= alpha |x(0)| exp(-lambda t) on the data (Theorem 1)"}};
}

json ToJson(const IterationRecord& r) {
  json j = {{"k", r.k},
            {"num_trajectories", r.num_trajectories},
            {"num_d_samples", r.num_d_samples},
            {"eta", Num(r.eta)},
            {"a", Num(r.a)},
            {"certified", r.certified},
            {"solver_status", r.solver_status},
            {"b", Num(r.b)},
            {"b_relative", Num(r.b_relative)},
            {"d_loss", Num(r.d_loss)},
            {"eta_policy_before", Num(r.eta_policy_before)},
            {"eta_policy", Num(r.eta_policy)},
            {"policy_satisfied_fraction", Num(r.policy_satisfied_fraction)},
            {"policy_loss", Num(r.policy_loss)},
            {"seconds", r.seconds}};
  if (r.closed_loop_converged_fraction >= 0) {
    j["closed_loop_converged_fraction"] = r.closed_loop_converged_fraction;
    j["closed_loop_median_settling_time"] = Num(r.closed_loop_median_settling_time);
    j["policy_accepted"] = r.policy_accepted;
    j["candidate_converged_fraction"] = r.candidate_converged_fraction;
    j["candidate_median_settling_time"] = Num(r.candidate_median_settling_time);
    j["candidate_certified"] = r.candidate_certified;
    j["candidate_eta"] = Num(r.candidate_eta);
  }
  return j;
}

json ToJson(const DLearningOptions& o) {
  return {{"hidden", o.hidden},
          {"layers", o.layers},
          {"lyapunov", ToJson(o.lyapunov)},
          {"d_steps", o.d_steps},
          {"d_learning_rate", o.d_learning_rate},
          {"w_b", o.w_b},
          {"w_c", o.w_c},
          {"policy_steps", o.policy_steps},
          {"policy_learning_rate", o.policy_learning_rate},
          {"trust_region", o.trust_region},
          {"trust_weight", o.trust_weight},
          {"mean_weight", o.mean_weight},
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

std::string ProgressLine(const IterationRecord& r, int max_iterations, double elapsed_s) {
  char buf[400];
  const double per_iter = elapsed_s / (r.k + 1);
  std::snprintf(buf, sizeof(buf),
                "iteration %d/%d  V: eta=%.4g 1/s %s  D: b=%.3g loss=%.3g  policy: eta %.4g -> "
                "%.4g 1/s (%.0f%% satisfied)  %.1f s, ETA <= %.0f s",
                r.k + 1, max_iterations, r.eta, r.certified ? "certified" : "not certified", r.b,
                r.d_loss, r.eta_policy_before, r.eta_policy, 100 * r.policy_satisfied_fraction,
                elapsed_s, per_iter * (max_iterations - r.k - 1));
  std::string line = buf;
  if (r.closed_loop_converged_fraction >= 0) {
    std::snprintf(buf, sizeof(buf), "  closed loop: %.0f%% converged, settling %.2f s%s",
                  100 * r.candidate_converged_fraction, r.candidate_median_settling_time,
                  r.policy_accepted ? "" : " -> rejected, kept c_k, trust region halved");
    line += buf;
  }
  return line;
}

}  // namespace cwp
