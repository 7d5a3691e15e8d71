#include "cwp/pipeline/system_commands.h"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/dlearning/dlearning_json.h"
#include "cwp/pipeline/camera_setup.h"
#include "cwp/pipeline/commands.h"
#include "cwp/report/report.h"
#include "cwp/systems/lqr.h"
#include "cwp/version.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
json Num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json ComparisonJson(const ControllerComparison& c) {
  json j = ToJson(c.summary);
  j["median_cost"] = Num(c.median_cost);
  return j;
}
}  // namespace

int RunLogCommand(const LogCommand& c) {
  const auto system = MakeSystem(c.system);
  CheckOutputDirectory(c.out);
  CWP_THROW_IF(c.grid < 1, "--grid must be >= 1, got ", c.grid);
  RolloutOptions o;
  o.sample_period = c.sample_period_s > 0 ? c.sample_period_s : system->default_sample_period();
  o.horizon = c.horizon_s > 0 ? c.horizon_s : system->default_horizon();
  o.exploration = ParseExplorationKind(c.exploration);
  o.exploration_noise = c.noise;
  o.exploration_hold_s = c.hold_s;
  o.exploration_tau_s = c.tau_s;
  o.Validate();
  Controller controller = [&](const Eigen::VectorXd& x) { return system->NominalControl(x); };
  std::string source = "c_0 (the system's nominal law)";
  if (!c.policy.empty()) {
    const Policy p = Policy::Load(c.policy);
    CWP_THROW_IF(p.state_dim() != system->state_dim() || p.action_dim() != system->action_dim(),
                 c.policy.string(), ": policy has n=", p.state_dim(), ", m=", p.action_dim(),
                 " but system '", c.system, "' has n=", system->state_dim(),
                 ", m=", system->action_dim());
    controller = p.AsController();
    source = c.policy.string();
  }
  const Dataset data =
      RolloutMany(*system, controller, system->GridStarts(c.grid), o, c.seed, "traj");
  const json config = {{"system", c.system},
                       {"controller", source},
                       {"exploration", ExplorationKindName(o.exploration)},
                       {"noise", c.noise},
                       {"hold_s", c.hold_s},
                       {"tau_s", c.tau_s},
                       {"grid", c.grid},
                       {"sample_period_s", o.sample_period},
                       {"horizon_s", o.horizon},
                       {"seed", c.seed},
                       {"num_trajectories", data.trajectories.size()},
                       {"num_samples", data.num_samples()},
                       {"program", kProgram}};
  WriteCsv(c.out / "log.csv", data);
  WriteJson(c.out / "log.json", WithFormat(config, "cwp-log", 1));
  if (!c.quiet)
    std::fprintf(stderr, "[log %s] %zu trajectories, %d samples, %s exploration %.3g; wrote %s\n",
                 c.system.c_str(), data.trajectories.size(), data.num_samples(),
                 ExplorationKindName(o.exploration), c.noise, (c.out / "log.csv").string().c_str());
  return 0;
}

namespace {

// The LQR optimum of J = int |x|^2 + |u|^2 dt on the linearization (solved from
// c_0's gain), clamped to the action bound, with its A, B and K for the report.
struct Lqr {
  Eigen::MatrixXd A, B, K;
  Controller controller;
};
Lqr MakeLqr(const System& system, const Controller& nominal) {
  const int n = system.state_dim(), m = system.action_dim();
  Lqr l;
  Linearize(system, &l.A, &l.B);
  const Eigen::MatrixXd K0 = -LinearizeController(nominal, n);
  l.K = SolveLqr(l.A, l.B, Eigen::MatrixXd::Identity(n, n), Eigen::MatrixXd::Identity(m, m), K0);
  l.controller = [K = l.K, bound = system.action_bound()](const Eigen::VectorXd& x) {
    Eigen::VectorXd u = -K * x;
    for (int j = 0; j < u.size(); ++j) u(j) = std::clamp(u(j), -bound(j), bound(j));
    return u;
  };
  return l;
}

// The learned D against the system's true derivative of V on held-out states and actions.
json DCheckJson(const System& system, const CompareCommand& c, const Eigen::VectorXd& u_max) {
  const DFunction d = DFunction::Load(c.policy);
  const DTruthCheck check = CheckDAgainstTruth(system, d, u_max, c.starts, c.seed + 2);
  return {{"samples", check.samples},
          {"d_relative_rms", check.d_relative_rms},
          {"grad_u_relative_rms", check.grad_relative_rms},
          {"d_true_rms_over_norm2", check.d_true_rms},
          {"truth", "D_true(x,u) = 2x'P f(x,u) with the learned P; held-out states and actions"}};
}

}  // namespace

