#include "cwp/dlearning/dlearning_json.h"

#include <cstdio>
#include <limits>

#include "cwp/core/input_limits.h"
#include "cwp/core/json_write.h"
#include "cwp/lyapunov/lyapunov_json.h"

namespace cwp {
using json = nlohmann::json;

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}  // namespace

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
            {"seconds", r.seconds},
            {"improvement_seconds", r.improvement_seconds},
            {"improvement_states", r.improvement_states}};
  if (r.closed_loop_converged_fraction >= 0) {
    j["closed_loop_converged_fraction"] = r.closed_loop_converged_fraction;
    j["closed_loop_median_settling_time"] = JsonFinite(r.closed_loop_median_settling_time);
    j["candidate_converged_fraction"] = r.candidate_converged_fraction;
    j["candidate_median_settling_time"] = JsonFinite(r.candidate_median_settling_time);
  }
  return j;
}

const OptionsTable<DLearningOptions>& DLearningOptionsTable() {
  static const OptionsTable<DLearningOptions> t = [] {
    using O = DLearningOptions;
    const JsonRange learning_rate = JsonRange::OpenClosed(0, 10);
    const JsonRange non_negative = JsonRange::ClosedOpen(0, kInf);
    OptionsTable<O> t("dlearning");
    t.Field("hidden", &O::hidden, "width of the hidden layers of the policy network N_c",
            JsonRange::Closed(1, kMaxNetworkWidth));
    t.Field("layers", &O::layers, "perceptron layers of N_c (the paper: 4)",
            JsonRange::Closed(2, kMaxNetworkLayers));
    t.Sub("evaluation", &O::evaluation, PolicyEvaluationOptionsTable(),
          "the joint policy evaluation (Lyapunov program and D-function fit)");
    t.Field("policy_steps", &O::policy_steps, "Adam steps of policy improvement per iteration",
            JsonRange::Closed(0, 10'000'000));
    t.Field("policy_learning_rate", &O::policy_learning_rate, "Adam step of policy improvement",
            learning_rate);
    t.FieldOrWord("trust_region", &O::trust_region, "derived from the data", -1.0,
                  "delta: allowed |c - c_ref| / u_max per iteration at |x| >= median |x|, or the "
                  "median spread of the logged actions around c_0 there",
                  JsonRange::OpenClosed(0, 1));
    t.Field("trust_weight", &O::trust_weight, "mu, the trust region's weight; 0: none",
            non_negative);
    t.Field("mean_weight", &O::mean_weight, "nu, the mean decrease's weight beside the softmin",
            non_negative);
    t.Field("target_quantile", &O::target_quantile, "q_target: this quantile of q under c_ref",
            JsonRange::Closed(0, 1));
    t.Field("softmin_temperature", &O::softmin_temperature,
            "tau, relative to the median q of c_ref", JsonRange::Open(0, kInf));
    t.Field("bc_steps", &O::bc_steps, "Adam steps of the behaviour clone c_0",
            JsonRange::Closed(1, 10'000'000));
    t.Field("bc_learning_rate", &O::bc_learning_rate, "Adam step of the behaviour clone",
            learning_rate);
    t.Field("batch_size", &O::batch_size, "minibatch of the behaviour clone",
            JsonRange::Closed(1, 1'000'000));
    t.Field("max_iterations", &O::max_iterations, "iterations of Algorithm 1 at most",
            JsonRange::Closed(1, 10000));
    t.Field("stop_tolerance", &O::stop_tolerance,
            "stop when the certified eta changed less than this (relative)", non_negative);
    t.Field("seed", &O::seed, "every generator of the fit derives from it");
    t.Field("num_threads", &O::num_threads, "libtorch threads; 0: all cores",
            JsonRange::Closed(0, 1024));
    return t;
  }();
  return t;
}

const OptionsTable<OnlineOptions>& OnlineOptionsTable() {
  static const OptionsTable<OnlineOptions> t = [] {
    using O = OnlineOptions;
    OptionsTable<O> t("online");
    t.Field("grid_starts", &O::grid_starts, "training start states (the system's grid)",
            JsonRange::Closed(1, 1'000'000));
    t.Field("eval_starts", &O::eval_starts, "held-out starts of the closed-loop evaluation",
            JsonRange::Closed(0, 1'000'000));
    t.Field("exploration_noise", &O::exploration_noise,
            "sigma of the exploratory rollouts, relative to the action bound",
            JsonRange::ClosedOpen(0, kInf));
    t.Field("exploratory_per_start", &O::exploratory_per_start,
            "noisy rollouts per start and iteration", JsonRange::Closed(0, 1'000'000));
    t.Field(
        "sample_period", [](auto& o) -> auto& { return o.rollout.sample_period; },
        "time between recorded samples [s]", JsonRange::Open(0, kInf));
    t.Field(
        "horizon", [](auto& o) -> auto& { return o.rollout.horizon; },
        "duration of each rollout [s]", JsonRange::Open(0, kInf));
    return t;
  }();
  return t;
}

json ToJson(const DLearningOptions& o) { return DLearningOptionsTable().Write(o); }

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
