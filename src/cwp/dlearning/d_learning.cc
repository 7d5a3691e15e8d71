#include "cwp/dlearning/d_learning.h"

#include <torch/autograd.h>
#include <torch/optim/adam.h>

#include <Eigen/QR>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

#include "cwp/core/error.h"
#include "cwp/core/input_limits.h"
#include "cwp/dlearning/dlearning_json.h"
#include "cwp/dlearning/networks.h"
#include "cwp/dlearning/policy_improvement.h"
#include "cwp/learn/threads.h"

namespace cwp {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Minibatches of sample indices: a seeded permutation of [0, N), cut into
// batches of at most `batch`, reshuffled when exhausted.
class BatchSampler {
 public:
  BatchSampler(int N, int batch, std::mt19937_64& rng) : idx_(N), batch_(batch), rng_(rng) {
    std::iota(idx_.begin(), idx_.end(), 0);
    pos_ = N;
  }
  /// The next batch's indices: a view valid until the following call.
  std::pair<const int64_t*, int> NextIndices() {
    const int N = static_cast<int>(idx_.size());
    if (pos_ >= N) {
      std::shuffle(idx_.begin(), idx_.end(), rng_);
      pos_ = 0;
    }
    const int len = std::min(batch_, N - pos_);
    const int64_t* first = idx_.data() + pos_;
    pos_ += len;
    return {first, len};
  }
  torch::Tensor Next() {
    const auto [first, len] = NextIndices();
    return torch::from_blob(const_cast<int64_t*>(first), {len}, torch::kInt64).clone();
  }

