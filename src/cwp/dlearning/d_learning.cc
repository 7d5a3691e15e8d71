#include "cwp/dlearning/d_learning.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

#include <torch/autograd.h>
#include <torch/optim/adam.h>

#include "cwp/core/error.h"
#include "cwp/dlearning/networks.h"
#include "cwp/learn/threads.h"

namespace cwp {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// The samples of the D fit and of policy improvement: pairs (x_i, u_i, Vdot_i).
struct PairData {
  Eigen::MatrixXd x;      // (N x n)
  Eigen::MatrixXd u;      // (N x m)
  Eigen::MatrixXd x_next; // (N x n)
  Eigen::VectorXd dt;     // (N)
};

PairData CollectPairs(const Dataset& data, double min_norm) {
  int count = 0;
  for (const auto& tr : data.trajectories)
    for (int i = 0; i + 1 < tr.size(); ++i)
      if (tr.x.row(i).norm() > min_norm) ++count;
  PairData p;
  p.x.resize(count, data.n);
  p.x_next.resize(count, data.n);
  p.u.resize(count, data.m);
  p.dt.resize(count);
  int r = 0;
  for (const auto& tr : data.trajectories) {
    for (int i = 0; i + 1 < tr.size(); ++i) {
      if (tr.x.row(i).norm() <= min_norm) continue;
      p.x.row(r) = tr.x.row(i);
      p.x_next.row(r) = tr.x.row(i + 1);
      p.u.row(r) = tr.u.row(i);
      p.dt(r) = tr.t(i + 1) - tr.t(i);
      ++r;
    }
  }
  return p;
}


// Minibatches of sample indices: a seeded permutation of [0, N), cut into
// batches of at most `batch`, reshuffled when exhausted.
class BatchSampler {
 public:
  BatchSampler(int N, int batch, std::mt19937_64& rng) : idx_(N), batch_(batch), rng_(rng) {
    std::iota(idx_.begin(), idx_.end(), 0);
    pos_ = N;
  }
  torch::Tensor Next() {
    const int N = static_cast<int>(idx_.size());
    if (pos_ >= N) {
      std::shuffle(idx_.begin(), idx_.end(), rng_);
      pos_ = 0;
    }
    const int len = std::min(batch_, N - pos_);
    auto out = torch::from_blob(idx_.data() + pos_, {len}, torch::kInt64).clone();
    pos_ += len;
    return out;
  }

