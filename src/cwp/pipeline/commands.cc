#include "cwp/pipeline/commands.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/dlearning/dlearning_json.h"
#include "cwp/report/exit_codes.h"
#include "cwp/report/report.h"
#include "cwp/report/svg_plot.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

ProgressCallback MakeProgress(bool quiet, int max_iterations, const std::string& tag) {
  if (quiet) return {};
  const auto t0 = Clock::now();
  return [t0, max_iterations, tag](const IterationRecord& r) {
    const double elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
    std::fprintf(stderr, "[%s] %s\n", tag.c_str(),
                 ProgressLine(r, max_iterations, elapsed).c_str());
    std::fflush(stderr);
  };
}

json IterationsJson(const DLearningResult& r) {
  json its = json::array();
  for (const auto& it : r.iterations) its.push_back(ToJson(it));
  return its;
}

}  // namespace

void WriteLearnOutputs(const fs::path& out, const std::string& mode, const std::string& data_label,
                       const Dataset& data, const DLearningOptions& options,
                       const DLearningResult& r, const json& extra) {
  r.policy.Save(out);
  r.initial_policy.Save(out / "initial_policy");
  for (size_t k = 0; k < r.iteration_policies.size(); ++k)
    r.iteration_policies[k].Save(out / "iterations" / std::to_string(k + 1));
  r.d_function.Save(out);
  json lyap = ToJson(r.evaluation);
  lyap["data"] = data_label;
  lyap["policy"] = "the final policy (policy.pt)";
  WriteJson(out / "lyapunov.json", WithFormat(lyap, "cwp-policy-evaluation", 1));
  const auto& last = r.iterations.back();
  json report = {
      {"mode", mode},
      {"data", data_label},
      {"num_trajectories", data.trajectories.size()},
      {"num_samples", data.num_samples()},
      {"n", data.n},
      {"m", data.m},
      {"options", ToJson(options)},
      {"seed", options.seed},
      {"trust_region", r.trust_region},
      {"support", r.support},
      {"trust_region_source",
       options.trust_region < 0 ? "derived: the logged actions' spread around c_0" : "given"},
      {"clone",
       {{"validation_loss", r.clone.validation_loss},
        {"steps", r.clone.steps},
        {"method", r.clone.method},
        {"residual_autocorrelation", r.clone.residual_autocorrelation},
        {"instrument_lag", r.clone.instrument_lag},
        {"alternative", r.clone.alternative},
        {"alternative_eta", r.clone.alternative_eta}}},
      {"iterations", IterationsJson(r)},
      {"stop_reason", r.stop_reason},
      {"initial_evaluation", ToJson(r.initial_evaluation)},
      {"evaluation", ToJson(r.evaluation)},
      {"eta_policy", last.eta_policy},
      {"policy_satisfied_fraction", r.evaluation.satisfied_fraction},
      {"heldout_satisfied_fraction", r.evaluation.heldout_satisfied_fraction},
      {"seconds", r.seconds},
      {"provenance", ProvenanceJson(mode == "offline" ? "learn" : "run (online)")}};
  if (r.has_data_certificate) {
    report["data_certificate"] = ToJson(r.data_certificate);
    report["data_certificate"]["what"] =
        "the strict program on the logged pairs: V decreasing along every pair of the log itself";
  }
  for (const auto& [k, v] : extra.items()) report[k] = v;
  WriteJson(out / "report.json", WithFormat(report, "cwp-learn-report", 1));
}

Dataset ReadLearningData(const std::vector<fs::path>& files) {
  CWP_THROW_IF(files.empty(), "--data: at least one trajectory CSV is required");
  Dataset all;
  for (size_t k = 0; k < files.size(); ++k) {
    Dataset d = ReadCsv(files[k]);
    if (files.size() > 1)
      for (auto& tr : d.trajectories)
        tr.label = std::string("f").append(std::to_string(k)).append(":").append(tr.label);
    if (k == 0) {
      all = std::move(d);
      continue;
    }
    CWP_THROW_IF(d.n != all.n || d.m != all.m, files[k].string(), ": has n=", d.n, ", m=", d.m,
                 " but ", files[0].string(), " has n=", all.n, ", m=", all.m);
    all.has_xdot = all.has_xdot && d.has_xdot;
    all.Append(d);
  }
  return all;
}

