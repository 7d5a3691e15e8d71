#include "cwp/ddpg/ddpg.h"

#include <chrono>
#include <cmath>
#include <random>

#include <torch/optim/adam.h>
#include <torch/serialize.h>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/dlearning/networks.h"
#include "cwp/learn/threads.h"

namespace cwp {
namespace fs = std::filesystem;

struct DdpgResult::Critic {
  Mlp net{nullptr};
};

namespace {

using Clock = std::chrono::steady_clock;

// theta' <- (1 - tau) theta' + tau theta.
void SoftUpdate(const Mlp& target, const Mlp& source, double tau) {
  torch::NoGradGuard no_grad;
  auto t = target->parameters();
  auto s = source->parameters();
  for (size_t i = 0; i < t.size(); ++i) t[i].mul_(1.0 - tau).add_(s[i], tau);
}

Mlp CloneNet(const Mlp& net) { return Mlp(std::dynamic_pointer_cast<MlpImpl>(net->clone())); }

}  // namespace

void DdpgOptions::Validate() const {
  CWP_THROW_IF(hidden < 1, "ddpg: hidden must be >= 1, got ", hidden);
  CWP_THROW_IF(layers < 2, "ddpg: layers must be >= 2, got ", layers);
  CWP_THROW_IF(steps < 1, "ddpg: steps must be >= 1, got ", steps);
  CWP_THROW_IF(batch_size < 1, "ddpg: batch_size must be >= 1, got ", batch_size);
  CWP_THROW_IF(!(actor_learning_rate > 0) || !(critic_learning_rate > 0),
               "ddpg: learning rates must be > 0");
  CWP_THROW_IF(!(tau > 0 && tau <= 1), "ddpg: tau must be in (0, 1], got ", tau);
  CWP_THROW_IF(!(gamma >= 0 && gamma < 1), "ddpg: gamma must be in [0, 1), got ", gamma);
  CWP_THROW_IF(!(action_weight >= 0), "ddpg: action_weight must be >= 0, got ", action_weight);
  CWP_THROW_IF(behaviour_clone_steps < 0, "ddpg: behaviour_clone_steps must be >= 0, got ", behaviour_clone_steps);
  CWP_THROW_IF(history_points < 1, "ddpg: history_points must be >= 1, got ", history_points);
}

void DdpgResult::Save(const fs::path& dir) const {
  CWP_THROW_IF(!critic, "ddpg: no trained critic to save");
  actor.Save(dir);
  SaveModule(critic->net, dir / "critic.pt");
}

DdpgResult TrainDdpg(const Dataset& data, const DdpgOptions& o, const DdpgProgressCallback& progress) {
  o.Validate();
  data.Validate("ddpg training data");
  CWP_THROW_IF(data.m < 1, "ddpg: the data has no action columns u1..um");
  ConfigureThreads(o.num_threads);
  const auto t0 = Clock::now();
  const int n = data.n, m = data.m;

  // The replay buffer: every consecutive pair.
  int N = 0;
  for (const auto& tr : data.trajectories) N += std::max(0, tr.size() - 1);
  CWP_THROW_IF(N < 1, "ddpg: the data has no transitions (every trajectory has one sample)");
  Eigen::MatrixXd x(N, n), x1(N, n), u(N, m);
  int r = 0;
  for (const auto& tr : data.trajectories)
    for (int i = 0; i + 1 < tr.size(); ++i, ++r) {
      x.row(r) = tr.x.row(i);
      x1.row(r) = tr.x.row(i + 1);
      u.row(r) = tr.u.row(i);
    }
  DdpgResult res;
  res.num_transitions = N;
  res.state_scale2 = std::max(x.rowwise().squaredNorm().mean(), 1e-300);
  res.action_scale2 = std::max(u.rowwise().squaredNorm().mean(), 1e-300);
  const Eigen::VectorXd reward = -(x.rowwise().squaredNorm() / res.state_scale2 +
                                   o.action_weight * u.rowwise().squaredNorm() / res.action_scale2);
  res.mean_reward = reward.mean();
  const double q_min = reward.minCoeff() / (1.0 - o.gamma);
  Eigen::VectorXd u_max = u.cwiseAbs().colwise().maxCoeff().transpose();
  for (int j = 0; j < m; ++j)
    CWP_THROW_IF(!(u_max(j) > 0), "ddpg: action column u", j + 1, " is zero in every sample");

  const torch::Tensor X = EigenToTensor(x), X1 = EigenToTensor(x1), U = EigenToTensor(u),
                      R = EigenToTensor(reward);
  // Actor: the D-learning policy form; critic on scaled inputs.
  auto actor = std::make_shared<Policy::Impl>();
  actor->hidden = o.hidden;
  actor->layers = o.layers;
  actor->x_scale = RmsPerColumn(x);
  actor->u_max = u_max;
  actor->net = MakeMlp(n, o.hidden, m, o.layers, o.seed);
  actor->MakeTensors();
  std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ULL + 7);
  std::uniform_int_distribution<int64_t> pick(0, N - 1);
  std::vector<int64_t> idx(static_cast<size_t>(o.batch_size));
  if (o.behaviour_clone_steps > 0) {
    torch::optim::Adam bc(actor->net->parameters(), torch::optim::AdamOptions(2e-3));
    for (int step = 0; step < o.behaviour_clone_steps; ++step) {
      for (auto& i : idx) i = pick(rng);
      const auto ib = torch::from_blob(idx.data(), {o.batch_size}, torch::kInt64);
      const auto err = (actor->Forward(X.index_select(0, ib)) - U.index_select(0, ib)) / actor->u_max_t;
      const auto loss = (err * err).mean();
      bc.zero_grad();
      loss.backward();
      bc.step();
    }
  }
  auto actor_target = actor->Clone();
  Mlp critic = MakeMlp(n + m, o.hidden, 1, o.layers, o.seed + 1);
  Mlp critic_target = CloneNet(critic);
  const torch::Tensor x_scale = actor->x_scale_t, u_scale = actor->u_max_t;
  auto Q = [&](Mlp& net, const torch::Tensor& xs, const torch::Tensor& us) {
    return net->forward(torch::cat({xs / x_scale, us / u_scale}, 1)).squeeze(1);
  };