 private:
  std::vector<int64_t> idx_;
  int batch_, pos_;
  std::mt19937_64& rng_;
};

std::shared_ptr<Policy::Impl> NewPolicy(int n, int m, const Eigen::VectorXd& x_scale,
                                        const Eigen::VectorXd& u_max, const DLearningOptions& o,
                                        std::uint64_t seed) {
  auto impl = std::make_shared<Policy::Impl>();
  impl->hidden = o.hidden;
  impl->layers = o.layers;
  impl->x_scale = x_scale;
  impl->u_max = u_max;
  impl->net = MakeMlp(n, o.hidden, m, o.layers, seed);
  impl->MakeTensors();
  return impl;
}

// Behaviour cloning: c(x_i) ~ u_i. First the linear feedback L by least squares
// on the unsaturated samples (for a linear c_0 plus zero-mean exploration this is
// c_0's gain itself), then the perceptron, from a zero output, on the residual
// (MSE in units of u_max), keeping the network of least loss on a held-out 20% of
// the samples (checked every 50 steps, step 0 included): noise in the logged
// actions is averaged, not memorized. Returns that validation loss.
BehaviourCloneSummary CloneBehaviour(Policy::Impl& policy, const Eigen::MatrixXd& x,
                                     const Eigen::MatrixXd& u, const DLearningOptions& o,
                                     std::mt19937_64& rng) {
  const int N = static_cast<int>(x.rows()), n = static_cast<int>(x.cols()),
            m = static_cast<int>(u.cols());
  std::vector<int> rows;
  for (int i = 0; i < N; ++i)
    if ((u.row(i).cwiseAbs().transpose().array() < 0.98 * policy.u_max.array()).all())
      rows.push_back(i);
  if (static_cast<int>(rows.size()) < 2 * n + 1) {
    rows.resize(N);
    std::iota(rows.begin(), rows.end(), 0);
  }
  Eigen::MatrixXd Xl(rows.size(), n), Ul(rows.size(), m);
  for (size_t k = 0; k < rows.size(); ++k) {
    Xl.row(k) = x.row(rows[k]);
    Ul.row(k) = u.row(rows[k]);
  }
  policy.linear = Xl.colPivHouseholderQr().solve(Ul).transpose();
  if (!policy.linear.allFinite()) policy.linear.setZero(m, n);
  policy.MakeTensors();
  policy.net->ZeroOutput();

  std::vector<int> order(N);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  const int num_val = N >= 50 ? N / 5 : 0;
  std::vector<int64_t> val_idx(order.begin(), order.begin() + num_val);
  std::vector<int64_t> train_idx(order.begin() + num_val, order.end());
  const auto xt = EigenToTensor(x), ut = EigenToTensor(u);
  const auto x_train = xt.index_select(0, torch::tensor(train_idx, torch::kInt64));
  const auto u_train = ut.index_select(0, torch::tensor(train_idx, torch::kInt64));
  torch::Tensor x_val, u_val;
  if (num_val > 0) {
    x_val = xt.index_select(0, torch::tensor(val_idx, torch::kInt64));
    u_val = ut.index_select(0, torch::tensor(val_idx, torch::kInt64));
  }
  auto loss_on = [&](const torch::Tensor& xs, const torch::Tensor& us) {
    const auto err = (policy.Forward(xs) - us) / policy.u_max_t;
    return (err * err).mean();
  };
  auto validation = [&] {
    torch::NoGradGuard no_grad;
    return num_val > 0 ? loss_on(x_val, u_val).item<double>() : 0.0;
  };
  BehaviourCloneSummary best;
  best.validation_loss = validation();
  auto best_net = CloneMlp(policy.net);
  torch::optim::Adam opt(policy.net->parameters(), torch::optim::AdamOptions(o.bc_learning_rate));
  BatchSampler sampler(static_cast<int>(train_idx.size()), o.batch_size, rng);
  for (int step = 1; step <= o.bc_steps; ++step) {
    const auto idx = sampler.Next();
    const auto loss = loss_on(x_train.index_select(0, idx), u_train.index_select(0, idx));
    opt.zero_grad();
    loss.backward();
    opt.step();
    if (num_val > 0 && (step % 50 == 0 || step == o.bc_steps)) {
      const double v = validation();
      if (v < best.validation_loss) {
        best.validation_loss = v;
        best.steps = step;
        best_net = CloneMlp(policy.net);
      }
    }
  }
  if (num_val > 0)
    policy.net = best_net;
  else
    best.steps = o.bc_steps;
  return best;
}

// Pooled autocorrelation at `lag` of the residuals e_i (rows of one trajectory
// contiguous, `traj` its id per row), over every action component.
double ResidualAutocorrelation(const Eigen::MatrixXd& e, const std::vector<int>& traj, int lag) {
  double num = 0.0, den = 0.0;
  for (int i = 0; i < e.rows(); ++i) {
    den += e.row(i).squaredNorm();
    if (i + lag < e.rows() && traj[i + lag] == traj[i]) num += e.row(i).dot(e.row(i + lag));
  }
  return den > 0.0 ? num / den : 0.0;
}

// Colored exploration (held or Ornstein-Uhlenbeck noise): the residual of the
// least-squares clone stays correlated along a trajectory, and then E[u | x] is
// not the logging controller (the noise acting now also moved x). The linear
// feedback is re-estimated by instrumental variables, L' = (Z'X)^-1 Z'U with the
// instrument z_i = x_{i-k}, k the first lag at which the residual's
// autocorrelation is down to its noise level (x_{i-k} is driven only by noise that no
// longer correlates with the noise in u_i); the perceptron is left at zero,
// since fitting it to E[u | x] would bring the bias back.
void DebiasForColoredExploration(const Dataset& data, double floor, Policy::Impl& policy,
                                 BehaviourCloneSummary* summary) {
  std::vector<int> traj;
  std::vector<std::pair<int, int>> where;
  for (int k = 0; k < static_cast<int>(data.trajectories.size()); ++k)
    for (int i = 0; i < data.trajectories[k].size(); ++i) {
      traj.push_back(k);
      where.emplace_back(k, i);
    }
  const int N = static_cast<int>(where.size()), n = data.n, m = data.m;
  Eigen::MatrixXd X(N, n), U(N, m);
  for (int r = 0; r < N; ++r) {
    X.row(r) = data.trajectories[where[r].first].x.row(where[r].second);
    U.row(r) = data.trajectories[where[r].first].u.row(where[r].second);
  }
  Eigen::MatrixXd e;
  {
    torch::NoGradGuard no_grad;
    e = U - TensorToEigen(policy.Forward(EigenToTensor(X)));
  }
  summary->residual_autocorrelation = ResidualAutocorrelation(e, traj, 1);
  if (summary->residual_autocorrelation <= 0.5) return;
  int max_len = 0;
  for (const auto& tr : data.trajectories) max_len = std::max(max_len, tr.size());
  int lag = 1;
  // The correlation time: the first lag where the autocorrelation is at the
  // level of its sampling noise (3 / sqrt(N)), or below 0.05.
  const double zero = std::max(0.05, 3.0 / std::sqrt(static_cast<double>(N)));
  while (lag < max_len / 2 && ResidualAutocorrelation(e, traj, lag) > zero) ++lag;
  std::vector<int> rows;
  for (int r = lag; r < N; ++r)
    if (traj[r - lag] == traj[r] && X.row(r).norm() > floor &&
        (U.row(r).cwiseAbs().transpose().array() < 0.98 * policy.u_max.array()).all())
      rows.push_back(r);
  if (static_cast<int>(rows.size()) < 2 * n + 1) return;
  Eigen::MatrixXd Z(rows.size(), n), Xr(rows.size(), n), Ur(rows.size(), m);
  for (size_t k = 0; k < rows.size(); ++k) {
    Z.row(k) = X.row(rows[k] - lag);
    Xr.row(k) = X.row(rows[k]);
    Ur.row(k) = U.row(rows[k]);
  }
  const Eigen::MatrixXd L =
      (Z.transpose() * Xr).colPivHouseholderQr().solve(Z.transpose() * Ur).transpose();
  if (!L.allFinite()) return;
  policy.linear = L;
  policy.MakeTensors();
  policy.net->ZeroOutput();
  summary->method = "instrumental variables (linear)";
  summary->instrument_lag = lag;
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

Policy Wrap(std::shared_ptr<Policy::Impl> impl) {
  Policy p;
  p.impl_ = std::move(impl);
  return p;
}

PolicyFunction AsPolicyFunction(const std::shared_ptr<Policy::Impl>& impl) {
  return [impl](const Eigen::MatrixXd& x) { return Wrap(impl).ActBatch(x); };
}

// D and V of an evaluation; `region`: those of its certified sublevel set.
std::shared_ptr<DFunction::Impl> MakeD(const PolicyEvaluation& ev, bool region = false) {
  auto d = std::make_shared<DFunction::Impl>();
  d->d = region ? ev.region_d : ev.d;
  d->P = region ? ev.region_P : ev.P;
  d->form = ev.form;
  d->MakeTensors();
  return d;
}

// r_i = min(1, |xs_i| / median |xs|), xs = x ./ x_scale: the trust region's radius profile.
Eigen::VectorXd RadiusProfile(const Eigen::MatrixXd& x, const Eigen::VectorXd& x_scale) {
  const Eigen::VectorXd r = (x * x_scale.cwiseInverse().asDiagonal()).rowwise().norm();
  std::vector<double> v(r.data(), r.data() + r.size());
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  const double med = std::max(v[v.size() / 2], 1e-12);
  return (r / med).cwiseMin(1.0);
}

// The spread of the logged actions around c_0: the `quantile` over samples and
// actions of |u_ij - c0_j(x_i)| / (u_max_j r_i). The median, the typical spread,
// is both the step of one improvement and the support band around c_0 where D
// has seen actions. 0 exploration gives the clone's own error (c barely moves).
double DerivedTrustRegion(const Eigen::MatrixXd& x, const Eigen::MatrixXd& u,
                          const Eigen::MatrixXd& u0, const Eigen::VectorXd& u_max,
                          const Eigen::VectorXd& x_scale, double quantile) {
  const Eigen::VectorXd r = RadiusProfile(x, x_scale);
  std::vector<double> v;
  v.reserve(static_cast<size_t>(x.rows() * u.cols()));
  for (int i = 0; i < x.rows(); ++i)
    for (int j = 0; j < u.cols(); ++j)
      if (r(i) > 0.0) v.push_back(std::abs(u(i, j) - u0(i, j)) / (u_max(j) * r(i)));
  if (v.empty()) return 1e-3;
  const size_t k = static_cast<size_t>(quantile * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return std::clamp(v[k], 1e-4, 1.0);
}

struct Improvement {
  double loss = 0.0, eta_predicted = 0.0, satisfied_predicted = 0.0, drift = 0.0;
};

// Policy improvement: maximizes the decrease q = -D_k(x, c(x)) / den(x) within
// `trust_region` of u_ref (c_k) and, when support > 0, within `support` of c_0
// (see d_learning.h).
Improvement ImprovePolicy(Policy::Impl& policy, const DFunction::Impl& d,
                          const Eigen::MatrixXd& states, const Eigen::MatrixXd& u_ref_e,
                          const Eigen::MatrixXd& u_c0_e, double eta_k, double trust_region,
                          double support, const DLearningOptions& o, std::mt19937_64& rng) {
  const auto x = EigenToTensor(states);
  const auto u_ref = EigenToTensor(u_ref_e);
  const auto u_c0 = EigenToTensor(u_c0_e);
  const auto den = d.Denominator(x).clamp_min(1e-300);
  double q_scale = 1.0, q_target = 0.0;
  {
    torch::NoGradGuard no_grad;
    const auto q_ref = -d.Forward(x, u_ref) / den;
    q_scale = std::max(q_ref.abs().median().item<double>(), 1e-12);
    q_target = torch::quantile(q_ref, o.target_quantile).item<double>() / q_scale;
  }
  Improvement out;
  // The linear feedback is trained with the perceptron: a gain change is one
  // step. Adam on the hand-written loss and gradient (policy_improvement.h).
  ImprovementData data;
  data.x = states;
  data.u_ref = u_ref_e;
  data.u_c0 = u_c0_e;
  data.den = TensorToEigen(den.unsqueeze(1)).col(0);
  data.radius = RadiusProfile(states, policy.x_scale);
  data.Q = d.d.Q;
  data.R = d.d.R;
  data.q_scale = q_scale;
  data.q_target = q_target;
  data.trust_region = trust_region;
  data.support = support;
  data.trust_weight = o.trust_weight;
  data.mean_weight = o.mean_weight;
  data.softmin_temperature = o.softmin_temperature;
  ImprovementLoss loss(policy, std::move(data));
  Eigen::VectorXd theta = ImprovementLoss::Flatten(policy), grad;
  FlatAdam adam(loss.num_parameters(), o.policy_learning_rate);
  BatchSampler sampler(static_cast<int>(states.rows()), o.batch_size, rng);
  const int tail = std::max(1, o.policy_steps / 10);
  double tail_sum = 0.0;
  for (int step = 0; step < o.policy_steps; ++step) {
    const auto [idx, len] = sampler.NextIndices();
    const double value = loss.Evaluate(theta, idx, len, &grad);
    adam.Step(grad, &theta);
    if (step >= o.policy_steps - tail) tail_sum += value;
  }
  out.loss = tail_sum / tail;
  ImprovementLoss::Unflatten(theta, &policy);
  policy.SyncLinear();
  torch::NoGradGuard no_grad;
  const auto u = policy.Forward(x);
  const auto q = -d.Forward(x, u) / den;
  out.eta_predicted = q.min().item<double>();
  out.satisfied_predicted = (q > std::max(eta_k, 0.0)).to(torch::kFloat64).mean().item<double>();
  const auto dev = ((u - u_c0).abs() / policy.u_max_t).amax(1);
  out.drift = dev.median().item<double>();
  return out;
}

void FillEvaluation(const PolicyEvaluation& ev, int num_trajectories, IterationRecord* rec) {
  rec->num_trajectories = num_trajectories;
  rec->num_d_samples = ev.num_pairs;
  rec->eta = ev.eta;
  rec->eta_norm = ev.eta_norm;
  rec->eta_rate = ev.eta_rate;
  rec->median_rate = ev.median_rate;
  rec->a = -ev.sigma;
  rec->certified = ev.certified;
  rec->satisfied_fraction = ev.satisfied_fraction;
  rec->solver_status = ev.solver_status;
  rec->b = ev.b;
  rec->b_rms = ev.b_rms;
  rec->b_rms_heldout = ev.b_rms_heldout;
  rec->heldout_satisfied_fraction = ev.heldout_satisfied_fraction;
  rec->eta_policy_before = ev.eta;
  rec->region_fraction = ev.region_fraction;
  rec->settling_bound_s = ev.certified ? ev.settling_bound_s : ev.region_settling_bound_s;
}

// A candidate evaluated on the same data is kept when its certificate
// guarantees convergence sooner (the bound's 2% time: rate and conditioning of
// P together); while neither is certified, when its eta is larger.
bool Better(const PolicyEvaluation& candidate, const PolicyEvaluation& current) {
  if (candidate.certified && current.certified)
    return candidate.settling_bound_s < current.settling_bound_s;
  if (candidate.certified != current.certified) return candidate.certified;
  // Neither certified everywhere: the larger certified sublevel set, then the
  // faster guaranteed convergence on it, then the larger eta.
  if (candidate.region_fraction != current.region_fraction)
    return candidate.region_fraction > current.region_fraction;
  if (candidate.region_settling_bound_s != current.region_settling_bound_s)
    return candidate.region_settling_bound_s < current.region_settling_bound_s;
  return candidate.eta > current.eta;
}

// The samples (x_i, u_i) of the data above the noise floor, for behaviour cloning.
void SamplesAboveFloor(const Dataset& data, double floor, Eigen::MatrixXd* x, Eigen::MatrixXd* u) {
  int count = 0;
  for (const auto& tr : data.trajectories)
    for (int i = 0; i < tr.size(); ++i) count += tr.x.row(i).norm() > floor;
  x->resize(count, data.n);
  u->resize(count, data.m);
  int r = 0;
  for (const auto& tr : data.trajectories)
    for (int i = 0; i < tr.size(); ++i)
      if (tr.x.row(i).norm() > floor) {
        x->row(r) = tr.x.row(i);
        u->row(r) = tr.u.row(i);
        ++r;
      }
}

// The learning state shared by the offline and online drivers: the current
// policy c_k and one improvement step from it.
class Learner {
 public:
  Learner(int n, int m, const DLearningOptions& o) : n_(n), m_(m), o_(o), rng_(o.seed) {}

  std::shared_ptr<Policy::Impl> policy;  // current c_k
  std::shared_ptr<Policy::Impl> c0;

  // Improves c_k under the evaluation `ev` (D_k, P_k) on `states`; returns the
  // candidate c_{k+1} and fills the improvement fields of `rec`.
  // The step is bounded by trust_region around c_k; offline (fixed data) the
  // policy also stays within `support` of c_0, the band of the logged actions
  // where D is known (support 0: no such bound, online, where every policy's
  // flights join the data).
  std::shared_ptr<Policy::Impl> Improve(const PolicyEvaluation& ev, const Eigen::MatrixXd& states,
                                        double trust_region, double support, IterationRecord* rec) {
    const auto t0 = Clock::now();
    auto candidate = policy->Clone();
    // Where D does not certify c_k everywhere, improve on its certified sublevel
    // set, with that set's V: the states beyond it (a pendulum at the edge of
    // what its torque can recover) would pull the policy away from the rest.
    const bool region = !ev.certified && ev.region_fraction > 0.0;
    const auto d = MakeD(ev, region);
    Eigen::MatrixXd x = states;
    if (region) {
      x.resize(ev.region_states.size(), states.cols());
      for (size_t k = 0; k < ev.region_states.size(); ++k)
        x.row(k) = states.row(ev.region_states[k]);
    }
    const Eigen::MatrixXd u_ref = Wrap(policy).ActBatch(x);
    const Eigen::MatrixXd u_c0 = Wrap(c0).ActBatch(x);
    const Improvement imp =
        ImprovePolicy(*candidate, *d, x, u_ref, u_c0, region ? ev.region_eta : ev.eta, trust_region,
                      support, o_, rng_);
    rec->trust_region = trust_region;
    rec->policy_loss = imp.loss;
    rec->eta_policy = imp.eta_predicted;
    rec->policy_satisfied_fraction = imp.satisfied_predicted;
    rec->drift = imp.drift;
    rec->improvement_seconds = SecondsSince(t0);
    rec->improvement_states = static_cast<int>(x.rows());
    return candidate;
  }

  std::mt19937_64& rng() { return rng_; }

 private:
  int n_, m_;
  DLearningOptions o_;
  std::mt19937_64 rng_;
};

bool Converged(const std::vector<IterationRecord>& its, double tol) {
  if (its.size() < 2) return false;
  const auto& a = its[its.size() - 2];
  const auto& b = its.back();
  return b.policy_accepted && b.candidate_certified &&
         std::abs(b.candidate_eta - a.eta) <= tol * std::max(std::abs(a.eta), 1e-12);
}

}  // namespace

void DLearningOptions::Validate() const {
  DLearningOptionsTable().Check(*this);
  evaluation.Validate();
}

void OnlineOptions::Validate() const {
  OnlineOptionsTable().Check(*this);
  rollout.Validate();
}

namespace {

// Under colored exploration the instrumental-variables clone is a second
// candidate for c_0; D, the data's own model, picks the one it rates better (it
// cannot be the logging controller exactly: least squares is biased, and the
// instrumental-variables clone is linear). learner.policy becomes the pick and
// `clone` records both; returns the pick's evaluation.
PolicyEvaluation PickClone(const Dataset& data, const PolicyEvaluator& evaluator, Learner& learner,
                           BehaviourCloneSummary& clone) {
  PolicyEvaluation ev = evaluator.Evaluate(AsPolicyFunction(learner.policy));
  auto iv = learner.policy->Clone();
  BehaviourCloneSummary iv_summary = clone;
  DebiasForColoredExploration(data, evaluator.state_norm_floor(), *iv, &iv_summary);
  clone.residual_autocorrelation = iv_summary.residual_autocorrelation;
  if (iv_summary.method == clone.method) return ev;
  const PolicyEvaluation ev_iv = evaluator.Evaluate(AsPolicyFunction(iv));
  clone.alternative_eta = ev_iv.eta;
  clone.alternative = iv_summary.method;
  if (!Better(ev_iv, ev)) return ev;
  clone.alternative = clone.method;
  clone.alternative_eta = ev.eta;
  clone.method = iv_summary.method;
  clone.instrument_lag = iv_summary.instrument_lag;
  learner.policy = iv;
  return ev_iv;
}

// The trajectories of `ex` cut where |x| first exceeds `radius` (those left with
// fewer than 2 samples dropped).
Dataset CutBeyond(Dataset ex, double radius) {
  Dataset kept;
  kept.n = ex.n;
  kept.m = ex.m;
  kept.has_xdot = ex.has_xdot;
  for (auto& tr : ex.trajectories) {
    int N = 0;
    while (N < tr.size() && tr.x.row(N).norm() <= radius) ++N;
    if (N < 2) continue;
    tr.t.conservativeResize(N);
    tr.x.conservativeResize(N, Eigen::NoChange);
    tr.u.conservativeResize(N, Eigen::NoChange);
    if (tr.xdot.rows() > 0) tr.xdot.conservativeResize(N, Eigen::NoChange);
    kept.trajectories.push_back(std::move(tr));
  }
  return kept;
}

// Action bound: the actuator limit, or where that is unbounded, the data's own
// range with a 25% margin (the D-function has seen nothing beyond it).
Eigen::VectorXd OnlineActionBound(const System& system, const Dataset& data) {
  Eigen::VectorXd u_max = system.action_bound();
  const Eigen::VectorXd data_bound = ActionBoundFromData(data);
  for (int j = 0; j < u_max.size(); ++j)
    if (!std::isfinite(u_max(j)) || u_max(j) > 1.25 * data_bound(j))
      u_max(j) = 1.25 * data_bound(j);
  return u_max;
}

}  // namespace

DLearningResult RunOffline(const Dataset& data, const DLearningOptions& options,
                           const ProgressCallback& progress) {
  options.Validate();
  data.Validate("training data");
  CWP_THROW_IF(data.m < 1, "training data has no action columns u1..um: D-learning needs actions");
  ConfigureThreads(options.num_threads);
  const auto t0 = Clock::now();
  DLearningResult result;
  result.data = data;
  const int num_traj = static_cast<int>(data.trajectories.size());

  // The fit of D does not depend on the policy: built once for the fixed data.
  const PolicyEvaluator evaluator(data, options.evaluation);
  const Eigen::MatrixXd& states = evaluator.states();
  const Eigen::VectorXd u_max = ActionBoundFromData(data);
  Learner learner(data.n, data.m, options);
  // c_0: behaviour clone of the logged actions (with exploration, their mean law).
  learner.policy = NewPolicy(data.n, data.m, RmsPerColumn(evaluator.pair_states()), u_max, options,
                             options.seed);
  result.clone = CloneBehaviour(*learner.policy, evaluator.pair_states(), evaluator.pair_actions(),
                                options, learner.rng());
  PolicyEvaluation ev = PickClone(data, evaluator, learner, result.clone);
  learner.c0 = learner.policy->Clone();
  result.initial_policy = Wrap(learner.c0);
  const Eigen::MatrixXd u_clone = Wrap(learner.c0).ActBatch(evaluator.pair_states());
  // The support band, and the trust region unless given: the logged actions' spread around c_0.
  const double support = DerivedTrustRegion(evaluator.pair_states(), evaluator.pair_actions(),
                                            u_clone, u_max, learner.c0->x_scale, 0.5);
  double trust = options.trust_region < 0 ? support : options.trust_region;
  result.trust_region = trust;
  result.support = support;

  result.initial_evaluation = ev;
  try {
    result.data_certificate = SolveLyapunov(data, options.evaluation.lyapunov);
    result.has_data_certificate = true;
  } catch (const Error&) {
    result.has_data_certificate = false;  // e.g. every pair below the noise floor
  }
  int rejected_in_a_row = 0;
  for (int k = 0; k < options.max_iterations; ++k) {
    const auto t_it = Clock::now();
    IterationRecord rec;
    rec.k = k;
    FillEvaluation(ev, num_traj, &rec);
    const auto candidate = learner.Improve(ev, states, trust, support, &rec);
    const PolicyEvaluation ev_c = evaluator.Evaluate(AsPolicyFunction(candidate));
    rec.candidate_eta = ev_c.eta;
    rec.candidate_certified = ev_c.certified;
    rec.policy_accepted = Better(ev_c, ev);
    if (rec.policy_accepted) {
      learner.policy = candidate;
      ev = ev_c;
      rejected_in_a_row = 0;
    } else {
      trust *= 0.5;
      ++rejected_in_a_row;
    }
    rec.seconds = SecondsSince(t_it);
    result.iterations.push_back(rec);
    result.iteration_policies.push_back(Wrap(learner.policy->Clone()));
    if (progress) progress(rec);
    if (Converged(result.iterations, options.stop_tolerance)) {
      result.stop_reason = "converged: the certified eta changed less than stop_tolerance";
      break;
    }
    if (rejected_in_a_row >= 2) {
      result.stop_reason =
          "no candidate improved the certified eta in two halvings of the trust region";
      break;
    }
  }
  if (result.stop_reason.empty()) result.stop_reason = "iteration cap reached";
  result.policy = Wrap(learner.policy);
  result.evaluation = ev;
  result.d_function.impl_ = MakeD(ev);
  result.seconds = SecondsSince(t0);
  return result;
}

// Long: the online loop of Algorithm 1 (fly c_k from every start with and
// without exploration, fit D on all flights so far, improve, fly the candidate,
// accept it on the closed loop and the certificate); its steps share the growing
// data set, the trust region and the seed stream of the flights.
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
  // Flies c from every grid start: returns the clean rollouts and appends clean
  // and exploratory ones to *d_out (the data of all policies so far).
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
      const Dataset kept = CutBeyond(std::move(ex), 1.5 * start_radius);
      if (!kept.trajectories.empty()) d_out->Append(kept);
    }
    return cl;
  };
  const Controller nominal = [&system](const Eigen::VectorXd& x) {
    return system.NominalControl(x);
  };
  Dataset d_data;
  Dataset latest_clean = fly(nominal, 0, &d_data);

  const Eigen::VectorXd u_max = OnlineActionBound(system, d_data);

  Eigen::MatrixXd xs, us;
  SamplesAboveFloor(d_data, std::max(StateNormFloor(d_data, options.evaluation.lyapunov), 1e-300),
                    &xs, &us);
  CWP_THROW_IF(xs.rows() < 2, "online D-learning: fewer than 2 samples above the noise floor");
  Learner learner(n, m, options);
  learner.policy = NewPolicy(n, m, RmsPerColumn(xs), u_max, options, options.seed);
  // The network starts as a clone of the nominal law on the visited states.
  Eigen::MatrixXd u_nominal(xs.rows(), m);
  for (int i = 0; i < xs.rows(); ++i) u_nominal.row(i) = nominal(xs.row(i).transpose()).transpose();
  result.clone = CloneBehaviour(*learner.policy, xs, u_nominal, options, learner.rng());
  learner.c0 = learner.policy->Clone();
  result.initial_policy = Wrap(learner.c0);
  double trust = options.trust_region;
  if (trust < 0)
    trust =
        DerivedTrustRegion(xs, us, Wrap(learner.c0).ActBatch(xs), u_max, learner.c0->x_scale, 0.5);
  result.trust_region = trust;

  PolicyEvaluation ev =
      PolicyEvaluator(d_data, options.evaluation).Evaluate(AsPolicyFunction(learner.c0));
  result.initial_evaluation = ev;
  for (int k = 0; k < options.max_iterations; ++k) {
    const auto t_it = Clock::now();
    IterationRecord rec;
    rec.k = k;
    FillEvaluation(ev, static_cast<int>(d_data.trajectories.size()), &rec);
    const PolicyEvaluator current_data(d_data, options.evaluation);
    const auto candidate = learner.Improve(ev, current_data.states(), trust, /*support=*/0.0, &rec);

    // Fly the candidate; its flights join the data of all policies either way.
    const Policy cand = Wrap(candidate);
    Dataset cand_d;
    const Dataset flown = fly(cand.AsController(), k + 1, &cand_d);
    d_data.Append(cand_d);
    const PolicyEvaluator evaluator(d_data, options.evaluation);
    const PolicyEvaluation ev_c = evaluator.Evaluate(AsPolicyFunction(candidate));
    std::vector<ClosedLoopMetrics> metrics, before;
    for (const auto& tr : flown.trajectories) metrics.push_back(EvaluateTrajectory(tr));
    for (const auto& tr : latest_clean.trajectories) before.push_back(EvaluateTrajectory(tr));
    const ClosedLoopSummary s = Summarize(metrics), s_before = Summarize(before);
    rec.candidate_converged_fraction = s.converged_fraction;
    rec.candidate_median_settling_time = s.median_settling_time;
    rec.candidate_certified = ev_c.certified;
    rec.candidate_eta = ev_c.eta;
    // Accept c_{k+1} only if it converges from every start c_k converged from,
    // settles no slower (median over the grid), and, when c_k was certified, is
    // certified too.
    rec.policy_accepted = !(s.converged_fraction + 1e-12 < s_before.converged_fraction ||
                            (ev.certified && !ev_c.certified) ||
                            !(s.median_settling_time <= s_before.median_settling_time));
    if (rec.policy_accepted) {
      learner.policy = candidate;
      latest_clean = flown;
      ev = ev_c;
      rec.closed_loop_converged_fraction = s.converged_fraction;
      rec.closed_loop_median_settling_time = s.median_settling_time;
    } else {
      trust *= 0.5;
      ev = evaluator.Evaluate(AsPolicyFunction(learner.policy));  // c_k on the grown data
      rec.closed_loop_converged_fraction = s_before.converged_fraction;
      rec.closed_loop_median_settling_time = s_before.median_settling_time;
    }
    rec.seconds = SecondsSince(t_it);
    result.iterations.push_back(rec);
    result.iteration_policies.push_back(Wrap(learner.policy->Clone()));
    if (progress) progress(rec);
    if (Converged(result.iterations, options.stop_tolerance)) {
      result.stop_reason = "converged: the certified eta changed less than stop_tolerance";
      break;
    }
  }
  if (result.stop_reason.empty()) result.stop_reason = "iteration cap reached";
  result.evaluation = ev;
  result.policy = Wrap(learner.policy);
  result.d_function.impl_ = MakeD(ev);
  result.data = d_data;
  result.seconds = SecondsSince(t0);
  return result;
}

