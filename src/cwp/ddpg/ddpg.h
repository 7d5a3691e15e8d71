#pragma once
// The DDPG baseline of the paper's section 4 (Lillicrap et al., "Continuous
// control with deep reinforcement learning", ICLR 2016), trained OFFLINE on the
// same trajectories the D-learning controller learns from, used as a fixed
// replay buffer (no new flights).
//
// Transitions. Every consecutive pair (x_i, u_i, x_{i+1}) of a trajectory is a
// transition; trajectory ends are truncations, not terminal states (the flights
// stop once converged), so every target bootstraps.
//
// Reward (written down, as the issue asks):
//   r_i = -( |x_i|^2 / X2 + rho |u_i|^2 / U2 )
// with X2 = mean |x|^2 and U2 = mean |u|^2 over the data (dimensionless, O(1)),
// rho = DdpgOptions::action_weight.
//
// Networks. Critic Q(x, u) = N_Q(x / s_x, u / u_max), an MLP of `layers` layers.
// The actor is a cwp::Policy with the same output form as the D-learning policy,
// c(x) = u_max tanh(N(x / s_x) - N(0)) (bounded by the data's action range, and
// c(0) = 0), so the two controllers differ only in how they were learned.
//
// Updates (per step, minibatch B of transitions, uniform with replacement):
//   y = r + gamma Q'(x', c'(x'))                     (target networks ', no grad)
//   y clipped to [min_i r_i / (1 - gamma), 0] when clip_targets (the range a
//   return of these rewards, all <= 0, can take)
//   critic: minimize mean (Q(x, u) - y)^2            (Adam)
//   actor:  minimize -mean Q(x, c(x))                (Adam, critic frozen)
//   targets: theta' <- (1 - tau) theta' + tau theta
// Defaults are the usual offline settings: batch 256, Adam 3e-4, tau 0.005,
// gamma 0.99.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <functional>
#include <vector>

#include <Eigen/Core>

#include "cwp/core/dataset.h"
#include "cwp/dlearning/d_learning.h"

namespace cwp {

struct DdpgOptions {
  int hidden = 64;                   ///< hidden width of actor and critic
  int layers = 4;                    ///< perceptron layers (as the D-learning networks)
  int steps = 8000;                  ///< gradient steps (one critic and one actor update each)
  int batch_size = 256;
  double actor_learning_rate = 3e-4;
  double critic_learning_rate = 3e-4;
  double tau = 0.005;                ///< soft target update rate
  double gamma = 0.99;               ///< discount per transition
  double action_weight = 0.1;        ///< rho in the reward
  /// Clip TD targets to the return range. Without it, on PBVS data (one action
  /// per state, no exploration) the critic's extrapolation to actions the data
  /// never took fed back through the targets: mean Q rose from -1.1 to +1389
  /// in 20,000 steps on the 97-flight latent data (all rewards < 0).
  bool clip_targets = true;
  /// Actor initialization: 0 = random (plain DDPG); > 0 = this many Adam steps of
  /// behaviour cloning of the data's actions first (the D-learning policy's c_0),
  /// so both learned controllers start from the same place.
  int behaviour_clone_steps = 0;
  std::uint64_t seed = 1;            ///< network initialization and minibatches
  int num_threads = 0;               ///< libtorch threads; 0: all cores
  int history_points = 100;          ///< entries of DdpgResult::history (evenly spaced steps)
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

/// Training curve, one entry every steps / history_points steps.
struct DdpgProgress {
  int step = 0;
  double critic_loss = 0.0;  ///< mean over the steps since the previous entry
  double mean_q = 0.0;       ///< mean Q(x, c(x)) on those minibatches
  double seconds = 0.0;      ///< since the start
};

struct DdpgResult {
  Policy actor;
  std::vector<DdpgProgress> history;
  int num_transitions = 0;
  double state_scale2 = 0.0;   ///< X2 of the reward
  double action_scale2 = 0.0;  ///< U2 of the reward
  double mean_reward = 0.0;
  double seconds = 0.0;
  /// Writes DIR/policy.{pt,json} (the actor, loadable with Policy::Load) and
  /// DIR/critic.pt.
  void Save(const std::filesystem::path& dir) const;
  struct Critic;
  std::shared_ptr<Critic> critic;  ///< the trained critic (internal)
};

using DdpgProgressCallback = std::function<void(const DdpgProgress&, int total_steps)>;

/// Trains actor and critic on `data` (needs m >= 1 and at least one transition).
DdpgResult TrainDdpg(const Dataset& data, const DdpgOptions& options,
                     const DdpgProgressCallback& progress = {});

}  // namespace cwp
