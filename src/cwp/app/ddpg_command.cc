// `cwp train-ddpg`: the DDPG baseline of the paper's comparison (ddpg.h).
#include <chrono>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "cwp/app/commands.h"
#include "cwp/app/report.h"
#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/plot/figure.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

json ToJson(const DdpgOptions& o) {
  return {{"hidden", o.hidden},
          {"layers", o.layers},
          {"steps", o.steps},
          {"batch_size", o.batch_size},
          {"actor_learning_rate", o.actor_learning_rate},
          {"critic_learning_rate", o.critic_learning_rate},
          {"tau", o.tau},
          {"gamma", o.gamma},
          {"action_weight", o.action_weight},
          {"clip_targets", o.clip_targets},
          {"behaviour_clone_steps", o.behaviour_clone_steps},
          {"seed", o.seed},
          {"num_threads", o.num_threads}};
}

}  // namespace

int RunTrainDdpgCommand(const TrainDdpgCommand& c) {
  c.options.Validate();
  CheckOutputDirectory(c.out);
  const Dataset data = ReadCsv(c.data);
  CWP_THROW_IF(data.m < 1, c.data.string(), ": no action columns u1..um (DDPG learns from actions)");
  if (!c.quiet)
    std::fprintf(stderr, "[train-ddpg] %s: %zu trajectories, %d samples, n=%d, m=%d, seed %llu\n",
                 c.data.string().c_str(), data.trajectories.size(), data.num_samples(), data.n, data.m,
                 static_cast<unsigned long long>(c.options.seed));
  auto last_print = std::chrono::steady_clock::now() - std::chrono::seconds(1);
  DdpgResult r;
  try {
    r = TrainDdpg(data, c.options, [&](const DdpgProgress& p, int total) {
      const auto now = std::chrono::steady_clock::now();
      if (c.quiet || (now - last_print < std::chrono::milliseconds(250) && p.step != total)) return;
      last_print = now;
      const int width = 24, filled = static_cast<int>(static_cast<long>(width) * p.step / total);
      const double eta = p.seconds / p.step * (total - p.step);
      std::fprintf(stderr, "\r[train-ddpg] [%s%s] %d/%d  critic loss %.4g  mean Q %.4g  elapsed %s  ETA %s   ",
                   std::string(filled, '#').c_str(), std::string(width - filled, '.').c_str(), p.step, total,
                   p.critic_loss, p.mean_q, FormatDuration(p.seconds).c_str(), FormatDuration(eta).c_str());
      if (p.step == total) std::fprintf(stderr, "\n");
      std::fflush(stderr);
    });
  } catch (const Error& e) {
    throw Error(c.data.string() + ": " + e.what());
  }
  EnsureDirectory(c.out);
  r.Save(c.out);

  PlotPanel loss, q;
  loss.title = "critic loss (mean squared TD error)";
  loss.xlabel = q.xlabel = "gradient step";
  loss.ylabel = "loss";
  loss.log_y = true;
  q.title = "mean Q(e, c(e)) on the minibatches";
  q.ylabel = "Q";
  PlotLine l, m;
  json history = json::array();
  for (const auto& h : r.history) {
    l.x.push_back(h.step);
    l.y.push_back(h.critic_loss);
    m.x.push_back(h.step);
    m.y.push_back(h.mean_q);
    history.push_back({{"step", h.step}, {"critic_loss", h.critic_loss}, {"mean_q", h.mean_q}, {"seconds", h.seconds}});
  }
  l.color = m.color = PaletteColor(0);
  loss.lines.push_back(l);
  q.lines.push_back(m);
  loss.legend = q.legend = false;
  WriteFigurePng(c.out / "training.png", {loss, q}, {.title = "DDPG (offline)", .columns = 2, .panel_width_px = 520, .panel_height_px = 380});

  const json report = {
      {"format", "cwp-ddpg-report"},
      {"data", c.data.string()},
      {"num_trajectories", data.trajectories.size()},
      {"num_transitions", r.num_transitions},
      {"n", data.n},
      {"m", data.m},
      {"options", ToJson(c.options)},
      {"seed", c.options.seed},
      {"reward", {{"formula", "r = -(|x|^2 / X2 + action_weight |u|^2 / U2)"},
                  {"X2", r.state_scale2},
                  {"U2", r.action_scale2},
                  {"mean_reward", r.mean_reward}}},
      {"final_critic_loss", r.history.back().critic_loss},
      {"final_mean_q", r.history.back().mean_q},
      {"history", history},
      {"seconds", r.seconds},
      {"provenance", {{"program", "cwp 0.1.0"}, {"command", "train-ddpg"}}}};
  WriteFileAtomic(c.out / "ddpg_report.json", report.dump(1) + "\n");
  if (!c.quiet)
    std::fprintf(stderr, "[train-ddpg] %d steps, critic loss %.4g, mean Q %.4g; wrote %s (%.1f s)\n",
                 c.options.steps, r.history.back().critic_loss, r.history.back().mean_q, c.out.string().c_str(),
                 r.seconds);
  return 0;
}

}  // namespace cwp