// Long: RunOnline's loop with the flights flown by the caller (images, a
// simulated or real drone); the same steps in the same order.
DLearningResult RunOnlineWithFlights(const FlightBatch& initial, const FlyFunction& fly,
                                     const DLearningOptions& options, bool require_no_slower,
                                     const ProgressCallback& progress) {
  options.Validate();
  initial.data.Validate("initial flights");
  CWP_THROW_IF(initial.data.m < 1,
               "initial flights have no action columns: D-learning needs actions");
  CWP_THROW_IF(!fly, "online D-learning needs a flight function");
  ConfigureThreads(options.num_threads);
  const auto t0 = Clock::now();
  DLearningResult result;
  const int n = initial.data.n, m = initial.data.m;
  Dataset d_data = initial.data;

  const PolicyEvaluator initial_evaluator(d_data, options.evaluation);
  const Eigen::VectorXd u_max = ActionBoundFromData(d_data);
  Learner learner(n, m, options);
  learner.policy =
      NewPolicy(n, m, RmsPerColumn(initial_evaluator.pair_states()), u_max, options, options.seed);
  result.clone = CloneBehaviour(*learner.policy, initial_evaluator.pair_states(),
                                initial_evaluator.pair_actions(), options, learner.rng());
  learner.c0 = learner.policy->Clone();
  result.initial_policy = Wrap(learner.c0);
  double trust = options.trust_region;
  if (trust < 0)
    trust = DerivedTrustRegion(initial_evaluator.pair_states(), initial_evaluator.pair_actions(),
                               Wrap(learner.c0).ActBatch(initial_evaluator.pair_states()), u_max,
                               learner.c0->x_scale, 0.5);
  result.trust_region = trust;
  result.initial_evaluation = initial_evaluator.Evaluate(AsPolicyFunction(learner.c0));

  auto check = [&](const FlightBatch& b) {
    CWP_THROW_IF(b.data.n != n || b.data.m != m, "online D-learning: flights have n=", b.data.n,
                 ", m=", b.data.m, "; expected n=", n, ", m=", m);
  };
  // The bar a candidate must clear: the flights of the network c_0 actually is
  // (its behaviour clone), flown the same way as every candidate.
  FlightBatch bar = fly(Wrap(learner.c0->Clone()), 0);
  check(bar);
  if (!bar.data.trajectories.empty()) d_data.Append(bar.data);
  PolicyEvaluation ev =
      PolicyEvaluator(d_data, options.evaluation).Evaluate(AsPolicyFunction(learner.c0));

  for (int k = 0; k < options.max_iterations; ++k) {
    const auto t_it = Clock::now();
    IterationRecord rec;
    rec.k = k;
    FillEvaluation(ev, static_cast<int>(d_data.trajectories.size()), &rec);
    const PolicyEvaluator current_data(d_data, options.evaluation);
    const auto candidate = learner.Improve(ev, current_data.states(), trust, /*support=*/0.0, &rec);
    FlightBatch flown = fly(Wrap(candidate->Clone()), k + 1);
    check(flown);
    if (!flown.data.trajectories.empty()) d_data.Append(flown.data);
    const PolicyEvaluator evaluator(d_data, options.evaluation);
    const PolicyEvaluation ev_c = evaluator.Evaluate(AsPolicyFunction(candidate));
    rec.candidate_converged_fraction = flown.converged_fraction;
    rec.candidate_median_settling_time = flown.median_settling_time_s;
    rec.candidate_certified = ev_c.certified;
    rec.candidate_eta = ev_c.eta;
    const bool slower =
        require_no_slower && !(flown.median_settling_time_s <= bar.median_settling_time_s);
    rec.policy_accepted = !(flown.converged_fraction + 1e-12 < bar.converged_fraction ||
                            (ev.certified && !ev_c.certified) || slower);
    if (rec.policy_accepted) {
      learner.policy = candidate;
      bar = std::move(flown);
      ev = ev_c;
    } else {
      trust *= 0.5;
      ev = evaluator.Evaluate(AsPolicyFunction(learner.policy));
    }
    rec.closed_loop_converged_fraction = bar.converged_fraction;
    rec.closed_loop_median_settling_time = bar.median_settling_time_s;
    rec.seconds = SecondsSince(t_it);
    result.iterations.push_back(rec);
    result.iteration_policies.push_back(Wrap(learner.policy->Clone()));
    if (progress) progress(rec);
  }
  result.stop_reason = "iteration cap reached";
  result.evaluation = ev;
  result.policy = Wrap(learner.policy);
  result.d_function.impl_ = MakeD(ev);
  result.data = d_data;
  result.seconds = SecondsSince(t0);
  return result;
}