 private:
  std::vector<int64_t> idx_;
  int batch_, pos_;
  std::mt19937_64& rng_;
};

// Runs `steps` Adam steps of `loss_fn(batch indices)`; returns the mean loss
// over the last 10% of the steps.
template <typename LossFn>
double Train(std::vector<torch::Tensor> params, double learning_rate, int steps, int N,
             int batch, std::mt19937_64& rng, LossFn loss_fn) {
  torch::optim::Adam opt(std::move(params), torch::optim::AdamOptions(learning_rate));
  BatchSampler sampler(N, batch, rng);
  const int tail = std::max(1, steps / 10);
  double sum = 0.0;
  for (int step = 0; step < steps; ++step) {
    const auto loss = loss_fn(sampler.Next());
    opt.zero_grad();
    loss.backward();
    opt.step();
    if (step >= steps - tail) sum += loss.template item<double>();
  }
  return sum / tail;
}

// Smooth maximum of v (1-D) at temperature tau: tau log mean exp(v / tau), <= max(v).
torch::Tensor SoftMax(const torch::Tensor& v, double tau) {
  return tau * (torch::logsumexp(v / tau, 0) - std::log(static_cast<double>(v.size(0))));
}

std::shared_ptr<Policy::Impl> NewPolicy(int n, int m, const Eigen::VectorXd& x_scale,
                                        const Eigen::VectorXd& u_max,
                                        const DLearningOptions& o, std::uint64_t seed) {
  auto impl = std::make_shared<Policy::Impl>();
  impl->hidden = o.hidden;
  impl->layers = o.layers;
  impl->x_scale = x_scale;
  impl->u_max = u_max;
  impl->net = MakeMlp(n, o.hidden, m, o.layers, seed);
  impl->MakeTensors();
  return impl;
}

// Behaviour cloning: fit c(x_i) ~ u_i (MSE in units of u_max).
double CloneBehaviour(Policy::Impl& policy, const torch::Tensor& x, const torch::Tensor& u,
                      const DLearningOptions& o, std::mt19937_64& rng) {
  return Train(policy.net->parameters(), o.bc_learning_rate, o.bc_steps,
               static_cast<int>(x.size(0)), o.batch_size, rng, [&](const torch::Tensor& idx) {
                 const auto err =
                     (policy.Forward(x.index_select(0, idx)) - u.index_select(0, idx)) /
                     policy.u_max_t;
                 return (err * err).mean();
               });
}

struct Tensors {
  torch::Tensor x, u, y, norm2;  // y: Vdot / (|x|^2 y_scale), dimensionless
};

// Policy evaluation: fits N_D to y under the constraint term at u_ref = c_k(x).
double FitD(DFunction::Impl& d, const Tensors& t, const torch::Tensor& u_policy, double eta_k,
            const DLearningOptions& o, std::mt19937_64& rng) {
  const double eta_scaled = eta_k / d.y_scale;
  return Train(d.net->parameters(), o.d_learning_rate, o.d_steps, static_cast<int>(t.x.size(0)),
               o.batch_size, rng, [&](const torch::Tensor& idx) {
                 const auto xb = t.x.index_select(0, idx);
                 const auto r =
                     d.Normalized(xb, t.u.index_select(0, idx)) - t.y.index_select(0, idx);
                 auto loss = (r * r).mean() + o.w_b * SoftMax(r.abs(), 0.1);
                 if (o.w_c > 0) {
                   const auto c =
                       torch::relu(d.Normalized(xb, u_policy.index_select(0, idx)) + eta_scaled);
                   loss = loss + o.w_c * (c * c).mean();
                 }
                 return loss;
               });
}

// Policy improvement: maximizes the decrease q = -N_D(x, c(x)) in a trust region.
double ImprovePolicy(Policy::Impl& policy, DFunction::Impl& d, const torch::Tensor& x,
                     const torch::Tensor& u_ref, double trust_region, const DLearningOptions& o,
                     std::mt19937_64& rng) {
  for (auto& p : d.net->parameters()) p.set_requires_grad(false);
  // Homogeneous trust region: the allowed change grows linearly with |x| up to
  // the median radius, so that near the origin the policy changes its gain, not
  // its offset (an offset there would chatter).
  torch::Tensor radius;
  {
    torch::NoGradGuard no_grad;
    const auto r = (x / policy.x_scale_t).norm(2, 1, /*keepdim=*/true);
    radius = (r / r.median().clamp_min(1e-12)).clamp_max(1.0);
  }
  // Target decrease: every sample is pushed up to the upper quartile of the
  // decrease c_ref achieves, which lifts the slowest states first (the paper's
  // max eta s.t. q_i >= eta, with a moving target instead of a hard min).
  double q_target = 0.0;
  {
    torch::NoGradGuard no_grad;
    const auto q_ref = -d.Normalized(x, u_ref);
    q_target = torch::quantile(q_ref, o.target_quantile).item<double>();
  }
  const double last = Train(
      policy.net->parameters(), o.policy_learning_rate, o.policy_steps,
      static_cast<int>(x.size(0)), o.batch_size, rng, [&](const torch::Tensor& idx) {
        const auto xb = x.index_select(0, idx);
        const auto u = policy.Forward(xb);
        const auto q = -d.Normalized(xb, u);
        const auto dev = ((u - u_ref.index_select(0, idx)).abs() / policy.u_max_t) -
                         trust_region * radius.index_select(0, idx);
        const auto tr = torch::relu(dev);
        const auto shortfall = torch::relu(q_target - q);
        return (shortfall * shortfall).mean() + SoftMax(-q, o.softmin_temperature) -
               o.mean_weight * q.mean() + o.trust_weight * (tr * tr).mean();
      });
  for (auto& p : d.net->parameters()) p.set_requires_grad(true);
  return last;
}

// min_i q_i [1/s] and the fraction of samples with D(x_i, c(x_i)) <= -eta |x_i|^2.
std::pair<double, double> PolicyDecrease(const Policy::Impl& policy, const DFunction::Impl& d,
                                         const torch::Tensor& x, double eta) {
  torch::NoGradGuard no_grad;
  const auto q = -d.Normalized(x, policy.Forward(x)) * d.y_scale;
  const double threshold = std::max(eta, 0.0);
  const double frac = (q > threshold).to(torch::kFloat64).mean().item<double>();
  return {q.min().item<double>(), frac};
}

Eigen::VectorXd ActionBoundFromData(const Dataset& data) {
  Eigen::VectorXd bound = Eigen::VectorXd::Zero(data.m);
  for (const auto& tr : data.trajectories)
    bound = bound.cwiseMax(tr.u.cwiseAbs().colwise().maxCoeff().transpose());
  for (int j = 0; j < data.m; ++j)
    CWP_THROW_IF(!(bound(j) > 0), "action column u", j + 1,
                 " is zero in every sample: the data has no action to learn from");
  return bound;
}

// The learning state shared by the offline and online drivers.
class Learner {
 public:
  Learner(int n, int m, const DLearningOptions& o) : n_(n), m_(m), o_(o), rng_(o.seed) {}

