#include "cwp/systems/system.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "cwp/core/error.h"
#include "cwp/core/hash.h"

namespace cwp {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
/// Random starts closer to the origin than this are rejected (all systems).
constexpr double kMinStartNorm = 0.05;
/// EvaluateTrajectory fits the decay rate up to |x| <= kDecayFloor |x0|.
constexpr double kDecayFloor = 1e-3;

/// Componentwise clamp of u (m) to [-bound, bound].
Eigen::VectorXd Saturate(const Eigen::VectorXd& u, const Eigen::VectorXd& bound) {
  return u.cwiseMax(-bound).cwiseMin(bound);
}

/// One RK4 step of length h [s] of xdot = f(x, u) with u held constant.
Eigen::VectorXd Rk4Step(const System& system, const Eigen::VectorXd& x, const Eigen::VectorXd& u,
                        double h) {
  const Eigen::VectorXd k1 = system.Dynamics(x, u);
  const Eigen::VectorXd k2 = system.Dynamics(x + 0.5 * h * k1, u);
  const Eigen::VectorXd k3 = system.Dynamics(x + 0.5 * h * k2, u);
  const Eigen::VectorXd k4 = system.Dynamics(x + h * k3, u);
  return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
}

/// Equally spaced grid in the box prod_j [-half_j, half_j]: k points per axis with
/// k = max(2, round(count^(1/d))), the origin removed (when k is odd).
std::vector<Eigen::VectorXd> GridInBox(const Eigen::VectorXd& half, int count) {
  CWP_THROW_IF(count < 1, "GridStarts: count must be >= 1, got ", count);
  const int d = static_cast<int>(half.size());
  const int k = std::max(2, static_cast<int>(std::lround(std::pow(count, 1.0 / d))));
  int total = 1;
  for (int j = 0; j < d; ++j) total *= k;
  std::vector<Eigen::VectorXd> starts;
  for (int index = 0; index < total; ++index) {
    Eigen::VectorXd x(d);
    int rest = index;
    for (int j = 0; j < d; ++j) {
      const int i = rest % k;
      rest /= k;
      x(j) = half(j) * (-1.0 + 2.0 * i / (k - 1));
    }
    if (x.norm() > 1e-12) starts.push_back(x);
  }
  return starts;
}

/// `count` uniform points in the box, rejecting |x| < kMinStartNorm.
std::vector<Eigen::VectorXd> RandomInBox(const Eigen::VectorXd& half, int count,
                                         std::uint64_t seed) {
  CWP_THROW_IF(count < 0, "RandomStarts: count must be >= 0, got ", count);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::vector<Eigen::VectorXd> starts;
  while (static_cast<int>(starts.size()) < count) {
    Eigen::VectorXd x(half.size());
    for (int j = 0; j < x.size(); ++j) x(j) = half(j) * unit(rng);
    if (x.norm() >= kMinStartNorm) starts.push_back(x);
  }
  return starts;
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const size_t h = v.size() / 2;
  return v.size() % 2 == 1 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

}  // namespace

// ---------------------------------------------------------------------------
// Registry.

std::vector<std::string> SystemNames() { return {"linear", "pendulum", "multicopter"}; }

std::unique_ptr<System> MakeSystem(const std::string& name) {
  if (name == "linear") return std::make_unique<LinearSystem>();
  if (name == "pendulum") return std::make_unique<PendulumSystem>();
  if (name == "multicopter") return std::make_unique<MulticopterPositionSystem>();
  std::string valid;
  for (const std::string& n : SystemNames()) valid += (valid.empty() ? "" : ", ") + n;
  throw Error("unknown system '" + name + "'; valid names: " + valid);
}

// ---------------------------------------------------------------------------
// Simulation.

ExplorationKind ParseExplorationKind(const std::string& name) {
  if (name == "proportional") return ExplorationKind::kProportional;
  if (name == "white") return ExplorationKind::kWhite;
  if (name == "held") return ExplorationKind::kHeld;
  if (name == "ou") return ExplorationKind::kOrnsteinUhlenbeck;
  throw Error("exploration must be one of proportional, white, held, ou; got '" + name + "'");
}

const char* ExplorationKindName(ExplorationKind kind) {
  switch (kind) {
    case ExplorationKind::kWhite:
      return "white";
    case ExplorationKind::kHeld:
      return "held";
    case ExplorationKind::kOrnsteinUhlenbeck:
      return "ou";
    case ExplorationKind::kProportional:
      break;
  }
  return "proportional";
}

void RolloutOptions::Validate() const {
  CWP_THROW_IF(!(sample_period > 0.0) || !std::isfinite(sample_period),
               "RolloutOptions.sample_period must be finite and > 0, got ", sample_period);
  CWP_THROW_IF(substeps < 1, "RolloutOptions.substeps must be >= 1, got ", substeps);
  CWP_THROW_IF(!(horizon > sample_period) || !std::isfinite(horizon),
               "RolloutOptions.horizon must be finite and > sample_period (", sample_period,
               "), got ", horizon);
  CWP_THROW_IF(!(exploration_noise >= 0.0) || !std::isfinite(exploration_noise),
               "RolloutOptions.exploration_noise must be finite and >= 0, got ", exploration_noise);
  CWP_THROW_IF(!(divergence_norm > 0.0), "RolloutOptions.divergence_norm must be > 0, got ",
               divergence_norm);
  CWP_THROW_IF(!(exploration_hold_s > 0.0) || !std::isfinite(exploration_hold_s),
               "RolloutOptions.exploration_hold_s must be finite and > 0, got ",
               exploration_hold_s);
  CWP_THROW_IF(!(exploration_tau_s > 0.0) || !std::isfinite(exploration_tau_s),
               "RolloutOptions.exploration_tau_s must be finite and > 0, got ", exploration_tau_s);
}

// Long: the integration loop with the exploration laws of RolloutOptions, drawn
// in the one seeded order every log depends on.
Trajectory Rollout(const System& system, const Controller& controller, const Eigen::VectorXd& x0,
                   const RolloutOptions& options, std::mt19937_64* rng) {
  options.Validate();
  const int n = system.state_dim();
  const int m = system.action_dim();
  CWP_THROW_IF(x0.size() != n, "Rollout: start state has dimension ", x0.size(), ", system '",
               system.name(), "' has n = ", n);
  CWP_THROW_IF(!x0.allFinite(), "Rollout: start state is not finite");
  CWP_THROW_IF(options.exploration_noise > 0.0 && rng == nullptr,
               "Rollout: exploration_noise = ", options.exploration_noise,
               " needs a random generator, got null");
  const Eigen::VectorXd bound = system.action_bound();
  // Noise scale per action: the bound, or 1 where the bound is infinite.
  const Eigen::VectorXd noise_scale =
      bound.unaryExpr([](double b) { return std::isfinite(b) ? b : 1.0; });
  std::normal_distribution<double> normal(0.0, 1.0);

  const int max_samples =
      static_cast<int>(std::floor(options.horizon / options.sample_period + 1e-9)) + 1;
  const double h = options.sample_period / options.substeps;
  std::vector<double> ts;
  std::vector<Eigen::VectorXd> xs, us, xdots;
  Eigen::VectorXd x = x0;
  // Exploration state: the current xi and, for held noise, when it was drawn.
  Eigen::VectorXd xi = Eigen::VectorXd::Zero(m);
  double held_since = -std::numeric_limits<double>::infinity();
  const double ou_decay = std::exp(-options.sample_period / options.exploration_tau_s);
  for (int i = 0; i < max_samples; ++i) {
    Eigen::VectorXd u = controller(x);
    CWP_THROW_IF(u.size() != m, "Rollout: controller returned ", u.size(), " actions, system '",
                 system.name(), "' has m = ", m);
    if (options.exploration_noise > 0.0) {
      const double t = i * options.sample_period;
      switch (options.exploration) {
        case ExplorationKind::kProportional:
        case ExplorationKind::kWhite:
          for (int j = 0; j < m; ++j) xi(j) = normal(*rng);
          break;
        case ExplorationKind::kHeld:
          if (t - held_since >= options.exploration_hold_s - 1e-9) {
            for (int j = 0; j < m; ++j) xi(j) = normal(*rng);
            held_since = t;
          }
          break;
        case ExplorationKind::kOrnsteinUhlenbeck:
          for (int j = 0; j < m; ++j)
            xi(j) = i == 0 ? normal(*rng)
                           : ou_decay * xi(j) + std::sqrt(1.0 - ou_decay * ou_decay) * normal(*rng);
          break;
      }
      const double level = options.exploration == ExplorationKind::kProportional ? x.norm() : 1.0;
      u += options.exploration_noise * level * xi.cwiseProduct(noise_scale);
    }
    u = Saturate(u, bound);
    ts.push_back(i * options.sample_period);
    xs.push_back(x);
    us.push_back(u);
    if (options.record_xdot) xdots.push_back(system.Dynamics(x, u));
    if (i + 1 == max_samples) break;
    // Stop after a diverged sample, once the trajectory has two samples.
    if (x.norm() > options.divergence_norm && i >= 1) break;
    Eigen::VectorXd next = x;
    for (int s = 0; s < options.substeps; ++s) next = Rk4Step(system, next, u, h);
    if (!next.allFinite()) break;
    x = std::move(next);
  }
  const int count = static_cast<int>(ts.size());
  CWP_THROW_IF(count < 2, "Rollout: the state of system '", system.name(),
               "' became non-finite after the first sample period");
  Trajectory trajectory;
  trajectory.t.resize(count);
  trajectory.x.resize(count, n);
  trajectory.u.resize(count, m);
  if (options.record_xdot) trajectory.xdot.resize(count, n);
  for (int i = 0; i < count; ++i) {
    trajectory.t(i) = ts[i];
    trajectory.x.row(i) = xs[i].transpose();
    trajectory.u.row(i) = us[i].transpose();
    if (options.record_xdot) trajectory.xdot.row(i) = xdots[i].transpose();
  }
  return trajectory;
}

Dataset RolloutMany(const System& system, const Controller& controller,
                    const std::vector<Eigen::VectorXd>& starts, const RolloutOptions& options,
                    std::uint64_t seed, const std::string& prefix) {
  Dataset data;
  data.n = system.state_dim();
  data.m = system.action_dim();
  data.has_xdot = options.record_xdot;
  data.trajectories.reserve(starts.size());
  for (size_t index = 0; index < starts.size(); ++index) {
    std::mt19937_64 rng(SplitMix64(seed ^ SplitMix64(static_cast<std::uint64_t>(index))));
    Trajectory trajectory = Rollout(system, controller, starts[index], options, &rng);
    trajectory.label = prefix + std::to_string(index);
    data.trajectories.push_back(std::move(trajectory));
  }
  return data;
}

// ---------------------------------------------------------------------------
// Metrics.

ClosedLoopMetrics EvaluateTrajectory(const Trajectory& trajectory, double settle_fraction) {
  const int count = trajectory.size();
  CWP_THROW_IF(count < 2, "EvaluateTrajectory: trajectory '", trajectory.label, "' has ", count,
               " samples, needs >= 2");
  CWP_THROW_IF(!(settle_fraction > 0.0 && settle_fraction < 1.0),
               "EvaluateTrajectory: settle_fraction must be in (0, 1), got ", settle_fraction);
  Eigen::VectorXd r(count);
  for (int i = 0; i < count; ++i) r(i) = trajectory.x.row(i).norm();
  const Eigen::VectorXd& t = trajectory.t;
  ClosedLoopMetrics metrics;
  metrics.final_norm = r(count - 1);
  const double r0 = r(0);
  if (r0 == 0.0) {  // Started at the equilibrium.
    metrics.converged = metrics.final_norm == 0.0;
    metrics.settling_time = metrics.converged ? 0.0 : kInf;
    metrics.max_norm_ratio = metrics.converged ? 1.0 : kInf;
    return metrics;
  }
  metrics.max_norm_ratio = r.maxCoeff() / r0;

  // Settling: k = first index of the final run of samples with r <= threshold.
  const double threshold = settle_fraction * r0;
  int k = count;
  while (k > 0 && r(k - 1) <= threshold) --k;
  if (k == count) {
    metrics.settling_time = kInf;
  } else if (k == 0) {
    metrics.settling_time = t(0);
  } else if (r(k) > 0.0) {  // Log-linear interpolation of the crossing in [t(k-1), t(k)].
    const double a = std::log(r(k - 1)), b = std::log(r(k));
    metrics.settling_time = t(k - 1) + (t(k) - t(k - 1)) * (a - std::log(threshold)) / (a - b);
  } else {
    metrics.settling_time = t(k);
  }
  metrics.converged = std::isfinite(metrics.settling_time);

  // Decay rate: least squares of log r vs t over samples 0..c, c = first index
  // with r <= kDecayFloor r0 (or the last sample); samples with r = 0 are skipped.
  int c = 0;
  while (c < count - 1 && r(c) > kDecayFloor * r0) ++c;
  double sw = 0, st = 0, sy = 0, stt = 0, sty = 0;
  for (int i = 0; i <= c; ++i) {
    if (r(i) <= 0.0) continue;
    const double y = std::log(r(i));
    sw += 1;
    st += t(i);
    sy += y;
    stt += t(i) * t(i);
    sty += t(i) * y;
  }
  const double denominator = sw * stt - st * st;
  metrics.decay_rate = (sw >= 2 && denominator > 0) ? -(sw * sty - st * sy) / denominator : kInf;
  return metrics;
}

ClosedLoopSummary Summarize(const std::vector<ClosedLoopMetrics>& metrics) {
  ClosedLoopSummary summary;
  summary.count = static_cast<int>(metrics.size());
  std::vector<double> settling, decay, final_norm;
  for (const ClosedLoopMetrics& m : metrics) {
    if (m.converged) settling.push_back(m.settling_time);
    decay.push_back(m.decay_rate);
    final_norm.push_back(m.final_norm);
    summary.max_overshoot = std::max(summary.max_overshoot, m.max_norm_ratio);
  }
  if (metrics.empty()) {
    summary.median_settling_time = kInf;
    return summary;
  }
  summary.converged_fraction = static_cast<double>(settling.size()) / metrics.size();
  summary.median_settling_time = settling.empty() ? kInf : Median(settling);
  summary.median_decay_rate = Median(decay);
  summary.median_final_norm = Median(final_norm);
  return summary;
}

// ---------------------------------------------------------------------------
// LinearSystem.

LinearSystem::LinearSystem() : A_(3, 3), B_(3, 1), K_(1, 3) {
  // A: eigenvalues 1, -0.5, 0.5 (open-loop unstable); (A, B) is a controllable chain.
  A_ << 1.0, 2.0, 0.0,  //
      0.0, -0.5, 2.0,   //
      0.0, 0.0, 0.5;
  B_ << 0.0, 0.0, 1.0;
  // K places the eigenvalues of A + BK at -1, -2, -3 (Ackermann's formula).
  K_ << -6.0, -7.375, -7.0;
}

Eigen::VectorXd LinearSystem::Dynamics(const Eigen::VectorXd& x, const Eigen::VectorXd& u) const {
  return A_ * x + B_ * u;
}

Eigen::VectorXd LinearSystem::NominalControl(const Eigen::VectorXd& x) const { return K_ * x; }

Eigen::VectorXd LinearSystem::action_bound() const { return Eigen::VectorXd::Constant(1, 100.0); }

std::vector<Eigen::VectorXd> LinearSystem::GridStarts(int count) const {
  return GridInBox(Eigen::VectorXd::Ones(3), count);
}

std::vector<Eigen::VectorXd> LinearSystem::RandomStarts(int count, std::uint64_t seed) const {
  return RandomInBox(Eigen::VectorXd::Ones(3), count, seed);
}

// ---------------------------------------------------------------------------
// PendulumSystem.

Eigen::VectorXd PendulumSystem::Dynamics(const Eigen::VectorXd& x, const Eigen::VectorXd& u) const {
  const double inertia = mass_kg * length_m * length_m;
  Eigen::VectorXd xdot(2);
  xdot(0) = x(1);
  xdot(1) = (mass_kg * gravity * length_m * std::sin(x(0)) - damping * x(1) + u(0)) / inertia;
  return xdot;
}

Eigen::VectorXd PendulumSystem::NominalControl(const Eigen::VectorXd& x) const {
  return Eigen::VectorXd::Constant(1, -kp * x(0) - kd * x(1));
}

Eigen::VectorXd PendulumSystem::action_bound() const {
  return Eigen::VectorXd::Constant(1, torque_limit);
}

std::vector<Eigen::VectorXd> PendulumSystem::GridStarts(int count) const {
  return GridInBox(Eigen::Vector2d(0.5, 1.0), count);
}

std::vector<Eigen::VectorXd> PendulumSystem::RandomStarts(int count, std::uint64_t seed) const {
  return RandomInBox(Eigen::Vector2d(0.5, 1.0), count, seed);
}

// ---------------------------------------------------------------------------
// MulticopterPositionSystem.

Eigen::VectorXd MulticopterPositionSystem::Dynamics(const Eigen::VectorXd& /*x*/,
                                                    const Eigen::VectorXd& u) const {
  return u;
}

Eigen::VectorXd MulticopterPositionSystem::NominalControl(const Eigen::VectorXd& x) const {
  return Saturate(-gain * x, action_bound());
}

Eigen::VectorXd MulticopterPositionSystem::action_bound() const {
  return Eigen::VectorXd::Constant(3, v_max);
}

std::vector<Eigen::VectorXd> MulticopterPositionSystem::GridStarts(int count) const {
  return GridInBox(box_half_extent_m, count);
}

std::vector<Eigen::VectorXd> MulticopterPositionSystem::RandomStarts(int count,
                                                                     std::uint64_t seed) const {
  return RandomInBox(box_half_extent_m, count, seed);
}

}  // namespace cwp