int RunLearnCommand(const LearnCommand& c) {
  c.options.Validate();
  CheckOutputDirectory(c.out);
  const Dataset data = ReadLearningData(c.data);
  std::string label;
  for (const auto& f : c.data) label.append(label.empty() ? "" : ",").append(f.string());
  if (!c.quiet)
    std::fprintf(stderr, "[learn] %s: %zu trajectories, %d samples, n=%d, m=%d, seed %llu\n",
                 label.c_str(), data.trajectories.size(), data.num_samples(), data.n, data.m,
                 static_cast<unsigned long long>(c.options.seed));
  DLearningResult r;
  try {
    r = RunOffline(data, c.options, MakeProgress(c.quiet, c.options.max_iterations, "learn"));
  } catch (const Error& e) {
    throw Error(label + ": " + e.what());
  }
  WriteLearnOutputs(c.out, "offline", label, data, c.options, r, json::object());
  if (!c.quiet) {
    if (r.has_data_certificate)
      std::fprintf(stderr, "[learn] the log itself (strict program): %s\n",
                   r.data_certificate.BriefReport().c_str());
    std::fprintf(stderr,
                 "[learn] c_0 = behaviour clone by %s (residual autocorrelation %.2f%s): %s\n",
                 r.clone.method.c_str(), r.clone.residual_autocorrelation,
                 r.clone.instrument_lag > 0
                     ? (", instrument lag " + std::to_string(r.clone.instrument_lag)).c_str()
                     : "",
                 r.initial_evaluation.BriefReport().c_str());
    std::fprintf(stderr, "[learn] learned: %s\n", r.evaluation.BriefReport().c_str());
    std::fprintf(stderr, "[learn] %s; wrote %s (%.1f s)\n", r.stop_reason.c_str(),
                 c.out.string().c_str(), r.seconds);
  }
  return 0;
}

int RunActCommand(const fs::path& policy_dir, std::istream& in, std::ostream& out) {
  const Policy policy = Policy::Load(policy_dir);
  const int n = policy.state_dim(), m = policy.action_dim();
  std::string line;
  int line_no = 1;
  CWP_THROW_IF(!std::getline(in, line), "stdin:1:1: empty input, expected a header x1,...,x", n);
  if (!line.empty() && line.back() == '\r') line.pop_back();
  std::string expected = "x1";
  for (int k = 2; k <= n; ++k) expected += ",x" + std::to_string(k);
  CWP_THROW_IF(line != expected, "stdin:1:1: header '", line.substr(0, 80),
               "' does not match the policy's state, expected '", expected, "'");
  std::string header = "u1";
  for (int k = 2; k <= m; ++k) header += ",u" + std::to_string(k);
  out << header << std::endl;
  Eigen::VectorXd x(n);
  char buf[40];
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    std::stringstream cells(line);
    std::string cell;
    int k = 0;
    while (std::getline(cells, cell, ',')) {
      CWP_THROW_IF(k >= n, "stdin:", line_no, ":", k + 1, ": row has more than ", n, " cells");
      char* end = nullptr;
      const double v = std::strtod(cell.c_str(), &end);
      CWP_THROW_IF(cell.empty() || end != cell.c_str() + cell.size(), "stdin:", line_no, ":", k + 1,
                   ": '", cell, "' is not a number");
      CWP_THROW_IF(!std::isfinite(v), "stdin:", line_no, ":", k + 1, ": '", cell,
                   "' is not finite");
      x(k++) = v;
    }
    CWP_THROW_IF(k != n || (!line.empty() && line.back() == ','), "stdin:", line_no, ":", k + 1,
                 ": row has ", k, " cells, expected ", n);
    const Eigen::VectorXd u = policy.Act(x);
    std::string row;
    for (int j = 0; j < m; ++j) {
      std::snprintf(buf, sizeof(buf), j == 0 ? "%.9g" : ",%.9g", u(j));
      row += buf;
    }
    out << row << std::endl;  // flush every line: another program closes the loop
  }
  return 0;
}

namespace {

ClosedLoopSummary SummarizeClosedLoop(const Dataset& flights) {
  std::vector<ClosedLoopMetrics> metrics;
  for (const auto& tr : flights.trajectories) metrics.push_back(EvaluateTrajectory(tr));
  return Summarize(metrics);
}

json OnlineOptionsJson(const OnlineOptions& o, std::uint64_t eval_seed) {
  json j = OnlineOptionsTable().Write(o);
  j["eval_seed"] = eval_seed;
  return j;
}

}  // namespace