  std::shared_ptr<Policy::Impl> policy;  // current c_k
  std::shared_ptr<DFunction::Impl> d;

  // One policy-evaluation + policy-improvement step. `lyap`: the SDP solved on
  // the current policy's trajectories (V of c_k); `d_data`: trajectories of all
  // policies so far, for D; `u_ref_fn`: c_ref at the states of d_data.
  IterationRecord Step(int k, const LyapunovSummary& lyap_k, int num_sdp_trajectories,
                       const Dataset& d_data,
                       const std::function<Eigen::MatrixXd(const Eigen::MatrixXd&)>& u_ref_fn,
                       double trust_region) {
    const auto t0 = Clock::now();
    IterationRecord rec;
    rec.k = k;
    rec.num_trajectories = num_sdp_trajectories;
    const LyapunovSummary* lyap = &lyap_k;
    rec.eta = lyap->eta;
    rec.a = lyap->a;
    rec.certified = lyap->certified;
    rec.solver_status = lyap->solver_status;

    const PairData pairs = CollectPairs(d_data, std::max(StateNormFloor(d_data, o_.lyapunov), 1e-300));
    CWP_THROW_IF(pairs.x.rows() < 2, "too few samples with |x| > 0 to fit the D-function");
    rec.num_d_samples = static_cast<int>(pairs.x.rows());
    const Eigen::VectorXd V0 = EvaluateV(lyap->P, pairs.x);
    const Eigen::VectorXd V1 = EvaluateV(lyap->P, pairs.x_next);
    const Eigen::VectorXd norm2 = pairs.x.rowwise().squaredNorm();
    const Eigen::VectorXd vdot = (V1 - V0).cwiseQuotient(pairs.dt);
    const Eigen::VectorXd y = vdot.cwiseQuotient(norm2);

    // D approximates dV/dt of this V: a new V (new P) needs a new fit from scratch.
    if (d && (d_P_.rows() != lyap->P.rows() || !d_P_.isApprox(lyap->P, 1e-12))) d.reset();
    d_P_ = lyap->P;
    if (!d) {
      d = std::make_shared<DFunction::Impl>();
      d->hidden = o_.hidden;
      d->layers = o_.layers;
      d->x_scale = RmsPerColumn(pairs.x);
      d->u_scale = RmsPerColumn(pairs.u);
      d->net = MakeMlp(n_ + m_ + 1, o_.hidden, 1, o_.layers, o_.seed + 1000 + k);
      d->MakeTensors();
    }
    // y_scale follows the current V so that N_D stays O(1).
    const double y_rms = std::sqrt(y.squaredNorm() / y.size());
    d->y_scale = std::max(y_rms, 1e-12);

    Tensors t;
    t.x = EigenToTensor(pairs.x);
    t.u = EigenToTensor(pairs.u);
    t.y = EigenToTensor(y / d->y_scale).squeeze(1);
    torch::Tensor u_policy;
    {
      torch::NoGradGuard no_grad;
      u_policy = policy->Forward(t.x).detach();
    }
    rec.d_loss = FitD(*d, t, u_policy, lyap->eta, o_, rng_);
    {
      torch::NoGradGuard no_grad;
      const auto r = (d->Normalized(t.x, t.u) - t.y).abs() * d->y_scale;
      rec.b_relative = r.max().item<double>();
      rec.b = (r * EigenToTensor(norm2).squeeze(1)).max().item<double>();
    }
    rec.eta_policy_before = PolicyDecrease(*policy, *d, t.x, lyap->eta).first;
    const auto u_ref = EigenToTensor(u_ref_fn(pairs.x));
    rec.policy_loss = ImprovePolicy(*policy, *d, t.x, u_ref, trust_region, o_, rng_);
    const auto [eta_pi, frac] = PolicyDecrease(*policy, *d, t.x, lyap->eta);
    rec.eta_policy = eta_pi;
    rec.policy_satisfied_fraction = frac;
    rec.seconds = SecondsSince(t0);
    return rec;
  }