int RunCompareCommand(const CompareCommand& c) {
  const auto system = MakeSystem(c.system);
  CheckOutputDirectory(c.out);
  CWP_THROW_IF(c.starts < 1, "--starts must be >= 1, got ", c.starts);
  const int n = system->state_dim(), m = system->action_dim();
  const Policy learned = Policy::Load(c.policy);
  CWP_THROW_IF(learned.state_dim() != n || learned.action_dim() != m, c.policy.string(),
               ": policy has n=", learned.state_dim(), ", m=", learned.action_dim(),
               " but system '", c.system, "' has n=", n, ", m=", m);
  std::vector<std::pair<std::string, Controller>> controllers;
  const Controller nominal = [&](const Eigen::VectorXd& x) { return system->NominalControl(x); };
  controllers.emplace_back("c0", nominal);
  if (fs::exists(c.policy / "initial_policy" / "policy.json"))
    controllers.emplace_back("clone", Policy::Load(c.policy / "initial_policy").AsController());
  controllers.emplace_back("learned", learned.AsController());
  const Lqr lqr = MakeLqr(*system, nominal);
  controllers.emplace_back("lqr", lqr.controller);

  RolloutOptions rollout;
  rollout.sample_period = system->default_sample_period();
  rollout.horizon = c.horizon_s > 0 ? c.horizon_s : system->default_horizon();
  const auto inside = system->RandomStarts(c.starts, c.seed);
  const auto outside = ExtrapolationStarts(*system, c.starts, c.seed + 1, c.extrapolation);
  const auto in_rows = CompareControllers(*system, controllers, inside, rollout);
  const auto out_rows = CompareControllers(*system, controllers, outside, rollout);
  json rows = json::object();
  for (size_t k = 0; k < in_rows.size(); ++k)
    rows[in_rows[k].name] = {{"held_out", ComparisonJson(in_rows[k])},
                             {"extrapolation", ComparisonJson(out_rows[k])}};
  json report = {{"system", c.system},
                 {"policy", c.policy.string()},
                 {"starts", c.starts},
                 {"seed", c.seed},
                 {"extrapolation_factor", c.extrapolation},
                 {"horizon_s", rollout.horizon},
                 {"sample_period_s", rollout.sample_period},
                 {"settling", "2% of |x0|"},
                 {"cost", "median over starts of sum (|x|^2 + |u|^2) dt / |x0|^2 [s]"},
                 {"lqr",
                  {{"Q", "I"},
                   {"R", "I"},
                   {"K", MatrixToJson(lqr.K)},
                   {"A", MatrixToJson(lqr.A)},
                   {"B", MatrixToJson(lqr.B)}}},
                 {"controllers", rows},
                 {"program", kProgram}};
  if (fs::exists(c.policy / "dfunction.json"))
    report["d_check"] = DCheckJson(*system, c, learned.action_bound());
  // The learned policy's seed and options, so that the comparison names what it compared.
  if (fs::exists(c.policy / "report.json")) {
    const json learn = ParseConfig(c.policy / "report.json");
    report["learn"] = {{"seed", learn.value("seed", json())},
                       {"options", learn.value("options", json())},
                       {"provenance", learn.value("provenance", json())}};
  }
  WriteJson(c.out / "compare.json", WithFormat(report, "cwp-compare", 1));
  if (!c.quiet) {
    std::fprintf(stderr, "[compare %s] %d held-out starts inside the box | %d outside (x%.2f)\n",
                 c.system.c_str(), c.starts, c.starts, c.extrapolation);
    for (size_t k = 0; k < in_rows.size(); ++k)
      std::fprintf(stderr,
                   "  %-8s converged %5.1f%% settling %.2f s cost %.3g s | converged %5.1f%% "
                   "settling %.2f s\n",
                   in_rows[k].name.c_str(), 100 * in_rows[k].summary.converged_fraction,
                   in_rows[k].summary.median_settling_time, in_rows[k].median_cost,
                   100 * out_rows[k].summary.converged_fraction,
                   out_rows[k].summary.median_settling_time);
    if (report.contains("d_check"))
      std::fprintf(stderr, "  D against the truth: relative rms %.3g, dD/du %.3g\n",
                   report["d_check"]["d_relative_rms"].get<double>(),
                   report["d_check"]["grad_u_relative_rms"].get<double>());
  }
  return 0;
}

}  // namespace cwp
