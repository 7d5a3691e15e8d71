#pragma once
// Reinforcement-learning baselines of the paper's comparison (section 4), trained
// on the same trajectories and the same reward as the D-learning controller:
//
//   bc     behaviour cloning: minimize |c(x) - u|^2 / u_max^2 on the data's pairs
//   ddpg   Lillicrap et al. 2016 (deterministic actor, one critic, target networks)
//   td3bc  Fujimoto & Gu 2021: TD3 (twin critics, target smoothing noise 0.2 clipped
//          at 0.5, actor every 2nd step) + a behaviour-cloning term, actor loss
//          -lambda Q(x, c(x)) + |c(x) - u|^2 with lambda = alpha / mean |Q|, alpha 2.5
//   iql    Kostrikov et al. 2022: V by expectile regression (tau 0.7) on min(Q1', Q2'),
//          Q on r + gamma V(x'), actor by advantage-weighted regression with weight
//          exp(beta (Q - V)) clipped at 100, beta 3.0 (the deterministic-actor variant)
//   cql    Kumar et al. 2020: SAC with twin critics and the conservative penalty
//          alpha (E_x[T logsumexp_a Q(x, a) / T] - E_data[Q(x, u)]), alpha 10, 10
//          sampled actions each from uniform, pi(.|x), pi(.|x') (importance weighted),
//          T = 1, deterministic backup, automatic entropy temperature (target -m)
//
// Defaults are those of the authors' and the CORL reference implementations
// (Adam 3e-4, CQL actor 1e-4, batch 256, gamma 0.99, target rate 0.005), except the
// network size and step budget: every method here uses the D-learning networks
// (`layers`-layer perceptrons of width `hidden`) and the same step budget, so
// that the comparison differs only in how the policy is learned (docs/baselines.md).
//
// Transitions. Every consecutive pair (x_i, u_i, x_{i+1}) of a trajectory; ends
// are truncations, not terminal states (the flights stop once converged), so every
// target bootstraps.
//
// Reward: r_i = -( |x_i|^2 / X2 + rho |u_i|^2 / U2 ), X2 = mean |x|^2 and
// U2 = mean |u|^2 over the first data set (fixed afterwards, also when online
// flights are added), rho = RlOptions::action_weight.
//
// Networks. Critics Q(x, u) = N_Q(x ./ s_x, u ./ u_max). The actor is a cwp::Policy
// of the D-learning policy's form, c(x) = u_max tanh(PreActivation(x)), so every
// controller is evaluated the same way; CQL's stochastic actor is the tanh-Gaussian
// with this mean and a learned state-independent log standard deviation, and its
// evaluation policy is the mean.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "cwp/core/dataset.h"
#include "cwp/core/options_table.h"
#include "cwp/dlearning/d_learning.h"