  std::mt19937_64& rng() { return rng_; }

 private:
  Eigen::MatrixXd d_P_;  // the P that d was fitted for
  int n_, m_;
  DLearningOptions o_;
  std::mt19937_64 rng_;
};

bool Converged(const std::vector<IterationRecord>& its, double tol) {
  if (its.size() < 2) return false;
  const auto& a = its[its.size() - 2];
  const auto& b = its.back();
  return b.certified && b.eta_policy > 0 &&
         std::abs(b.eta_policy - a.eta_policy) <= tol * std::max(std::abs(a.eta_policy), 1e-12);
}

Policy Wrap(std::shared_ptr<Policy::Impl> impl) {
  Policy p;
  p.impl_ = std::move(impl);
  return p;
}

}  // namespace

void DLearningOptions::Validate() const {
  lyapunov.Validate();
  CWP_THROW_IF(hidden < 1, "hidden must be >= 1, got ", hidden);
  CWP_THROW_IF(layers < 2, "layers must be >= 2, got ", layers);
  CWP_THROW_IF(d_steps < 1 || policy_steps < 0 || bc_steps < 1,
               "training steps must be >= 1 (d_steps=", d_steps, ", policy_steps=", policy_steps,
               ", bc_steps=", bc_steps, ")");
  CWP_THROW_IF(!(d_learning_rate > 0) || !(policy_learning_rate > 0) || !(bc_learning_rate > 0),
               "learning rates must be > 0");
  CWP_THROW_IF(!(w_b >= 0) || !(w_c >= 0), "w_b and w_c must be >= 0, got w_b=", w_b, ", w_c=", w_c);
  CWP_THROW_IF(!(trust_region > 0), "trust_region must be > 0, got ", trust_region);
  CWP_THROW_IF(!(trust_weight >= 0) || !(mean_weight >= 0), "trust_weight and mean_weight must be >= 0");
  CWP_THROW_IF(!(softmin_temperature > 0), "softmin_temperature must be > 0, got ", softmin_temperature);
  CWP_THROW_IF(batch_size < 1, "batch_size must be >= 1, got ", batch_size);
  CWP_THROW_IF(max_iterations < 1, "max_iterations must be >= 1, got ", max_iterations);
  CWP_THROW_IF(!(stop_tolerance >= 0), "stop_tolerance must be >= 0, got ", stop_tolerance);
}

