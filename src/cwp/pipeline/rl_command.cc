// `cwp train-rl`: the reinforcement-learning baselines of the paper's comparison
// (rl/offline_rl.h).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/pipeline/commands.h"
#include "cwp/plot/figure.h"
#include "cwp/report/progress.h"
#include "cwp/report/report.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// The (x, u) pairs of the data at the 20th, 50th, 80th and 95th percentiles of |x|.
std::vector<std::pair<Eigen::VectorXd, Eigen::VectorXd>> PercentileStates(const Dataset& data) {
  std::vector<std::pair<Eigen::VectorXd, Eigen::VectorXd>> picks;  // (x, u)
  std::vector<double> norms;
  std::vector<std::pair<int, int>> where;
  for (int j = 0; j < static_cast<int>(data.trajectories.size()); ++j)
    for (int i = 0; i + 1 < data.trajectories[j].size(); ++i) {
      norms.push_back(data.trajectories[j].x.row(i).norm());
      where.emplace_back(j, i);
    }
  std::vector<int> order(norms.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return norms[a] < norms[b]; });
  for (double q : {0.2, 0.5, 0.8, 0.95}) {
    const auto [j, i] = where[order[static_cast<size_t>(q * (order.size() - 1))]];
    picks.emplace_back(data.trajectories[j].x.row(i).transpose(),
                       data.trajectories[j].u.row(i).transpose());
  }
  return picks;
}

// Q along each action component at a few states of the data: where the critic
// is defined (the data's action, marked) and where the actor looks (its action).
// An offline critic that rises away from the data's actions is the failure the
// actor then follows (extrapolation error).
json QSlices(const RlTrainer& t, const Dataset& data, const fs::path& png,
             const std::string& title) {
  const auto picks = PercentileStates(data);
  const Policy actor = t.actor();
  const Eigen::VectorXd u_max = actor.action_bound();
  const int K = 41, m = data.m;
  std::vector<PlotPanel> panels;
  json out = json::array();
  for (size_t s = 0; s < picks.size(); ++s) {
    const auto& [x, u] = picks[s];
    const Eigen::VectorXd pi = actor.Act(x);
    PlotPanel p;
    p.title = "state at the " +
              std::to_string(
                  static_cast<int>(std::round(100 * std::vector<double>{0.2, 0.5, 0.8, 0.95}[s]))) +
              "th percentile of |x|";
    p.xlabel = "action component / u_max (others at the data's action)";
    p.ylabel = "Q";
    json slice = {{"x_norm", x.norm()},
                  {"data_action", std::vector<double>(u.data(), u.data() + m)},
                  {"actor_action", std::vector<double>(pi.data(), pi.data() + m)},
                  {"components", json::array()}};
    for (int c = 0; c < m; ++c) {
      Eigen::MatrixXd xs = x.transpose().replicate(K, 1), us = u.transpose().replicate(K, 1);
      PlotLine l;
      for (int k = 0; k < K; ++k) {
        const double a = -1.0 + 2.0 * k / (K - 1);
        us(k, c) = a * u_max(c);
        l.x.push_back(a);
      }
      const Eigen::VectorXd qv = t.Q(xs, us);
      l.y.assign(qv.data(), qv.data() + K);
      l.color = PaletteColor(c);
      l.label = "u" + std::to_string(c + 1);
      PlotLine data_pt, actor_pt;
      const Eigen::MatrixXd one_x = x.transpose();
      Eigen::MatrixXd one_u = u.transpose();
      data_pt.x = {u(c) / u_max(c)};
      data_pt.y = {t.Q(one_x, one_u)(0)};
      data_pt.markers = true;
      data_pt.line = false;
      data_pt.color = l.color;
      one_u(0, c) = pi(c);
      actor_pt.x = {pi(c) / u_max(c)};
      actor_pt.y = {t.Q(one_x, one_u)(0)};
      actor_pt.markers = true;
      actor_pt.line = false;
      actor_pt.dashed = true;
      actor_pt.color = {0, 0, 0};
      if (c == 0) {
        data_pt.label = "data's action";
        actor_pt.label = "actor's action";
      }
      p.lines.push_back(l);
      p.lines.push_back(data_pt);
      p.lines.push_back(actor_pt);
      slice["components"].push_back({{"a_over_u_max", l.x}, {"q", l.y}});
    }
    panels.push_back(p);
    out.push_back(slice);
  }
  WriteFigurePng(png, panels,
                 {.title = title + ": Q along the actions",
                  .columns = 2,
                  .panel_width_px = 520,
                  .panel_height_px = 380});
  return out;
}

}  // namespace