  torch::optim::Adam critic_opt(critic->parameters(), torch::optim::AdamOptions(o.critic_learning_rate));
  torch::optim::Adam actor_opt(actor->net->parameters(), torch::optim::AdamOptions(o.actor_learning_rate));
  const int every = std::max(1, o.steps / o.history_points);
  double loss_sum = 0.0, q_sum = 0.0;
  int count = 0;
  for (int step = 1; step <= o.steps; ++step) {
    for (auto& i : idx) i = pick(rng);
    const auto ib = torch::from_blob(idx.data(), {o.batch_size}, torch::kInt64);
    const auto xb = X.index_select(0, ib), x1b = X1.index_select(0, ib), ub = U.index_select(0, ib),
               rb = R.index_select(0, ib).squeeze(1);
    torch::Tensor y;
    {
      torch::NoGradGuard no_grad;
      y = rb + o.gamma * Q(critic_target, x1b, actor_target->Forward(x1b));
      if (o.clip_targets) y = y.clamp(q_min, 0.0);
    }
    const auto critic_loss = (Q(critic, xb, ub) - y).pow(2).mean();
    critic_opt.zero_grad();
    critic_loss.backward();
    critic_opt.step();

    for (auto& p : critic->parameters()) p.set_requires_grad(false);
    const auto q_pi = Q(critic, xb, actor->Forward(xb)).mean();
    actor_opt.zero_grad();
    (-q_pi).backward();
    actor_opt.step();
    for (auto& p : critic->parameters()) p.set_requires_grad(true);

    SoftUpdate(critic_target, critic, o.tau);
    SoftUpdate(actor_target->net, actor->net, o.tau);

    const double cl = critic_loss.item<double>(), qv = q_pi.item<double>();
    CWP_THROW_IF(!std::isfinite(cl) || !std::isfinite(qv), "ddpg: training diverged at step ", step,
                 " (critic loss ", cl, ", mean Q ", qv, "); lower the learning rates or gamma");
    loss_sum += cl;
    q_sum += qv;
    ++count;
    if (step % every == 0 || step == o.steps) {
      DdpgProgress p;
      p.step = step;
      p.critic_loss = loss_sum / count;
      p.mean_q = q_sum / count;
      p.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
      res.history.push_back(p);
      if (progress) progress(p, o.steps);
      loss_sum = q_sum = 0.0;
      count = 0;
    }
  }
  res.actor.impl_ = actor;
  res.critic = std::make_shared<DdpgResult::Critic>();
  res.critic->net = critic;
  res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return res;
}

}  // namespace cwp