void OnlineOptions::Validate() const {
  CWP_THROW_IF(grid_starts < 1, "grid_starts must be >= 1, got ", grid_starts);
  CWP_THROW_IF(eval_starts < 0, "eval_starts must be >= 0, got ", eval_starts);
  CWP_THROW_IF(!(exploration_noise >= 0), "exploration_noise must be >= 0, got ", exploration_noise);
  CWP_THROW_IF(exploratory_per_start < 0, "exploratory_per_start must be >= 0");
  rollout.Validate();
}

DLearningResult RunOffline(const Dataset& data, const DLearningOptions& options,
                           const ProgressCallback& progress) {
  options.Validate();
  data.Validate("training data");
  CWP_THROW_IF(data.m < 1, "training data has no action columns u1..um: D-learning needs actions");
  ConfigureThreads(options.num_threads);
  const auto t0 = Clock::now();
  DLearningResult result;
  result.data = data;

  const PairData pairs = CollectPairs(data, std::max(StateNormFloor(data, options.lyapunov), 1e-300));
  CWP_THROW_IF(pairs.x.rows() < 2, "training data has fewer than 2 samples with |x| > 0");
  const Eigen::VectorXd u_max = ActionBoundFromData(data);
  Learner learner(data.n, data.m, options);
  learner.policy = NewPolicy(data.n, data.m, RmsPerColumn(pairs.x), u_max, options, options.seed);
  // c_0: behaviour clone of the data's own controller.
  CloneBehaviour(*learner.policy, EigenToTensor(pairs.x), EigenToTensor(pairs.u), options,
                 learner.rng());
  const auto c0 = learner.policy->Clone();
  result.initial_policy = Wrap(c0);
  auto u_ref = [&](const Eigen::MatrixXd& x) { return Wrap(c0).ActBatch(x); };

  // The data are fixed, so V (the SDP) is solved once; D and c iterate.
  result.lyapunov = SolveLyapunov(data, options.lyapunov);
  // D is the derivative of V: without a V that decreases on the data there is
  // nothing to learn (D would fit dV/dt of a collapsed P ~ 0), so stop here.
  CWP_THROW_IF(!result.lyapunov.certified,
               "no quadratic Lyapunov function decreases along every consecutive sample pair (",
               result.lyapunov.BriefReport(),
               "); D-learning needs trajectories of a stabilizing controller: check that x = 0 is "
               "the equilibrium, drop exploratory or noisy segments, or set --min-state-norm "
               "above the sensor noise floor");
  for (int k = 0; k < options.max_iterations; ++k) {
    result.iterations.push_back(learner.Step(k, result.lyapunov,
                                             static_cast<int>(data.trajectories.size()), data,
                                             u_ref, options.trust_region));
    if (progress) progress(result.iterations.back());
    if (Converged(result.iterations, options.stop_tolerance)) {
      result.stop_reason = "converged: eta_policy > 0 and changed less than stop_tolerance";
      break;
    }
  }
  if (result.stop_reason.empty()) result.stop_reason = "iteration cap reached";
  result.policy = Wrap(learner.policy);
  result.d_function.impl_ = learner.d;
  result.seconds = SecondsSince(t0);
  return result;
}

