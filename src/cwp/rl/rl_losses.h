#pragma once
// Internal (torch) building blocks of offline_rl.cc, exposed for the unit tests
// that check them against hand computations. Actions here are normalized,
// a = u ./ u_max in [-1, 1].
#include <torch/types.h>

namespace cwp::rl {

/// y = r + gamma q_next (no terminal states: trajectory ends are truncations).
torch::Tensor TdTarget(const torch::Tensor& r, double gamma, const torch::Tensor& q_next);

/// TD3's target action: clamp(a + clamp(noise, -clip, clip), -1, 1).
torch::Tensor SmoothedTargetAction(const torch::Tensor& a, const torch::Tensor& noise, double clip);

/// IQL's expectile loss mean(|tau - 1(d < 0)| d^2) of d = target - prediction.
torch::Tensor ExpectileLoss(const torch::Tensor& d, double tau);

/// Advantage weights exp(beta a) clipped at max_weight (IQL / AWR).
torch::Tensor AdvantageWeights(const torch::Tensor& advantage, double beta, double max_weight);

/// CQL's penalty mean_i(T logsumexp_k(q_ood(i, k) / T) - q_data(i)); q_ood is
/// (B x K) already importance-corrected, q_data (B).
torch::Tensor CqlPenalty(const torch::Tensor& q_ood, const torch::Tensor& q_data,
                         double temperature);

/// log pi(a | x) of a = tanh(pre), pre ~ N(mean, exp(log_std)^2) per component,
/// summed over the action components: (B x m) -> (B).
torch::Tensor TanhGaussianLogProb(const torch::Tensor& pre, const torch::Tensor& mean,
                                  const torch::Tensor& log_std);

}  // namespace cwp::rl