int RunExampleCommand(const ExampleCommand& c) {
  const auto system = MakeSystem(c.system);
  // A sample period or horizon of 0 means the system's own default.
  ExampleCommand cfg = c;
  if (cfg.online.rollout.sample_period == 0)
    cfg.online.rollout.sample_period = system->default_sample_period();
  if (cfg.online.rollout.horizon == 0) cfg.online.rollout.horizon = system->default_horizon();
  cfg.options.Validate();
  cfg.online.Validate();
  CheckOutputDirectory(c.out);
  if (!c.quiet)
    std::fprintf(stderr,
                 "[example %s] online D-learning: %d grid starts, %d iterations max, seed %llu\n",
                 c.system.c_str(), cfg.online.grid_starts, cfg.options.max_iterations,
                 static_cast<unsigned long long>(cfg.options.seed));
  const DLearningResult r =
      RunOnline(*system, cfg.online, cfg.options,
                MakeProgress(c.quiet, cfg.options.max_iterations, "example " + c.system));

  // Closed-loop comparison on held-out random starts (not in the training grid).
  const std::uint64_t eval_seed = cfg.options.seed + 424242;
  const auto starts = system->RandomStarts(cfg.online.eval_starts, eval_seed);
  RolloutOptions eval = cfg.online.rollout;
  eval.exploration_noise = 0.0;
  const Controller nominal = [&](const Eigen::VectorXd& x) { return system->NominalControl(x); };
  const Dataset base = RolloutMany(*system, nominal, starts, eval, eval_seed, "c0_");
  const Dataset learned =
      RolloutMany(*system, r.policy.AsController(), starts, eval, eval_seed, "learned_");
  const ClosedLoopSummary sb = SummarizeClosedLoop(base), sl = SummarizeClosedLoop(learned);
  // Certificate of the learned closed loop on the held-out starts: the strict
  // program on its own clean trajectories (V decreasing along every pair).
  const LyapunovSummary held_out = SolveLyapunov(learned, cfg.options.evaluation.lyapunov);

  r.policy.Save(c.out);
  r.initial_policy.Save(c.out / "initial_policy");
  r.d_function.Save(c.out);
  WriteCsv(c.out / "data.csv", r.data);
  Dataset both = base;
  both.Append(learned);
  WriteCsv(c.out / "closed_loop.csv", both);
  WriteJson(c.out / "lyapunov.json", WithFormat(ToJson(r.evaluation), "cwp-policy-evaluation", 1));
  WriteFileAtomic(c.out / "closed_loop.svg",
                  NormPlotSvg(base, learned,
                              "|x(t)| from " + std::to_string(starts.size()) +
                                  " held-out starts: c0 (grey) vs D-learning (blue)"));
  json report = {{"mode", "online"},
                 {"system", c.system},
                 {"seed", cfg.options.seed},
                 {"options", ToJson(cfg.options)},
                 {"online", OnlineOptionsJson(cfg.online, eval_seed)},
                 {"iterations", IterationsJson(r)},
                 {"stop_reason", r.stop_reason},
                 {"initial_evaluation", ToJson(r.initial_evaluation)},
                 {"evaluation", ToJson(r.evaluation)},
                 {"held_out_lyapunov", ToJson(held_out)},
                 {"closed_loop",
                  {{"c0", ToJson(sb)},
                   {"learned", ToJson(sl)},
                   {"settling_time_ratio", sl.median_settling_time / sb.median_settling_time}}},
                 {"seconds", r.seconds},
                 {"provenance", ProvenanceJson("example " + c.system)}};
  WriteJson(c.out / "report.json", WithFormat(report, "cwp-example-report", 1));
  if (!c.quiet) {
    std::fprintf(stderr,
                 "[example %s] held-out closed loop (%d starts): c0 converged %.0f%%, median "
                 "settling %.2f s | learned converged %.0f%%, median settling %.2f s\n",
                 c.system.c_str(), sb.count, 100 * sb.converged_fraction, sb.median_settling_time,
                 100 * sl.converged_fraction, sl.median_settling_time);
    std::fprintf(stderr, "[example %s] learned policy certificate (held-out): %s\n",
                 c.system.c_str(), held_out.BriefReport().c_str());
    std::fprintf(stderr, "[example %s] wrote %s (%.1f s)\n", c.system.c_str(),
                 c.out.string().c_str(), r.seconds);
  }
  return 0;
}

}  // namespace cwp