DLearningResult RunOnline(const System& system, const OnlineOptions& online,
                          const DLearningOptions& options, const ProgressCallback& progress) {
  options.Validate();
  online.Validate();
  ConfigureThreads(options.num_threads);
  const auto t0 = Clock::now();
  DLearningResult result;
  const int n = system.state_dim(), m = system.action_dim();
  const auto starts = system.GridStarts(online.grid_starts);
  RolloutOptions clean = online.rollout;
  clean.exploration_noise = 0.0;
  RolloutOptions explore = online.rollout;
  explore.exploration_noise = online.exploration_noise;

  double start_radius = 0.0;
  for (const auto& x0 : starts) start_radius = std::max(start_radius, x0.norm());
  // Flies c from every grid start: returns the clean rollouts (V of this policy)
  // and appends clean and exploratory ones to *d_out (D, all policies so far).
  std::uint64_t stream = options.seed * 7919 + 17;
  auto fly = [&](const Controller& c, int k, Dataset* d_out) {
    Dataset cl = RolloutMany(system, c, starts, clean, stream++, "c" + std::to_string(k) + "_");
    d_out->Append(cl);
    for (int r = 0; r < online.exploratory_per_start && online.exploration_noise > 0; ++r) {
      Dataset ex = RolloutMany(system, c, starts, explore, stream++,
                               "c" + std::to_string(k) + "_explore" + std::to_string(r) + "_");
      // Exploration can push the plant out of the region the policies fly in (the
      // pendulum falls over); D is needed there only, so an exploratory
      // trajectory is cut where |x| first exceeds 1.5x the largest start.
      Dataset kept;
      kept.n = ex.n;
      kept.m = ex.m;
      kept.has_xdot = ex.has_xdot;
      for (auto& tr : ex.trajectories) {
        int N = 0;
        while (N < tr.size() && tr.x.row(N).norm() <= 1.5 * start_radius) ++N;
        if (N < 2) continue;
        tr.t.conservativeResize(N);
        tr.x.conservativeResize(N, Eigen::NoChange);
        tr.u.conservativeResize(N, Eigen::NoChange);
        if (tr.xdot.rows() > 0) tr.xdot.conservativeResize(N, Eigen::NoChange);
        kept.trajectories.push_back(std::move(tr));
      }
      if (!kept.trajectories.empty()) d_out->Append(kept);
    }
    return cl;
  };
  const Controller nominal = [&system](const Eigen::VectorXd& x) {
    return system.NominalControl(x);
  };
  Dataset d_data;
  Dataset latest_clean = fly(nominal, 0, &d_data);
  // Policy evaluation of c_k: V from c_k's own clean closed-loop trajectories.
  LyapunovSummary lyap = SolveLyapunov(latest_clean, options.lyapunov);

  // Action bound: the actuator limit, or where that is unbounded, the data's own
  // range with a 25% margin (the D-function has seen nothing beyond it).
  Eigen::VectorXd u_max = system.action_bound();
  const Eigen::VectorXd data_bound = ActionBoundFromData(d_data);
  for (int j = 0; j < m; ++j)
    if (!std::isfinite(u_max(j)) || u_max(j) > 1.25 * data_bound(j)) u_max(j) = 1.25 * data_bound(j);

  const PairData pairs = CollectPairs(d_data, std::max(StateNormFloor(d_data, options.lyapunov), 1e-300));
  Learner learner(n, m, options);
  learner.policy = NewPolicy(n, m, RmsPerColumn(pairs.x), u_max, options, options.seed);
  // The network starts as a clone of the nominal law on the visited states.
  {
    Eigen::MatrixXd u0(pairs.x.rows(), m);
    for (int i = 0; i < pairs.x.rows(); ++i) u0.row(i) = nominal(pairs.x.row(i).transpose()).transpose();
    CloneBehaviour(*learner.policy, EigenToTensor(pairs.x), EigenToTensor(u0), options,
                   learner.rng());
  }
  result.initial_policy = Wrap(learner.policy->Clone());

  double trust = options.trust_region;
  for (int k = 0; k < options.max_iterations; ++k) {
    const auto previous = learner.policy->Clone();
    std::function<Eigen::MatrixXd(const Eigen::MatrixXd&)> u_ref;
    if (k == 0) {
      u_ref = [&](const Eigen::MatrixXd& x) {
        Eigen::MatrixXd u(x.rows(), m);
        for (int i = 0; i < x.rows(); ++i) u.row(i) = nominal(x.row(i).transpose()).transpose();
        return u;
      };
    } else {
      u_ref = [previous](const Eigen::MatrixXd& x) { return Wrap(previous).ActBatch(x); };
    }
    IterationRecord rec = learner.Step(k, lyap, static_cast<int>(latest_clean.trajectories.size()),
                                       d_data, u_ref, trust);

    // Fly the improved policy. A policy that fails to converge from a grid start
    // where c_k converged is rejected: c_k is kept and the trust region halved.
    const Policy candidate = Wrap(learner.policy);
    Dataset cand_d;
    const Dataset flown = fly(candidate.AsController(), k + 1, &cand_d);
    std::vector<ClosedLoopMetrics> metrics, before;
    for (const auto& tr : flown.trajectories) metrics.push_back(EvaluateTrajectory(tr));
    for (const auto& tr : latest_clean.trajectories) before.push_back(EvaluateTrajectory(tr));
    const ClosedLoopSummary s = Summarize(metrics), s_before = Summarize(before);
    rec.closed_loop_converged_fraction = s.converged_fraction;
    rec.closed_loop_median_settling_time = s.median_settling_time;
    rec.candidate_converged_fraction = s.converged_fraction;
    rec.candidate_median_settling_time = s.median_settling_time;
    // Accept c_{k+1} only if it converges from every start c_k converged from,
    // settles no slower (median over the grid), and, when c_k was certified, its
    // own trajectories are certified too.
    const LyapunovSummary lyap_candidate = SolveLyapunov(flown, options.lyapunov);
    rec.candidate_certified = lyap_candidate.certified;
    rec.candidate_eta = lyap_candidate.eta;
    if (s.converged_fraction + 1e-12 < s_before.converged_fraction ||
        (lyap.certified && !lyap_candidate.certified) ||
        !(s.median_settling_time <= s_before.median_settling_time)) {
      learner.policy = previous;
      trust *= 0.5;
      rec.policy_accepted = false;
      rec.closed_loop_converged_fraction = s_before.converged_fraction;
      rec.closed_loop_median_settling_time = s_before.median_settling_time;
    } else {
      d_data.Append(cand_d);
      latest_clean = flown;
      lyap = lyap_candidate;
    }
    result.iterations.push_back(rec);
    if (progress) progress(rec);
    if (Converged(result.iterations, options.stop_tolerance)) {
      result.stop_reason = "converged: eta_policy > 0 and changed less than stop_tolerance";
      break;
    }
  }
  if (result.stop_reason.empty()) result.stop_reason = "iteration cap reached";
  // The final certificate: V for the final policy's own closed-loop data.
  result.lyapunov = lyap;
  result.policy = Wrap(learner.policy);
  result.d_function.impl_ = learner.d;
  result.data = d_data;
  result.seconds = SecondsSince(t0);
  return result;
}