void WriteRlOutputs(const TrainRlCommand& c, const RlTrainer& t, const Dataset& data,
                    const json& extra) {
  EnsureDirectory(c.out);
  t.Save(c.out);
  const std::string name = ToString(c.options.algorithm);
  PlotPanel loss, q;
  loss.title = t.has_critic() ? "critic loss" : "cloning loss";
  loss.xlabel = q.xlabel = "gradient step";
  loss.ylabel = "loss";
  loss.log_y = true;
  q.title = "mean Q(e, c(e)) on the minibatches";
  q.ylabel = "Q";
  PlotLine l, mq;
  json history = json::array();
  for (const auto& h : t.history()) {
    l.x.push_back(h.step);
    l.y.push_back(h.critic_loss);
    mq.x.push_back(h.step);
    mq.y.push_back(h.mean_q);
    history.push_back({{"step", h.step},
                       {"critic_loss", h.critic_loss},
                       {"mean_q", h.mean_q},
                       {"actor_loss", h.actor_loss},
                       {"seconds", h.seconds}});
  }
  l.color = mq.color = PaletteColor(0);
  loss.lines.push_back(l);
  q.lines.push_back(mq);
  loss.legend = q.legend = false;
  std::vector<PlotPanel> panels = {loss};
  if (t.has_critic()) panels.push_back(q);
  WriteFigurePng(c.out / "training.png", panels,
                 {.title = name, .columns = 2, .panel_width_px = 520, .panel_height_px = 380});
  json report = {{"format", "cwp-rl-report"},
                 {"schema_version", 1},
                 {"algorithm", name},
                 {"data", c.data.string()},
                 {"num_trajectories", data.trajectories.size()},
                 {"num_transitions", t.num_transitions()},
                 {"n", data.n},
                 {"m", data.m},
                 {"options", RlOptionsJson(c.options)},
                 {"seed", c.options.seed},
                 {"reward",
                  {{"formula", "r = -(|x|^2 / X2 + action_weight |u|^2 / U2)"},
                   {"X2", t.state_scale2()},
                   {"U2", t.action_scale2()},
                   {"mean_reward", t.mean_reward()}}},
                 {"final_critic_loss", t.history().empty() ? 0.0 : t.history().back().critic_loss},
                 {"final_mean_q", t.history().empty() ? 0.0 : t.history().back().mean_q},
                 {"history", history},
                 {"seconds", t.seconds()},
                 {"provenance", ProvenanceJson("train-rl")}};
  if (t.has_critic()) report["q_slices"] = QSlices(t, data, c.out / "q_slices.png", name);
  for (auto it = extra.begin(); it != extra.end(); ++it) report[it.key()] = *it;
  WriteFileAtomic(c.out / "report.json", report.dump(1) + "\n");
}

int RunTrainRlCommand(const TrainRlCommand& c) {
  c.options.Validate();
  CheckOutputDirectory(c.out);
  const Dataset data = ReadCsv(c.data);
  CWP_THROW_IF(data.m < 1, c.data.string(),
               ": no action columns u1..um (reinforcement learning learns from actions)");
  const std::string label =
      c.label.empty() ? "train-rl " + std::string(ToString(c.options.algorithm)) : c.label;
  if (!c.quiet)
    std::fprintf(stderr, "[%s] %s: %zu trajectories, %d samples, n=%d, m=%d, seed %llu\n",
                 label.c_str(), c.data.string().c_str(), data.trajectories.size(),
                 data.num_samples(), data.n, data.m,
                 static_cast<unsigned long long>(c.options.seed));
  try {
    RlTrainer t(data, c.options);
    Progress progress(label, c.quiet);
    t.Train(c.options.steps, [&](const RlProgress& p, int total) {
      char detail[80];
      std::snprintf(detail, sizeof detail, "steps  critic loss %.4g  mean Q %.4g", p.critic_loss,
                    p.mean_q);
      progress.Update(p.step, total, detail);
    });
    WriteRlOutputs(c, t, data, json::object());
    if (!c.quiet)
      std::fprintf(stderr, "[%s] %d steps, critic loss %.4g, mean Q %.4g; wrote %s (%.1f s)\n",
                   label.c_str(), c.options.steps, t.history().back().critic_loss,
                   t.history().back().mean_q, c.out.string().c_str(), t.seconds());
  } catch (const Error& e) {
    throw Error(c.data.string() + ": " + e.what());
  }
  return 0;
}

}  // namespace cwp
