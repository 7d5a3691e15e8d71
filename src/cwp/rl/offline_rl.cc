#include "cwp/rl/offline_rl.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/optim/adam.h>
#include <torch/serialize.h>

#include <chrono>
#include <cmath>
#include <random>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/input_limits.h"
#include "cwp/core/json_seal.h"
#include "cwp/dlearning/networks.h"
#include "cwp/learn/threads.h"
#include "cwp/rl/rl_losses.h"

namespace cwp {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// ---- losses (rl_losses.h) ----
namespace rl {

torch::Tensor TdTarget(const torch::Tensor& r, double gamma, const torch::Tensor& q_next) {
  return r + gamma * q_next;
}

torch::Tensor SmoothedTargetAction(const torch::Tensor& a, const torch::Tensor& noise,
                                   double clip) {
  return (a + noise.clamp(-clip, clip)).clamp(-1.0, 1.0);
}

torch::Tensor ExpectileLoss(const torch::Tensor& d, double tau) {
  const auto weight = torch::where(d < 0, torch::full_like(d, 1.0 - tau), torch::full_like(d, tau));
  return (weight * d * d).mean();
}

torch::Tensor AdvantageWeights(const torch::Tensor& advantage, double beta, double max_weight) {
  return torch::exp(beta * advantage).clamp_max(max_weight);
}

torch::Tensor CqlPenalty(const torch::Tensor& q_ood, const torch::Tensor& q_data,
                         double temperature) {
  return (temperature * torch::logsumexp(q_ood / temperature, 1) - q_data).mean();
}

torch::Tensor TanhGaussianLogProb(const torch::Tensor& pre, const torch::Tensor& mean,
                                  const torch::Tensor& log_std) {
  const auto z = (pre - mean) * torch::exp(-log_std);
  const auto normal = -0.5 * z * z - log_std - 0.5 * std::log(2.0 * M_PI);
  // log(1 - tanh(p)^2) = 2 (log 2 - p - softplus(-2 p)), stable for large |p|.
  const auto jacobian = 2.0 * (std::log(2.0) - pre - torch::softplus(-2.0 * pre));
  return (normal - jacobian).sum(-1);
}

}  // namespace rl

// ---- names and options ----
const char* ToString(RlAlgorithm a) {
  switch (a) {
    case RlAlgorithm::kBc:
      return "bc";
    case RlAlgorithm::kDdpg:
      return "ddpg";
    case RlAlgorithm::kTd3Bc:
      return "td3bc";
    case RlAlgorithm::kIql:
      return "iql";
    case RlAlgorithm::kCql:
      return "cql";
  }
  return "?";
}

RlAlgorithm ParseRlAlgorithm(const std::string& name) {
  for (RlAlgorithm a : {RlAlgorithm::kBc, RlAlgorithm::kDdpg, RlAlgorithm::kTd3Bc,
                        RlAlgorithm::kIql, RlAlgorithm::kCql})
    if (name == ToString(a)) return a;
  throw Error("algorithm '" + name + "' is not one of bc, ddpg, td3bc, iql, cql");
}

RlOptions RlOptions::Defaults(RlAlgorithm a) {
  RlOptions o;
  o.algorithm = a;
  if (a == RlAlgorithm::kCql) o.actor_learning_rate = 1e-4;
  return o;
}

void RlOptions::Validate() const {
  const std::string p = std::string("rl ") + ToString(algorithm) + ": ";
  CWP_THROW_IF(hidden < 1 || hidden > kMaxNetworkWidth, p, "hidden must be in [1, ",
               kMaxNetworkWidth, "], got ", hidden);
  CWP_THROW_IF(layers < 2 || layers > kMaxNetworkLayers, p, "layers must be in [2, ",
               kMaxNetworkLayers, "], got ", layers);
  CWP_THROW_IF(steps < 1 || steps > 100'000'000, p, "steps must be in [1, 100000000], got ", steps);
  CWP_THROW_IF(batch_size < 1 || batch_size > 1'000'000, p,
               "batch_size must be in [1, 1000000], got ", batch_size);
  CWP_THROW_IF(!(actor_learning_rate > 0 && actor_learning_rate <= 10) ||
                   !(critic_learning_rate > 0 && critic_learning_rate <= 10),
               p, "learning rates must be in (0, 10]");
  CWP_THROW_IF(!(tau > 0 && tau <= 1), p, "tau must be in (0, 1], got ", tau);
  CWP_THROW_IF(!(gamma >= 0 && gamma < 1), p, "gamma must be in [0, 1), got ", gamma);
  CWP_THROW_IF(!(action_weight >= 0), p, "action_weight must be >= 0, got ", action_weight);
  CWP_THROW_IF(behaviour_clone_steps < 0 || behaviour_clone_steps > 100'000'000, p,
               "behaviour_clone_steps must be in [0, 100000000], got ", behaviour_clone_steps);
  CWP_THROW_IF(!(td3_alpha > 0), p, "td3_alpha must be > 0, got ", td3_alpha);
  CWP_THROW_IF(!(policy_noise >= 0) || !(noise_clip >= 0), p,
               "policy_noise and noise_clip must be >= 0");
  CWP_THROW_IF(policy_delay < 1 || policy_delay > 1000, p,
               "policy_delay must be in [1, 1000], got ", policy_delay);
  CWP_THROW_IF(!(iql_expectile > 0 && iql_expectile < 1), p,
               "iql_expectile must be in (0, 1), got ", iql_expectile);
  CWP_THROW_IF(!(iql_beta >= 0) || !(iql_max_weight > 0), p,
               "iql_beta must be >= 0 and iql_max_weight > 0");
  CWP_THROW_IF(!(cql_alpha >= 0), p, "cql_alpha must be >= 0, got ", cql_alpha);
  CWP_THROW_IF(cql_samples < 1 || cql_samples > 1024, p, "cql_samples must be in [1, 1024], got ",
               cql_samples);
  CWP_THROW_IF(!(cql_temperature > 0), p, "cql_temperature must be > 0, got ", cql_temperature);
  CWP_THROW_IF(!(exploration_sigma >= 0), p, "exploration_sigma must be >= 0, got ",
               exploration_sigma);
  CWP_THROW_IF(history_points < 1 || history_points > 1'000'000, p,
               "history_points must be in [1, 1000000], got ", history_points);
}

const OptionsTable<RlOptions>& RlOptionsTable() {
  static const OptionsTable<RlOptions> t = [] {
    using O = RlOptions;
    using R = JsonRange;
    OptionsTable<O> t("rl");
    t.Field("steps", &O::steps, "gradient steps (one critic update each)", R::Closed(1, 1e8));
    t.Field("seed", &O::seed, "network initialization, minibatches, noise");
    t.Field("hidden", &O::hidden, "hidden width of actor and critics",
            R::Closed(1, kMaxNetworkWidth));
    t.Field("batch_size", &O::batch_size, "transitions per minibatch", R::Closed(1, 1e6));
    t.Field("actor_learning_rate", &O::actor_learning_rate, "Adam step of the actor",
            R::OpenClosed(0, 10));
    t.Field("critic_learning_rate", &O::critic_learning_rate, "Adam step of the critics",
            R::OpenClosed(0, 10));
    t.Field("tau", &O::tau, "soft target update rate", R::OpenClosed(0, 1));
    t.Field("gamma", &O::gamma, "discount per transition", R::ClosedOpen(0, 1));
    t.Field("action_weight", &O::action_weight, "rho in the reward -(|x|^2 + rho |u|^2)",
            R{.lo = 0});
    t.Field("clip_targets", &O::clip_targets,
            "DDPG: clip TD targets to the return range (help beyond the method)");
    t.Field("behaviour_clone_steps", &O::behaviour_clone_steps,
            "DDPG: behaviour-cloning warm start steps (help beyond the method)", R::Closed(0, 1e8));
    t.Field("td3_alpha", &O::td3_alpha, "TD3+BC: weight of the Q term",
            R{.lo = 0, .lo_open = true});
    t.Field("policy_noise", &O::policy_noise, "TD3+BC: target smoothing noise [u_max]", R{.lo = 0});
    t.Field("noise_clip", &O::noise_clip, "TD3+BC: its clip [u_max]", R{.lo = 0});
    t.Field("policy_delay", &O::policy_delay, "TD3+BC: critic updates per actor update",
            R::Closed(1, 1000));
    t.Field("iql_expectile", &O::iql_expectile, "IQL: expectile of the value", R::Open(0, 1));
    t.Field("iql_beta", &O::iql_beta, "IQL: inverse temperature of the advantage weights",
            R{.lo = 0});
    t.Field("iql_max_weight", &O::iql_max_weight, "IQL: cap of the advantage weights",
            R{.lo = 0, .lo_open = true});
    t.Field("cql_alpha", &O::cql_alpha, "CQL: weight of the conservative penalty", R{.lo = 0});
    t.Field("cql_samples", &O::cql_samples, "CQL: actions sampled per state for the logsumexp",
            R::Closed(1, 1024));
    t.Field("cql_temperature", &O::cql_temperature, "CQL: temperature of the logsumexp",
            R{.lo = 0, .lo_open = true});
    t.Field("exploration_sigma", &O::exploration_sigma,
            "online DDPG: Gaussian exploration noise [u_max]", R{.lo = 0});
    t.Field("threads", &O::num_threads, "libtorch threads (0: all cores)", R::Closed(0, 1024));
    return t;
  }();
  return t;
}

nlohmann::json RlOptionsJson(const RlOptions& o) {
  // The keys only one algorithm reads.
  static const std::pair<RlAlgorithm, std::vector<std::string>> kOwn[] = {
      {RlAlgorithm::kDdpg, {"clip_targets", "behaviour_clone_steps", "exploration_sigma"}},
      {RlAlgorithm::kTd3Bc, {"td3_alpha", "policy_noise", "noise_clip", "policy_delay"}},
      {RlAlgorithm::kIql, {"iql_expectile", "iql_beta", "iql_max_weight"}},
      {RlAlgorithm::kCql, {"cql_alpha", "cql_samples", "cql_temperature"}}};
  nlohmann::json j = RlOptionsTable().Write(o);
  for (const auto& [a, keys] : kOwn)
    if (a != o.algorithm)
      for (const auto& k : keys) j.erase(k);
  j.erase("threads");
  j["num_threads"] = o.num_threads;
  j["algorithm"] = ToString(o.algorithm);
  j["layers"] = o.layers;
  j["help"] = o.Help();
  if (o.algorithm == RlAlgorithm::kCql) {
    j["backup"] = "deterministic";
    j["target_entropy"] = "-m";
  }
  return j;
}

std::vector<std::string> RlOptions::Help() const {
  std::vector<std::string> h;
  if (clip_targets) h.push_back("TD targets clipped to the return range");
  if (behaviour_clone_steps > 0)
    h.push_back("behaviour-cloning warm start (" + std::to_string(behaviour_clone_steps) +
                " steps)");
  return h;
}

// ---- trainer ----
namespace {

void SoftUpdate(const Mlp& target, const Mlp& source, double tau) {
  torch::NoGradGuard no_grad;
  auto t = target->parameters();
  auto s = source->parameters();
  for (size_t i = 0; i < t.size(); ++i) t[i].mul_(1.0 - tau).add_(s[i], tau);
}

Mlp CloneNet(const Mlp& net) { return CloneMlp(net); }

void SetRequiresGrad(const std::vector<Mlp>& nets, bool on) {
  for (const auto& n : nets)
    for (auto& p : n->parameters()) p.set_requires_grad(on);
}

struct Transitions {
  Eigen::MatrixXd x, x1, u;
};

Transitions Pairs(const Dataset& data) {
  int N = 0;
  for (const auto& tr : data.trajectories) N += std::max(0, tr.size() - 1);
  Transitions t;
  t.x.resize(N, data.n);
  t.x1.resize(N, data.n);
  t.u.resize(N, data.m);
  int r = 0;
  for (const auto& tr : data.trajectories)
    for (int i = 0; i + 1 < tr.size(); ++i, ++r) {
      t.x.row(r) = tr.x.row(i);
      t.x1.row(r) = tr.x.row(i + 1);
      t.u.row(r) = tr.u.row(i);
    }
  return t;
}

}  // namespace

struct RlTrainer::Impl {
  RlOptions o;
  int n = 0, m = 0;
  double X2 = 0, U2 = 0, q_min = 0;
  torch::Tensor X, X1, A, R;  // buffer: states, next states, normalized actions, rewards
  std::shared_ptr<Policy::Impl> actor, actor_target;
  std::vector<Mlp> q, q_target;
  Mlp v{nullptr};
  torch::Tensor log_std, log_alpha;  // CQL
  std::unique_ptr<torch::optim::Adam> actor_opt, critic_opt, v_opt, alpha_opt;
  at::Generator gen;
  std::mt19937_64 rng;
  int step = 0;
  std::vector<RlProgress> history;
  Clock::time_point t0 = Clock::now();