DLearningResult RunOnlineWithFlights(const FlightBatch& initial, const FlyFunction& fly,
                                     const DLearningOptions& options, bool require_no_slower,
                                     const ProgressCallback& progress) {
  options.Validate();
  initial.data.Validate("initial flights");
  CWP_THROW_IF(initial.data.m < 1, "initial flights have no action columns: D-learning needs actions");
  CWP_THROW_IF(!fly, "online D-learning needs a flight function");
  ConfigureThreads(options.num_threads);
  const auto t0 = Clock::now();
  DLearningResult result;
  const int n = initial.data.n, m = initial.data.m;
  Dataset d_data = initial.data;
  // V: the SDP on c_0's flights; later on the flights of the last accepted policy
  // whose flights are certified (D is the derivative of a V that exists).
  LyapunovSummary lyap = SolveLyapunov(initial.data, options.lyapunov);
  CWP_THROW_IF(!lyap.certified, "no quadratic Lyapunov function decreases along the initial flights (",
               lyap.BriefReport(), "); online D-learning needs c_0 to be a stabilizing controller");
  int lyap_trajectories = static_cast<int>(initial.data.trajectories.size());

  const PairData pairs = CollectPairs(d_data, std::max(StateNormFloor(d_data, options.lyapunov), 1e-300));
  CWP_THROW_IF(pairs.x.rows() < 2, "initial flights have fewer than 2 samples with |x| > 0");
  Learner learner(n, m, options);
  learner.policy = NewPolicy(n, m, RmsPerColumn(pairs.x), ActionBoundFromData(d_data), options, options.seed);
  CloneBehaviour(*learner.policy, EigenToTensor(pairs.x), EigenToTensor(pairs.u), options, learner.rng());
  const auto c0 = learner.policy->Clone();
  result.initial_policy = Wrap(c0);

  auto check = [&](const FlightBatch& b, LyapunovSummary* out) {
    CWP_THROW_IF(b.data.n != n || b.data.m != m, "online D-learning: flights have n=", b.data.n, ", m=", b.data.m,
                 "; expected n=", n, ", m=", m);
    out->certified = false;
    if (b.data.trajectories.empty()) return;
    try {
      *out = SolveLyapunov(b.data, options.lyapunov);
    } catch (const Error&) {
      out->certified = false;  // e.g. too few samples above the noise floor
    }
  };
  // The bar a candidate must clear: the flights of the network c_0 actually is
  // (its behaviour clone), flown the same way as every candidate.
  FlightBatch bar = fly(Wrap(c0->Clone()), 0);
  LyapunovSummary bar_lyap;
  check(bar, &bar_lyap);
  bool bar_certified = bar_lyap.certified;
  if (!bar.data.trajectories.empty()) d_data.Append(bar.data);

  double trust = options.trust_region;
  for (int k = 0; k < options.max_iterations; ++k) {
    const auto previous = learner.policy->Clone();
    const auto ref = k == 0 ? c0 : previous;
    auto u_ref = [ref](const Eigen::MatrixXd& x) { return Wrap(ref).ActBatch(x); };
    IterationRecord rec = learner.Step(k, lyap, lyap_trajectories, d_data, u_ref, trust);
    FlightBatch flown = fly(Wrap(learner.policy->Clone()), k + 1);
    LyapunovSummary lyap_candidate;
    check(flown, &lyap_candidate);
    rec.candidate_converged_fraction = flown.converged_fraction;
    rec.candidate_median_settling_time = flown.median_settling_time_s;
    rec.candidate_certified = lyap_candidate.certified;
    rec.candidate_eta = lyap_candidate.eta;
    const bool slower = require_no_slower && !(flown.median_settling_time_s <= bar.median_settling_time_s);
    if (!flown.data.trajectories.empty()) d_data.Append(flown.data);
    if (flown.converged_fraction + 1e-12 < bar.converged_fraction || (bar_certified && !lyap_candidate.certified) ||
        slower) {
      learner.policy = previous;
      trust *= 0.5;
      rec.policy_accepted = false;
    } else {
      bar = std::move(flown);
      bar_certified = lyap_candidate.certified;
      if (lyap_candidate.certified) {
        lyap = lyap_candidate;
        lyap_trajectories = static_cast<int>(bar.data.trajectories.size());
      }
    }
    rec.closed_loop_converged_fraction = bar.converged_fraction;
    rec.closed_loop_median_settling_time = bar.median_settling_time_s;
    result.iterations.push_back(rec);
    if (progress) progress(rec);
  }
  result.stop_reason = "iteration cap reached";
  result.lyapunov = lyap;
  result.policy = Wrap(learner.policy);
  result.d_function.impl_ = learner.d;
  result.data = d_data;
  result.seconds = SecondsSince(t0);
  return result;
}

}  // namespace cwp