namespace cwp {

enum class RlAlgorithm { kBc, kDdpg, kTd3Bc, kIql, kCql };
/// "bc", "ddpg", "td3bc", "iql", "cql".
const char* ToString(RlAlgorithm a);
/// Throws cwp::Error naming the accepted names.
RlAlgorithm ParseRlAlgorithm(const std::string& name);

struct RlOptions {
  RlAlgorithm algorithm = RlAlgorithm::kDdpg;
  int hidden = 64;   ///< hidden width of actor and critics
  int layers = 4;    ///< perceptron layers (as the D-learning networks)
  int steps = 8000;  ///< gradient steps (one critic update each)
  int batch_size = 256;
  double actor_learning_rate = 3e-4;
  double critic_learning_rate = 3e-4;
  double tau = 0.005;          ///< soft target update rate
  double gamma = 0.99;         ///< discount per transition
  double action_weight = 0.1;  ///< rho in the reward
  // DDPG. Both are help a reviewer must be told about; off by default.
  /// Clip TD targets to the return range [min r / (1 - gamma), 0].
  bool clip_targets = false;
  /// Adam steps of behaviour cloning before training (a warm start).
  int behaviour_clone_steps = 0;
  // TD3+BC.
  double td3_alpha = 2.5;
  double policy_noise = 0.2;  ///< target smoothing noise, in units of u_max
  double noise_clip = 0.5;    ///< its clip, in units of u_max
  int policy_delay = 2;       ///< critic updates per actor update
  // IQL.
  double iql_expectile = 0.7;
  double iql_beta = 3.0;  ///< inverse temperature of the advantage weights
  double iql_max_weight = 100.0;
  // CQL.
  double cql_alpha = 10.0;
  int cql_samples = 10;  ///< actions sampled per state for the logsumexp
  double cql_temperature = 1.0;
  // Online DDPG (exploration of its own flights): Gaussian noise on c(x) / u_max.
  double exploration_sigma = 0.1;
  std::uint64_t seed = 1;    ///< network initialization, minibatches, noise
  int num_threads = 0;       ///< libtorch threads; 0: all cores
  int history_points = 100;  ///< entries of the training history per Train call
  /// The published defaults of `a` (CQL: actor learning rate 1e-4).
  static RlOptions Defaults(RlAlgorithm a);
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
  /// The help this configuration gives beyond the published method ("clipped TD
  /// targets", "behaviour-cloning warm start (N steps)"); empty for none.
  std::vector<std::string> Help() const;
};

/// The configuration keys of RlOptions (the `baselines` section of `cwp run`,
/// `cwp train-rl --config`), each with its range; the algorithm is chosen apart.
const OptionsTable<RlOptions>& RlOptionsTable();
/// The options as outputs record them: the algorithm, the shared fields, the
/// algorithm's own (the other algorithms' are left out), layers and the help.
nlohmann::json RlOptionsJson(const RlOptions& o);

/// Training curve, one entry every steps / history_points steps.
struct RlProgress {
  int step = 0;              ///< gradient steps so far (all Train calls)
  double critic_loss = 0.0;  ///< mean since the previous entry (BC: the cloning loss)
  double mean_q = 0.0;       ///< mean Q(x, c(x)) on those minibatches (BC: 0)
  double actor_loss = 0.0;   ///< mean actor loss since the previous entry
  double seconds = 0.0;      ///< since the trainer was made
};
using RlProgressCallback = std::function<void(const RlProgress&, int total_steps)>;

/// An actor-critic learner over a growing replay buffer. Not thread-safe; several
/// trainers in several threads are independent (own generators).
class RlTrainer {
 public:
  /// Fixes the reward and input scales from `data` (n >= 1, m >= 1, at least one
  /// transition) and makes the networks.
  RlTrainer(const Dataset& data, const RlOptions& options);
  ~RlTrainer();
  RlTrainer(const RlTrainer&) = delete;
  RlTrainer& operator=(const RlTrainer&) = delete;
  /// Appends the transitions of `data` (same n and m) to the replay buffer.
  void AddData(const Dataset& data);
  /// `steps` more gradient steps; `progress` gets each history entry.
  void Train(int steps, const RlProgressCallback& progress = {});
  /// The current deterministic actor (a copy; the trainer keeps training its own).
  Policy actor() const;
  /// min of the critics at rows (x_i, u_i); throws for bc (no critic).
  Eigen::VectorXd Q(const Eigen::MatrixXd& x, const Eigen::MatrixXd& u) const;
  bool has_critic() const;
  const std::vector<RlProgress>& history() const;
  int num_transitions() const;
  double state_scale2() const;   ///< X2
  double action_scale2() const;  ///< U2
  double mean_reward() const;    ///< over the buffer
  double seconds() const;
  const RlOptions& options() const;
  /// DIR/policy.{pt,json} (loadable with Policy::Load) and DIR/critic.pt, critic2.pt
  /// (when any) with DIR/critics.json, their SHA-256, written last.
  void Save(const std::filesystem::path& dir) const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace cwp