DTruthCheck CheckDAgainstTruth(const System& system, const DFunction& d,
                               const Eigen::VectorXd& action_bound, int count, std::uint64_t seed) {
  const int n = system.state_dim(), m = system.action_dim();
  CWP_THROW_IF(d.P().rows() != n || d.basis().R.cols() != m, "D-function has n=", d.P().rows(),
               ", m=", d.basis().R.cols(), " but system '", system.name(), "' has n=", n,
               ", m=", m);
  CWP_THROW_IF(action_bound.size() != m, "action bound has ", action_bound.size(),
               " entries, expected ", m);
  const auto states = system.RandomStarts(count, seed);
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ULL);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  Eigen::MatrixXd X(states.size(), n), U(states.size(), m);
  for (size_t i = 0; i < states.size(); ++i) {
    X.row(i) = states[i].transpose();
    for (int j = 0; j < m; ++j) U(i, j) = uniform(rng) * action_bound(j);
  }
  const Eigen::VectorXd D = d.Evaluate(X, U);
  const Eigen::MatrixXd grad = d.basis().GradientU(X);
  const Eigen::MatrixXd& P = d.P();
  double se = 0, st = 0, ge = 0, gt = 0, scale = 0;
  const double h = 1e-6;
  for (int i = 0; i < X.rows(); ++i) {
    const Eigen::VectorXd x = X.row(i).transpose(), u = U.row(i).transpose();
    const double d_true = 2.0 * x.dot(P * system.Dynamics(x, u));
    Eigen::VectorXd g_true(m);
    for (int j = 0; j < m; ++j) {
      Eigen::VectorXd e = Eigen::VectorXd::Zero(m);
      e(j) = h;
      g_true(j) =
          2.0 * x.dot(P * (system.Dynamics(x, u + e) - system.Dynamics(x, u - e))) / (2 * h);
    }
    se += (D(i) - d_true) * (D(i) - d_true);
    st += d_true * d_true;
    ge += (grad.row(i).transpose() - g_true).squaredNorm();
    gt += g_true.squaredNorm();
    scale += std::pow(d_true / x.squaredNorm(), 2);
  }
  DTruthCheck out;
  out.samples = static_cast<int>(X.rows());
  out.d_relative_rms = std::sqrt(se / std::max(st, 1e-300));
  out.grad_relative_rms = std::sqrt(ge / std::max(gt, 1e-300));
  out.d_true_rms = std::sqrt(scale / std::max(1, out.samples));
  return out;
}

}  // namespace cwp