  torch::Tensor Qnet(Mlp net, const torch::Tensor& x, const torch::Tensor& a) {
    return net->forward(torch::cat({x / actor->x_scale_t, a}, 1)).squeeze(1);
  }
  torch::Tensor MinQ(const std::vector<Mlp>& nets, const torch::Tensor& x, const torch::Tensor& a) {
    torch::Tensor r = Qnet(nets[0], x, a);
    for (size_t i = 1; i < nets.size(); ++i) r = torch::min(r, Qnet(nets[i], x, a));
    return r;
  }
  torch::Tensor Act(const Policy::Impl& p, const torch::Tensor& x) const {
    return p.Forward(x) / p.u_max_t;
  }
  // CQL: K tanh-Gaussian samples per row of x: actions (B*K x m), log-probs (B x K).
  std::pair<torch::Tensor, torch::Tensor> Sample(const torch::Tensor& x, int K) {
    const auto mean = actor->PreActivation(x).unsqueeze(1).expand({x.size(0), K, m});
    const auto ls = log_std.clamp(-5.0, 2.0);
    const auto eps = torch::randn({x.size(0), K, m}, gen, torch::kFloat64);
    const auto pre = mean + torch::exp(ls) * eps;
    return {torch::tanh(pre).reshape({-1, m}), rl::TanhGaussianLogProb(pre, mean, ls)};
  }
  static torch::Tensor Repeat(const torch::Tensor& x, int K) {
    return x.unsqueeze(1).expand({x.size(0), K, x.size(1)}).reshape({-1, x.size(1)});
  }
  void Append(const Dataset& data) {
    CWP_THROW_IF(data.n != n || data.m != m, "rl: data of dimensions n=", data.n, ", m=", data.m,
                 " added to a learner of n=", n, ", m=", m);
    const Transitions t = Pairs(data);
    if (t.x.rows() == 0) return;
    const Eigen::VectorXd r =
        -(t.x.rowwise().squaredNorm() / X2 + o.action_weight * t.u.rowwise().squaredNorm() / U2);
    const torch::Tensor x = EigenToTensor(t.x), x1 = EigenToTensor(t.x1),
                        a = (EigenToTensor(t.u) / actor->u_max_t).clamp(-1.0, 1.0),
                        rr = EigenToTensor(r).squeeze(1);
    if (!X.defined()) {
      X = x, X1 = x1, A = a, R = rr;
    } else {
      X = torch::cat({X, x}), X1 = torch::cat({X1, x1}), A = torch::cat({A, a}),
      R = torch::cat({R, rr});
    }
  }
  void Step(double& critic_loss, double& mean_q, double& actor_loss);
  // One update of each algorithm on the batch (x, a, r, x1); Step picks it.
  struct Batch {
    torch::Tensor x, x1, a, r;
  };
  struct Losses {
    double critic = 0.0, mean_q = 0.0, actor = 0.0;
  };
  Losses StepBc(const Batch& b);
  Losses StepIql(const Batch& b);
  Losses StepCql(const Batch& b);
  Losses StepDdpg(const Batch& b);  ///< DDPG and TD3+BC
};

RlTrainer::RlTrainer(const Dataset& data, const RlOptions& options)
    : impl_(std::make_unique<Impl>()) {
  options.Validate();
  data.Validate("reinforcement-learning data");
  CWP_THROW_IF(data.m < 1, "rl: the data has no action columns u1..um");
  ConfigureThreads(options.num_threads);
  Impl& s = *impl_;
  s.o = options;
  s.n = data.n;
  s.m = data.m;
  const Transitions t = Pairs(data);
  CWP_THROW_IF(t.x.rows() < 1, "rl: the data has no transitions (every trajectory has one sample)");
  s.X2 = std::max(t.x.rowwise().squaredNorm().mean(), 1e-300);
  s.U2 = std::max(t.u.rowwise().squaredNorm().mean(), 1e-300);
  Eigen::VectorXd u_max = t.u.cwiseAbs().colwise().maxCoeff().transpose();
  for (int j = 0; j < s.m; ++j)
    CWP_THROW_IF(!(u_max(j) > 0), "rl: action column u", j + 1, " is zero in every sample");
  const Eigen::VectorXd r = -(t.x.rowwise().squaredNorm() / s.X2 +
                              options.action_weight * t.u.rowwise().squaredNorm() / s.U2);
  s.q_min = r.minCoeff() / (1.0 - options.gamma);
  s.gen = at::make_generator<at::CPUGeneratorImpl>(options.seed * 0x9E3779B97F4A7C15ULL + 3);
  s.rng.seed(options.seed * 0x9E3779B97F4A7C15ULL + 7);

  s.actor = std::make_shared<Policy::Impl>();
  s.actor->hidden = options.hidden;
  s.actor->layers = options.layers;
  s.actor->x_scale = RmsPerColumn(t.x);
  s.actor->u_max = u_max;
  s.actor->net = MakeMlp(s.n, options.hidden, s.m, options.layers, options.seed);
  s.actor->MakeTensors();
  s.Append(data);

  const RlAlgorithm a = options.algorithm;
  const int critics = a == RlAlgorithm::kBc ? 0 : a == RlAlgorithm::kDdpg ? 1 : 2;
  std::vector<torch::Tensor> critic_params;
  for (int i = 0; i < critics; ++i) {
    s.q.push_back(MakeMlp(s.n + s.m, options.hidden, 1, options.layers, options.seed + 1 + i));
    s.q_target.push_back(CloneNet(s.q.back()));
    for (const auto& p : s.q.back()->parameters()) critic_params.push_back(p);
  }
  std::vector<torch::Tensor> actor_params = s.actor->net->parameters();
  if (a == RlAlgorithm::kCql) {
    s.log_std = torch::zeros({1, s.m}, torch::kFloat64).set_requires_grad(true);
    s.log_alpha = torch::zeros({1}, torch::kFloat64).set_requires_grad(true);
    actor_params.push_back(s.log_std);
    s.alpha_opt = std::make_unique<torch::optim::Adam>(
        std::vector<torch::Tensor>{s.log_alpha},
        torch::optim::AdamOptions(options.actor_learning_rate));
  }
  if (a == RlAlgorithm::kIql) {
    s.v = MakeMlp(s.n, options.hidden, 1, options.layers, options.seed + 11);
    s.v_opt = std::make_unique<torch::optim::Adam>(
        s.v->parameters(), torch::optim::AdamOptions(options.critic_learning_rate));
  }
  if (!critic_params.empty())
    s.critic_opt = std::make_unique<torch::optim::Adam>(
        critic_params, torch::optim::AdamOptions(options.critic_learning_rate));
  // A behaviour-cloning warm start (help, named by RlOptions::Help) before the
  // actor's own optimizer sees it.
  if (options.behaviour_clone_steps > 0) {
    torch::optim::Adam bc(s.actor->net->parameters(), torch::optim::AdamOptions(2e-3));
    std::uniform_int_distribution<int64_t> pick(0, s.X.size(0) - 1);
    std::vector<int64_t> idx(static_cast<size_t>(options.batch_size));
    for (int k = 0; k < options.behaviour_clone_steps; ++k) {
      for (auto& i : idx) i = pick(s.rng);
      const auto ib = torch::from_blob(idx.data(), {options.batch_size}, torch::kInt64);
      const auto err = s.Act(*s.actor, s.X.index_select(0, ib)) - s.A.index_select(0, ib);
      const auto loss = (err * err).sum(1).mean();
      bc.zero_grad();
      loss.backward();
      bc.step();
    }
  }
  s.actor_target = s.actor->Clone();
  s.actor_opt = std::make_unique<torch::optim::Adam>(
      actor_params, torch::optim::AdamOptions(options.actor_learning_rate));
}

RlTrainer::~RlTrainer() = default;

void RlTrainer::AddData(const Dataset& data) {
  data.Validate("reinforcement-learning data");
  impl_->Append(data);
}

void RlTrainer::Impl::Step(double& critic_loss, double& mean_q, double& actor_loss) {
  ++step;
  const int B = o.batch_size;
  std::uniform_int_distribution<int64_t> pick(0, X.size(0) - 1);
  std::vector<int64_t> idx(static_cast<size_t>(B));
  for (auto& i : idx) i = pick(rng);
  const auto ib = torch::from_blob(idx.data(), {B}, torch::kInt64);
  const Batch b{X.index_select(0, ib), X1.index_select(0, ib), A.index_select(0, ib),
                R.index_select(0, ib)};
  Losses l;
  switch (o.algorithm) {
    case RlAlgorithm::kBc:
      l = StepBc(b);
      break;
    case RlAlgorithm::kIql:
      l = StepIql(b);
      break;
    case RlAlgorithm::kCql:
      l = StepCql(b);
      break;
    default:
      l = StepDdpg(b);
  }
  critic_loss = l.critic;
  mean_q = l.mean_q;
  actor_loss = l.actor;
}

RlTrainer::Impl::Losses RlTrainer::Impl::StepBc(const Batch& b) {
  const auto& [x, x1, a, r] = b;
  Losses out;
  const auto sq = [](const torch::Tensor& e) { return (e * e).sum(1); };
  const auto loss = sq(Act(*actor, x) - a).mean();
  actor_opt->zero_grad();
  loss.backward();
  actor_opt->step();
  out.critic = out.actor = loss.item<double>();
  return out;
}

// IQL: the value by expectile regression on the target critics, the critics by
// TD to it, the actor by advantage-weighted cloning.
RlTrainer::Impl::Losses RlTrainer::Impl::StepIql(const Batch& b) {
  const auto& [x, x1, a, r] = b;
  Losses out;
  const auto sq = [](const torch::Tensor& e) { return (e * e).sum(1); };
  torch::Tensor q_t;
  {
    torch::NoGradGuard ng;
    q_t = MinQ(q_target, x, a);
  }
  const auto vx = v->forward(x / actor->x_scale_t).squeeze(1);
  const auto v_loss = rl::ExpectileLoss(q_t - vx, o.iql_expectile);
  v_opt->zero_grad();
  v_loss.backward();
  v_opt->step();
  torch::Tensor y;
  {
    torch::NoGradGuard ng;
    y = rl::TdTarget(r, o.gamma, v->forward(x1 / actor->x_scale_t).squeeze(1));
  }
  torch::Tensor loss = torch::zeros({}, torch::kFloat64);
  for (const auto& net : q) loss = loss + (Qnet(net, x, a) - y).pow(2).mean();
  critic_opt->zero_grad();
  loss.backward();
  critic_opt->step();
  const auto w = rl::AdvantageWeights(q_t - vx.detach(), o.iql_beta, o.iql_max_weight);
  const auto actor_l = (w * sq(Act(*actor, x) - a)).mean();
  actor_opt->zero_grad();
  actor_l.backward();
  actor_opt->step();
  for (size_t i = 0; i < q.size(); ++i) SoftUpdate(q_target[i], q[i], o.tau);
  out.critic = loss.item<double>();
  out.mean_q = q_t.mean().item<double>();
  out.actor = actor_l.item<double>();
  return out;
}

// CQL(SAC): the critics by TD plus the conservative penalty on random, current
// and next-state actions; the actor and the entropy temperature as in SAC.
RlTrainer::Impl::Losses RlTrainer::Impl::StepCql(const Batch& b) {
  const auto& [x, x1, a, r] = b;
  const int B = o.batch_size;
  Losses out;
  torch::Tensor y;
  {
    torch::NoGradGuard ng;
    const auto [a1, logp1] = Sample(x1, 1);
    (void)logp1;  // deterministic backup: no entropy term in the target
    y = rl::TdTarget(r, o.gamma, MinQ(q_target, x1, a1));
  }
  const int K = o.cql_samples;
  torch::Tensor a_rand, a_cur, lp_cur, a_next, lp_next;
  {
    torch::NoGradGuard ng;
    a_rand = torch::rand({B * K, m}, gen, torch::kFloat64) * 2.0 - 1.0;
    std::tie(a_cur, lp_cur) = Sample(x, K);
    std::tie(a_next, lp_next) = Sample(x1, K);
  }
  const auto xr = Repeat(x, K);
  const double log_uniform = m * std::log(0.5);
  torch::Tensor loss = torch::zeros({}, torch::kFloat64);
  for (const auto& net : q) {
    const auto q_data = Qnet(net, x, a);
    const auto ood = torch::cat(
        {Qnet(net, xr, a_rand).view({B, K}) - log_uniform,
         Qnet(net, xr, a_cur).view({B, K}) - lp_cur, Qnet(net, xr, a_next).view({B, K}) - lp_next},
        1);
    loss = loss + (q_data - y).pow(2).mean() +
           o.cql_alpha * rl::CqlPenalty(ood, q_data, o.cql_temperature);
  }
  critic_opt->zero_grad();
  loss.backward();
  critic_opt->step();
  // Actor and entropy temperature (SAC), critics frozen.
  SetRequiresGrad(q, false);
  const auto [a_pi, lp_pi] = Sample(x, 1);
  const auto lp = lp_pi.squeeze(1);
  const auto alpha = torch::exp(log_alpha).detach();
  const auto q_pi = MinQ(q, x, a_pi);
  const auto actor_l = (alpha * lp - q_pi).mean();
  actor_opt->zero_grad();
  actor_l.backward();
  actor_opt->step();
  SetRequiresGrad(q, true);
  const auto alpha_l = -(log_alpha * (lp.detach() - static_cast<double>(m))).mean();
  alpha_opt->zero_grad();
  alpha_l.backward();
  alpha_opt->step();
  for (size_t i = 0; i < q.size(); ++i) SoftUpdate(q_target[i], q[i], o.tau);
  out.critic = loss.item<double>();
  out.mean_q = q_pi.mean().item<double>();
  out.actor = actor_l.item<double>();
  return out;
}

// DDPG and TD3+BC (smoothed target actions, delayed actor, the BC term).
RlTrainer::Impl::Losses RlTrainer::Impl::StepDdpg(const Batch& b) {
  const auto& [x, x1, a, r] = b;
  const int B = o.batch_size;
  Losses out;
  const bool td3 = o.algorithm == RlAlgorithm::kTd3Bc;
  torch::Tensor y;
  {
    torch::NoGradGuard ng;
    torch::Tensor a1 = Act(*actor_target, x1);
    if (td3)
      a1 = rl::SmoothedTargetAction(a1, o.policy_noise * torch::randn({B, m}, gen, torch::kFloat64),
                                    o.noise_clip);
    y = rl::TdTarget(r, o.gamma, MinQ(q_target, x1, a1));
    if (o.clip_targets) y = y.clamp(q_min, 0.0);
  }
  torch::Tensor loss = torch::zeros({}, torch::kFloat64);
  for (const auto& net : q) loss = loss + (Qnet(net, x, a) - y).pow(2).mean();
  critic_opt->zero_grad();
  loss.backward();
  critic_opt->step();
  out.critic = loss.item<double>();
  if (!td3 || step % o.policy_delay == 0) {
    SetRequiresGrad(q, false);
    const auto pi = Act(*actor, x);
    const auto q_pi = Qnet(q[0], x, pi);
    torch::Tensor actor_l;
    if (td3) {
      const auto lambda = o.td3_alpha / q_pi.abs().mean().detach().clamp_min(1e-12);
      actor_l = -lambda * q_pi.mean() + (pi - a).pow(2).mean();
    } else {
      actor_l = -q_pi.mean();
    }
    actor_opt->zero_grad();
    actor_l.backward();
    actor_opt->step();
    SetRequiresGrad(q, true);
    for (size_t i = 0; i < q.size(); ++i) SoftUpdate(q_target[i], q[i], o.tau);
    SoftUpdate(actor_target->net, actor->net, o.tau);
    out.mean_q = q_pi.mean().item<double>();
    out.actor = actor_l.item<double>();
  } else {
    torch::NoGradGuard ng;
    out.mean_q = Qnet(q[0], x, Act(*actor, x)).mean().item<double>();
  }
  return out;
}

void RlTrainer::Train(int steps, const RlProgressCallback& progress) {
  CWP_THROW_IF(steps < 0, "rl: steps must be >= 0, got ", steps);
  Impl& s = *impl_;
  const int every = std::max(1, steps / s.o.history_points);
  double loss_sum = 0.0, q_sum = 0.0, a_sum = 0.0;
  int count = 0;
  for (int k = 1; k <= steps; ++k) {
    double cl = 0, qv = 0, al = 0;
    s.Step(cl, qv, al);
    CWP_THROW_IF(!std::isfinite(cl) || !std::isfinite(qv) || !std::isfinite(al), "rl ",
                 ToString(s.o.algorithm), ": training diverged at step ", s.step, " (critic loss ",
                 cl, ", mean Q ", qv, "); lower the learning rates or gamma");
    loss_sum += cl;
    q_sum += qv;
    a_sum += al;
    ++count;
    if (k % every == 0 || k == steps) {
      RlProgress p;
      p.step = s.step;
      p.critic_loss = loss_sum / count;
      p.mean_q = q_sum / count;
      p.actor_loss = a_sum / count;
      p.seconds = std::chrono::duration<double>(Clock::now() - s.t0).count();
      s.history.push_back(p);
      if (progress) progress(p, steps);
      loss_sum = q_sum = a_sum = 0.0;
      count = 0;
    }
  }
}

Policy RlTrainer::actor() const {
  Policy p;
  p.impl_ = impl_->actor->Clone();
  p.impl_->net->eval();
  return p;
}

bool RlTrainer::has_critic() const { return !impl_->q.empty(); }

Eigen::VectorXd RlTrainer::Q(const Eigen::MatrixXd& x, const Eigen::MatrixXd& u) const {
  CWP_THROW_IF(!has_critic(), "rl bc: behaviour cloning has no critic");
  CWP_THROW_IF(x.cols() != impl_->n || u.cols() != impl_->m || x.rows() != u.rows(),
               "rl: Q needs x (N x ", impl_->n, ") and u (N x ", impl_->m, ")");
  torch::NoGradGuard ng;
  const auto a = EigenToTensor(u) / impl_->actor->u_max_t;
  return TensorToEigen(impl_->MinQ(impl_->q, EigenToTensor(x), a));
}

const std::vector<RlProgress>& RlTrainer::history() const { return impl_->history; }
int RlTrainer::num_transitions() const { return static_cast<int>(impl_->X.size(0)); }
double RlTrainer::state_scale2() const { return impl_->X2; }
double RlTrainer::action_scale2() const { return impl_->U2; }
double RlTrainer::mean_reward() const { return impl_->R.mean().item<double>(); }
double RlTrainer::seconds() const {
  return std::chrono::duration<double>(Clock::now() - impl_->t0).count();
}
const RlOptions& RlTrainer::options() const { return impl_->o; }

void RlTrainer::Save(const fs::path& dir) const {
  actor().Save(dir);
  if (impl_->q.empty()) return;
  // The critics, then critics.json with their SHA-256, committed as one set.
  FileSet set;
  nlohmann::json sha = nlohmann::json::object();
  for (size_t i = 0; i < impl_->q.size(); ++i) {
    const std::string name =
        i == 0 ? std::string("critic.pt") : "critic" + std::to_string(i + 1) + ".pt";
    sha[name] = SaveModule(impl_->q[i], dir / name, set);
  }
  nlohmann::json manifest = {{"format", "cwp-critics"}, {"schema_version", 1}, {"sha256", sha}};
  SealJson(manifest);
  set.Add(dir / "critics.json", manifest.dump(2) + "\n");
  set.Commit();
}

}  // namespace cwp
