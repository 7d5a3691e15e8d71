#include "cwp/dlearning/dlearning_json.h"

#include <cstdio>

#include "cwp/core/json_write.h"
#include "cwp/lyapunov/lyapunov_json.h"

namespace cwp {
using json = nlohmann::json;

json ToJson(const IterationRecord& r) {
  json j = {{"k", r.k},
            {"num_trajectories", r.num_trajectories},
            {"num_d_samples", r.num_d_samples},
            {"eta", JsonFinite(r.eta)},
            {"eta_norm", JsonFinite(r.eta_norm)},
            {"eta_rate", JsonFinite(r.eta_rate)},
            {"median_rate", JsonFinite(r.median_rate)},
            {"a", JsonFinite(r.a)},
            {"certified", r.certified},
            {"satisfied_fraction", JsonFinite(r.satisfied_fraction)},
            {"region_fraction", JsonFinite(r.region_fraction)},
            {"settling_bound_s", JsonFinite(r.settling_bound_s)},
            {"solver_status", r.solver_status},
            {"b", JsonFinite(r.b)},
            {"b_rms", JsonFinite(r.b_rms)},
            {"b_rms_heldout", JsonFinite(r.b_rms_heldout)},
            {"heldout_satisfied_fraction", JsonFinite(r.heldout_satisfied_fraction)},
            {"trust_region", JsonFinite(r.trust_region)},
            {"eta_policy_before", JsonFinite(r.eta_policy_before)},
            {"eta_policy", JsonFinite(r.eta_policy)},
            {"policy_satisfied_fraction", JsonFinite(r.policy_satisfied_fraction)},
            {"policy_loss", JsonFinite(r.policy_loss)},
            {"drift", JsonFinite(r.drift)},
            {"candidate_eta", JsonFinite(r.candidate_eta)},
            {"candidate_certified", r.candidate_certified},
            {"policy_accepted", r.policy_accepted},
            {"seconds", r.seconds}};
  if (r.closed_loop_converged_fraction >= 0) {
    j["closed_loop_converged_fraction"] = r.closed_loop_converged_fraction;
    j["closed_loop_median_settling_time"] = JsonFinite(r.closed_loop_median_settling_time);
    j["candidate_converged_fraction"] = r.candidate_converged_fraction;
    j["candidate_median_settling_time"] = JsonFinite(r.candidate_median_settling_time);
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
          {"converged_fraction", JsonFinite(s.converged_fraction)},
          {"median_settling_time", JsonFinite(s.median_settling_time)},
          {"median_decay_rate", JsonFinite(s.median_decay_rate)},
          {"median_final_norm", JsonFinite(s.median_final_norm)},
          {"max_overshoot", JsonFinite(s.max_overshoot)}};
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
