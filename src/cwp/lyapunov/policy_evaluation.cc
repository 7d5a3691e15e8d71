// Joint policy evaluation: least-squares D-function as a linear map of P, then
// the decrease rows of the evaluated policy in the shared row program.
#include "cwp/lyapunov/policy_evaluation.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>

#include "cwp/core/error.h"
#include "cwp/lyapunov/lyapunov_json.h"
#include "cwp/lyapunov/row_program.h"

namespace cwp {
namespace {

using Clock = std::chrono::steady_clock;
using internal::SvecBilinear;
using internal::SvecSize;

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

Eigen::VectorXd Svec(const Eigen::MatrixXd& P) {
  const int n = static_cast<int>(P.rows());
  Eigen::VectorXd p(SvecSize(n));
  int k = 0;
  for (int i = 0; i < n; ++i)
    for (int j = i; j < n; ++j, ++k) p(k) = P(i, j);
  return p;
}

double MinEigenvalue(const Eigen::MatrixXd& P) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (P + P.transpose()),
                                                     Eigen::EigenvaluesOnly);
  return eig.eigenvalues().minCoeff();
}

}  // namespace

const char* DecreaseFormName(DecreaseForm form) {
  return form == DecreaseForm::kRate ? "rate" : "norm";
}

DecreaseForm ParseDecreaseForm(const std::string& name) {
  if (name == "norm") return DecreaseForm::kNorm;
  if (name == "rate") return DecreaseForm::kRate;
  throw Error("decrease form must be 'norm' (D <= -eta |x|^2) or 'rate' (D <= -eta V), got '" +
              name + "'");
}

void PolicyEvaluationOptions::Validate() const {
  PolicyEvaluationOptionsTable().Check(*this);  // the Lyapunov options' too
  CWP_THROW_IF(holdout_every == 1,
               "policy evaluation holdout_every must be 0 (none) or >= 2, got 1 (every "
               "trajectory held out)");
}

Eigen::VectorXd QuadraticDFunction::Evaluate(const Eigen::MatrixXd& x,
                                             const Eigen::MatrixXd& u) const {
  CWP_THROW_IF(x.cols() != Q.rows() || u.cols() != R.cols() || x.rows() != u.rows(),
               "D-function: expected x (N x ", Q.rows(), ") and u (N x ", R.cols(), "), got x ",
               x.rows(), "x", x.cols(), " and u ", u.rows(), "x", u.cols());
  return ((x * Q).array() * x.array()).rowwise().sum().matrix() +
         2.0 * ((x * R).array() * u.array()).rowwise().sum().matrix();
}

Eigen::MatrixXd QuadraticDFunction::GradientU(const Eigen::MatrixXd& x) const {
  return 2.0 * x * R;
}

std::string PolicyEvaluation::BriefReport() const {
  char buf[640];
  std::snprintf(
      buf, sizeof(buf),
      "policy evaluation (%s form): %s eta=%.4g/s (eta_norm=%.4g, eta_rate=%.4g) k1=%.3g "
      "T2%%<=%.3gs satisfied=%.4f violations=%d | D fit b=%.3g rms=%.3g (Vdot rms %.3g) held-out "
      "rms=%.3g "
      "| pairs=%d states=%d excluded=%d ridge=%.1e excitation=%.3f status=%s solves=%d %.2fs",
      DecreaseFormName(form), certified ? "certified" : "NOT certified", eta, eta_norm, eta_rate,
      k1, settling_bound_s, satisfied_fraction, num_violations, b, b_rms, vdot_rms, b_rms_heldout,
      num_pairs, num_states, num_excluded, ridge, action_excitation, solver_status.c_str(), solves,
      seconds);
  std::string out = buf;
  if (action_excitation < 0.01)
    out +=
        " (the actions are almost a function of the state: the data do not tell how D depends on "
        "u; "
        "log with exploration)";
  return out;
}

PolicyEvaluator::PairSet PolicyEvaluator::CollectPairs(const Dataset& data, bool heldout) const {
  PairSet p;
  int count = 0;
  for (const auto& tr : data.trajectories) count += tr.size() - 1;
  p.mid.resize(count, n_);
  p.d.resize(count, n_);
  p.x.resize(count, n_);
  p.u.resize(count, m_);
  p.dt.resize(count);
  int r = 0;
  for (int k = 0; k < static_cast<int>(data.trajectories.size()); ++k) {
    const bool is_heldout = holdout_every_ > 0 && k % holdout_every_ == holdout_every_ - 1;
    if (is_heldout != heldout) continue;
    const Trajectory& tr = data.trajectories[k];
    // A trajectory that ends farther from 0 than it started did not come back:
    // its tail after the last sample within its start radius is where the
    // logged loop was lost (the pendulum falling over), which no policy may be
    // able to recover and no quadratic D describes. Left out, and counted, when
    // most trajectories of the log do come back (otherwise the log is of an
    // unstable loop, and all of it is evidence of that).
    int end = tr.size();
    const double r0 = tr.x.row(0).norm();
    if (cut_lost_tails_ && tr.x.row(tr.size() - 1).norm() > r0) {
      end = 1;
      for (int i = 0; i < tr.size(); ++i)
        if (tr.x.row(i).norm() <= r0) end = i + 1;
    }
    for (int i = 0; i + 1 < end; ++i) {
      const Eigen::VectorXd x0 = tr.x.row(i).transpose(), x1 = tr.x.row(i + 1).transpose();
      const Eigen::VectorXd mid = 0.5 * (x0 + x1);
      if (!(x0.norm() > floor_) || !(mid.norm() > floor_)) continue;
      p.mid.row(r) = mid.transpose();
      p.d.row(r) = (x1 - x0).transpose();
      p.x.row(r) = x0.transpose();
      p.u.row(r) = tr.u.row(i);
      p.dt(r) = tr.t(i + 1) - tr.t(i);
      p.traj.push_back(k);
      p.sample.push_back(i);
      ++r;
    }
  }
  p.mid.conservativeResize(r, n_);
  p.d.conservativeResize(r, n_);
  p.x.conservativeResize(r, n_);
  p.u.conservativeResize(r, m_);
  p.dt.conservativeResize(r);
  return p;
}

Eigen::MatrixXd PolicyEvaluator::Features(const Eigen::MatrixXd& x,
                                          const Eigen::MatrixXd& u) const {
  const int N = static_cast<int>(x.rows()), np = SvecSize(n_);
  Eigen::MatrixXd phi(N, np + n_ * m_);
  for (int r = 0; r < N; ++r) {
    const Eigen::VectorXd xs = x.row(r).transpose() / x_scale_;
    const Eigen::VectorXd us = u.row(r).transpose().cwiseQuotient(u_scale_);
    phi.row(r).head(np) = SvecBilinear(xs, xs).transpose();
    for (int i = 0; i < n_; ++i)
      for (int j = 0; j < m_; ++j) phi(r, np + i * m_ + j) = 2.0 * xs(i) * us(j);
  }
  return phi;
}

Eigen::MatrixXd PolicyEvaluator::VdotFeatures(const PairSet& p) const {
  const int N = static_cast<int>(p.mid.rows());
  Eigen::MatrixXd psi(N, SvecSize(n_));
  for (int r = 0; r < N; ++r) {
    const Eigen::VectorXd ms = p.mid.row(r).transpose() / x_scale_;
    const Eigen::VectorXd ds = p.d.row(r).transpose() / x_scale_;
    psi.row(r) = (2.0 / p.dt(r)) * SvecBilinear(ms, ds).transpose();
  }
  return psi;
}

// Long: the evaluator's fixed part, built once for the data in dependency order
// (pairs above the noise floor, the held-out split, scales, the weighted least
// squares of D with its ridge cross-validated over trajectories, the action
// excitation); each step reads the members the previous ones set.
PolicyEvaluator::PolicyEvaluator(const Dataset& data, const PolicyEvaluationOptions& options)
    : o_(options) {
  options.Validate();
  data.Validate("policy-evaluation data");
  CWP_THROW_IF(data.m < 1,
               "policy evaluation needs actions (columns u1..um): D(x, u) depends on them");
  n_ = data.n;
  m_ = data.m;
  const int num_traj = static_cast<int>(data.trajectories.size());
  holdout_every_ =
      options.holdout_every > 0 && num_traj >= options.holdout_every ? options.holdout_every : 0;
  floor_ = StateNormFloor(data, options.lyapunov);
  int returning = 0;
  for (const auto& tr : data.trajectories)
    returning += tr.x.row(tr.size() - 1).norm() <= tr.x.row(0).norm();
  cut_lost_tails_ = 2 * returning >= num_traj;
  fit_ = CollectPairs(data, false);
  if (holdout_every_ > 0) held_ = CollectPairs(data, true);
  num_excluded_ = data.num_pairs() - static_cast<int>(fit_.mid.rows() + held_.mid.rows());
  const int N = static_cast<int>(fit_.mid.rows());
  CWP_THROW_IF(N < 2,
               "policy evaluation: fewer than 2 sample pairs with |x| above the noise floor ",
               floor_, " (", num_excluded_, " of ", data.num_pairs(), " excluded)");

  x_scale_ = std::sqrt(fit_.mid.rowwise().squaredNorm().mean());
  CWP_THROW_IF(!(x_scale_ > 0.0), "policy evaluation: every state is zero");
  u_scale_ = (fit_.u.array().square().colwise().mean()).sqrt().transpose();
  const double u_floor = std::max(1e-12, 1e-9 * u_scale_.maxCoeff());
  u_scale_ = u_scale_.cwiseMax(u_floor);
  std::vector<double> rates(N);
  for (int r = 0; r < N; ++r) rates[r] = fit_.d.row(r).norm() / (fit_.dt(r) * fit_.x.row(r).norm());
  rho_ = Median(rates);
  if (!(rho_ > 0.0)) rho_ = std::accumulate(rates.begin(), rates.end(), 0.0) / N;
  CWP_THROW_IF(!(rho_ > 0.0) || !std::isfinite(rho_),
               "policy evaluation: the data do not move (rate scale rho=", rho_,
               "), nothing to evaluate");

  // Weighted least squares: rows divided by |m_i| (Vdot_i's noise grows as |m_i|).
  Eigen::MatrixXd phi = Features(fit_.mid, fit_.u);
  Eigen::MatrixXd psi = VdotFeatures(fit_);
  const Eigen::VectorXd w = (fit_.mid.rowwise().norm() / x_scale_).cwiseInverse();
  phi = w.asDiagonal() * phi;
  psi = w.asDiagonal() * psi;
  const int L = static_cast<int>(phi.cols());
  Eigen::MatrixXd G = Eigen::MatrixXd::Zero(L, L);
  G.selfadjointView<Eigen::Lower>().rankUpdate(phi.transpose());
  G = G.selfadjointView<Eigen::Lower>();
  const double mu = std::max(G.diagonal().mean(), 1e-300);

  // Ridge weight: cross-validated over trajectories for the target Vdot at P = I.
  std::vector<int> fold(N);
  {
    std::vector<int> traj_ordinal(num_traj, -1);
    int next = 0;
    for (int r = 0; r < N; ++r) {
      if (traj_ordinal[fit_.traj[r]] < 0) traj_ordinal[fit_.traj[r]] = next++;
      fold[r] = traj_ordinal[fit_.traj[r]] % options.cv_folds;
    }
    const int folds = std::min(options.cv_folds, next);
    if (options.ridge >= 0.0) {
      ridge_ = options.ridge;
    } else if (folds < 2) {
      ridge_ = 1e-8;
    } else {
      const Eigen::VectorXd y = psi * Svec(Eigen::MatrixXd::Identity(n_, n_));
      const Eigen::VectorXd g = phi.transpose() * y;
      std::vector<Eigen::MatrixXd> Gf(folds, Eigen::MatrixXd::Zero(L, L));
      std::vector<Eigen::VectorXd> gf(folds, Eigen::VectorXd::Zero(L));
      std::vector<std::vector<int>> rows_of(folds);
      for (int r = 0; r < N; ++r) rows_of[fold[r] % folds].push_back(r);
      std::vector<Eigen::MatrixXd> phi_f(folds);
      std::vector<Eigen::VectorXd> y_f(folds);
      for (int f = 0; f < folds; ++f) {
        phi_f[f].resize(rows_of[f].size(), L);
        y_f[f].resize(rows_of[f].size());
        for (size_t k = 0; k < rows_of[f].size(); ++k) {
          phi_f[f].row(k) = phi.row(rows_of[f][k]);
          y_f[f](k) = y(rows_of[f][k]);
        }
        Gf[f].selfadjointView<Eigen::Lower>().rankUpdate(phi_f[f].transpose());
        Gf[f] = Gf[f].selfadjointView<Eigen::Lower>();
        gf[f] = phi_f[f].transpose() * y_f[f];
      }
      double best = std::numeric_limits<double>::infinity();
      for (const double lambda : {1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2, 1.0}) {
        double err = 0.0;
        for (int f = 0; f < folds; ++f) {
          Eigen::MatrixXd A = G - Gf[f];
          A.diagonal().array() += lambda * mu;
          const Eigen::VectorXd theta = A.ldlt().solve(g - gf[f]);
          err += (phi_f[f] * theta - y_f[f]).squaredNorm();
        }
        if (err < best * (1.0 - 1e-9)) {
          best = err;
          ridge_ = lambda;
        }
      }
      cv_rms_ = std::sqrt(best / N);
    }
  }
  Eigen::MatrixXd A = G;
  A.diagonal().array() += ridge_ * mu;
  T_ = A.ldlt().solve(phi.transpose() * psi);

  // How much of the actions a linear function of the state explains.
  {
    const Eigen::MatrixXd xs = fit_.mid / x_scale_;
    const Eigen::MatrixXd us = fit_.u * u_scale_.cwiseInverse().asDiagonal();
    const Eigen::MatrixXd K = xs.colPivHouseholderQr().solve(us);
    const double total = us.squaredNorm();
    excitation_ = total > 0.0 ? std::sqrt((us - xs * K).squaredNorm() / total) : 0.0;
  }
  mid_ = fit_.mid;
  act_ = fit_.u;
  pair_x_ = fit_.x;
  states_x_ = fit_.x;
  heldout_x_ = held_.x;
  state_traj_ = fit_.traj;
  state_sample_ = fit_.sample;
  state_t_.resize(N);
  for (int r = 0; r < N; ++r) state_t_[r] = data.trajectories[fit_.traj[r]].t(fit_.sample[r]);
}

Eigen::VectorXd PolicyEvaluator::MeasuredVdot(const Eigen::MatrixXd& P) const {
  const int N = static_cast<int>(fit_.mid.rows());
  Eigen::VectorXd v(N);
  for (int r = 0; r < N; ++r)
    v(r) = 2.0 * fit_.mid.row(r).dot(P * fit_.d.row(r).transpose()) / fit_.dt(r);
  return v;
}

QuadraticDFunction PolicyEvaluator::DFor(const Eigen::MatrixXd& P) const {
  const int np = SvecSize(n_);
  const Eigen::VectorXd theta = T_ * Svec(P);
  QuadraticDFunction d;
  // theta is in scaled coordinates xs = x / s, us = u ./ s_u, for D / s^2:
  // D / s^2 = xs'Q xs + 2 xs'(R diag(s_u) / s) us, so R = Rs diag(1 / s_u) s.
  d.Q = internal::Smat(n_, theta.head(np));
  d.R.resize(n_, m_);
  for (int i = 0; i < n_; ++i)
    for (int j = 0; j < m_; ++j) d.R(i, j) = theta(np + i * m_ + j) * x_scale_ / u_scale_(j);
  return d;
}

void PolicyEvaluator::Residuals(const PairSet& p, const Eigen::MatrixXd& P, double* max_rel,
                                double* rms_rel, double* vdot_rms) const {
  const int N = static_cast<int>(p.mid.rows());
  if (N == 0) {
    *max_rel = *rms_rel = -1.0;
    if (vdot_rms) *vdot_rms = -1.0;
    return;
  }
  const QuadraticDFunction d = DFor(P);
  const Eigen::VectorXd D = d.Evaluate(p.mid, p.u);
  double mx = 0.0, ss = 0.0, vs = 0.0;
  for (int r = 0; r < N; ++r) {
    const double n2 = p.mid.row(r).squaredNorm();
    const double vdot = 2.0 * p.mid.row(r).dot(P * p.d.row(r).transpose()) / p.dt(r);
    const double e = std::abs(D(r) - vdot) / n2;
    mx = std::max(mx, e);
    ss += e * e;
    vs += (vdot / n2) * (vdot / n2);
  }
  *max_rel = mx;
  *rms_rel = std::sqrt(ss / N);
  if (vdot_rms) *vdot_rms = std::sqrt(vs / N);
}

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The program's decrease rows at the policy's actions, on scaled states:
// a_j'p = -D_P(x_j, u_j) / |x_j|^2 / rho and g_j'p = V(x_j) / |x_j|^2.
struct DecreaseRows {
  Eigen::MatrixXd A, G;
  int n = 0;
  const PolicyEvaluationOptions* o = nullptr;
  double rho = 0.0;
};

// The rate form: the largest eta' with a_j'p - eta' g_j'p >= 0 feasible for some
// sigma I <= P <= I, sigma > sigma_tolerance, by bisection, each step one
// program with margin t. Feasibility needs no more accuracy than 1e-6 (the kept
// P's rates are recomputed exactly afterwards). The bracket's lower end is
// negative for a policy D says does not decrease V everywhere: P is then the V
// it grows slowest in. Of the feasible solutions with eta' > 0 the one kept is
// the one whose bound guarantees 2% soonest, ln(sqrt(k2/k1) / 0.02) / (eta / 2):
// the largest eta often comes with a nearly singular P.
internal::ProgramSolution BisectRate(const DecreaseRows& d, const Eigen::MatrixXd& As,
                                     const Eigen::MatrixXd& Gs, int* solves) {
  const PolicyEvaluationOptions& o = *d.o;
  LyapunovOptions bisect = o.lyapunov;
  bisect.sdpa_epsilon = std::max(bisect.sdpa_epsilon, 1e-6);
  auto feasible = [&](double eta_s, internal::ProgramSolution* s) {
    *s = internal::SolveProgram(internal::DenseRows(d.n, As - eta_s * Gs), bisect);
    ++*solves;
    return s->usable && s->eta_scaled > -o.lyapunov.generation_tolerance &&
           MinEigenvalue(s->P) > o.lyapunov.sigma_tolerance;
  };
  internal::ProgramSolution sol, trial, best;
  double best_time = kInf;
  auto consider = [&](double eta_s, const internal::ProgramSolution& cand) {
    sol = cand;  // the largest feasible eta' so far
    if (!(eta_s > 0.0)) return;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> e(0.5 * (cand.P + cand.P.transpose()),
                                                     Eigen::EigenvaluesOnly);
    const double k1 = e.eigenvalues().minCoeff(), k2 = e.eigenvalues().maxCoeff();
    if (!(k1 > 0.0)) return;
    const double time = std::log(std::sqrt(k2 / k1) / 0.02) / (0.5 * eta_s * d.rho);
    if (time < best_time) {
      best_time = time;
      best = cand;
    }
  };
  double lo = 0.0, hi = 0.0;
  if (feasible(0.0, &trial)) {
    sol = trial;
    hi = 1.0;
    while (hi < 1e6 && feasible(hi, &trial)) {
      lo = hi;
      consider(hi, trial);
      hi *= 4.0;
    }
  } else {
    sol = trial;
    lo = -1.0;
    while (lo > -1e6 && !feasible(lo, &trial)) {
      hi = lo;
      lo *= 4.0;
    }
    if (lo > -1e6) sol = trial;
  }
  for (int step = 0;
       step < o.bisection_steps && hi - lo > 1e-4 * std::max(std::abs(hi), std::abs(lo)); ++step) {
    const double mid = 0.5 * (lo + hi);
    if (feasible(mid, &trial)) {
      lo = mid;
      consider(mid, trial);
    } else {
      hi = mid;
    }
  }
  if (std::isfinite(best_time)) sol = best;
  return sol;
}

// Solves the program on the decrease rows `rows` (all states, or a sublevel set).
internal::ProgramSolution SolveRows(const DecreaseRows& d, const std::vector<int>& rows,
                                    int* solves) {
  const int np = static_cast<int>(d.A.cols());
  Eigen::MatrixXd As(rows.size(), np), Gs(rows.size(), np);
  for (size_t k = 0; k < rows.size(); ++k) {
    As.row(k) = d.A.row(rows[k]);
    Gs.row(k) = d.G.row(rows[k]);
  }
  if (d.o->form == DecreaseForm::kNorm) {
    ++*solves;
    return internal::SolveProgram(internal::DenseRows(d.n, As), d.o->lyapunov);
  }
  return BisectRate(d, As, Gs, solves);
}

// P symmetrised (zero when not finite) and scaled to a largest eigenvalue <= 1.
Eigen::MatrixXd NormalizeP(const Eigen::MatrixXd& Pin) {
  Eigen::MatrixXd Pn = 0.5 * (Pin + Pin.transpose());
  if (!Pn.allFinite()) Pn.setZero(Pin.rows(), Pin.cols());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> e(Pn, Eigen::EigenvaluesOnly);
  const double top = e.eigenvalues().maxCoeff();
  if (top > 1.0) Pn /= top;
  return Pn;
}

// The time the exponential bound of (P, eta) takes to guarantee 2%; infinite
// when eta or P's smallest eigenvalue is not above its tolerance.
double SettlingBound(const Eigen::MatrixXd& P, double eta, double rate_floor,
                     const PolicyEvaluationOptions& o) {
  const double k1 = MinEigenvalue(P);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> e(P, Eigen::EigenvaluesOnly);
  const double k2 = e.eigenvalues().maxCoeff();
  if (!(eta > rate_floor) || !(k1 > o.lyapunov.sigma_tolerance)) return kInf;
  const double lambda = o.form == DecreaseForm::kNorm ? eta / (2.0 * k2) : 0.5 * eta;
  return std::log(std::sqrt(k2 / k1) / 0.02) / lambda;
}

// The largest sublevel set {V_r < c} of the states on which D certifies the
// decrease (c: the smallest V_r of a failing state), for the V of all states
// and once more for the V refitted on that set; the larger set is kept in
// out.region_*.
void FindCertifiedRegion(const DecreaseRows& d, const PolicyEvaluator& ev, const Eigen::MatrixXd& U,
                         double rate_floor, PolicyEvaluation& out) {
  const Eigen::MatrixXd& x = ev.states();
  const int J = static_cast<int>(x.rows());
  out.region_settling_bound_s = kInf;
  Eigen::MatrixXd Pr = out.P;
  QuadraticDFunction dr = out.d;
  for (int round = 0; round < 2; ++round) {
    const Eigen::VectorXd Dr = dr.Evaluate(x, U);
    const Eigen::VectorXd Vr = EvaluateV(Pr, x);
    Eigen::VectorXd r(J);
    for (int j = 0; j < J; ++j) {
      const double den = d.o->form == DecreaseForm::kNorm ? x.row(j).squaredNorm() : Vr(j);
      r(j) = den > 0.0 ? -Dr(j) / den : -kInf;
    }
    double c = kInf;
    for (int j = 0; j < J; ++j)
      if (!(r(j) > rate_floor)) c = std::min(c, Vr(j));
    std::vector<int> inside;
    double eta_in = kInf;
    for (int j = 0; j < J; ++j)
      if (Vr(j) < c) {
        inside.push_back(j);
        eta_in = std::min(eta_in, r(j));
      }
    if (static_cast<int>(inside.size()) < d.n + 1) break;
    const double fraction = static_cast<double>(inside.size()) / J;
    if (fraction > out.region_fraction) {
      out.region_fraction = fraction;
      out.region_level = c / std::max(Vr.maxCoeff(), 1e-300);
      out.region_eta = eta_in;
      out.region_settling_bound_s = SettlingBound(Pr, eta_in, rate_floor, *d.o);
      out.region_P = Pr;
      out.region_d = dr;
      out.region_states = inside;
    }
    const internal::ProgramSolution sr = SolveRows(d, inside, &out.solves);
    if (!sr.usable) break;
    Pr = NormalizeP(sr.P);
    dr = ev.DFor(Pr);
  }
}

}  // namespace

PolicyEvaluation PolicyEvaluator::Evaluate(const PolicyFunction& policy) const {
  const auto t0 = Clock::now();
  CWP_THROW_IF(!policy, "policy evaluation: no policy to evaluate");
  const int J = static_cast<int>(states_x_.rows()), np = SvecSize(n_);
  const Eigen::MatrixXd U = policy(states_x_);
  CWP_THROW_IF(U.rows() != J || U.cols() != m_, "policy evaluation: the policy returned ", U.rows(),
               "x", U.cols(), " actions for ", J, " states, expected ", J, "x", m_);
  CWP_THROW_IF(!U.allFinite(), "policy evaluation: the policy returned a non-finite action");
  // Row j: -D_P(x_j, u_j) / |x_j|^2 / rho = a_j' p, with D_P = phi_s(x_j, u_j)' T p (scaled).
  DecreaseRows rows;
  rows.A = Features(states_x_, U) * T_;
  rows.G.resize(J, np);  // g_j' p = V(x_j) / |x_j|^2
  rows.n = n_;
  rows.o = &o_;
  rows.rho = rho_;
  for (int j = 0; j < J; ++j) {
    const Eigen::VectorXd xs = states_x_.row(j).transpose() / x_scale_;
    const double n2 = xs.squaredNorm();
    rows.A.row(j) *= -1.0 / (n2 * rho_);
    rows.G.row(j) = SvecBilinear(xs, xs).transpose() / n2;
  }
  PolicyEvaluation out;
  out.form = o_.form;
  out.rho = rho_;
  std::vector<int> all(J);
  std::iota(all.begin(), all.end(), 0);
  const internal::ProgramSolution sol = SolveRows(rows, all, &out.solves);
  out.solver_status = sol.status;
  out.rounds = sol.rounds;
  out.iterations = sol.iterations;
  out.fallbacks = sol.fallbacks;
  out.sigma = sol.sigma;
  // P scaled to a largest eigenvalue of at most 1 (exactly 1 when scaled).
  out.P = 0.5 * (sol.P + sol.P.transpose());
  if (!out.P.allFinite()) out.P.setZero(n_, n_);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(out.P, Eigen::EigenvaluesOnly);
  out.k2 = eig.eigenvalues().maxCoeff();
  if (out.k2 > 1.0) {
    out.P /= out.k2;
    out.k2 = 1.0;
  }
  out.k1 = MinEigenvalue(out.P);
  out.d = DFor(out.P);
  const double rate_floor = o_.lyapunov.eta_tolerance * rho_;
  const Eigen::VectorXd rate = MeasureRates(U, rate_floor, out);
  out.certified = sol.usable && out.eta > rate_floor && out.k1 > o_.lyapunov.sigma_tolerance &&
                  out.num_violations == 0;
  if (out.certified) {
    out.alpha = std::sqrt(out.k2 / out.k1);
    out.lambda = o_.form == DecreaseForm::kNorm ? out.eta / (2.0 * out.k2) : 0.5 * out.eta;
    out.settling_bound_s = std::log(out.alpha / 0.02) / out.lambda;
    out.region_fraction = 1.0;
    out.region_level = 1.0;
    out.region_eta = out.eta;
    out.region_settling_bound_s = out.settling_bound_s;
    out.region_P = out.P;
    out.region_d = out.d;
    out.region_states = all;
  } else {
    out.settling_bound_s = kInf;
    FindCertifiedRegion(rows, *this, U, rate_floor, out);
  }
  HeldOutEvidence(policy, rate_floor, out);
  out.num_excluded = num_excluded_;
  out.state_norm_floor = floor_;
  out.ridge = ridge_;
  out.cv_rms = cv_rms_;
  out.action_excitation = excitation_;
  out.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return out;
}

Eigen::VectorXd PolicyEvaluator::MeasureRates(const Eigen::MatrixXd& U, double rate_floor,
                                              PolicyEvaluation& out) const {
  const int J = static_cast<int>(states_x_.rows());
  const Eigen::VectorXd D = out.d.Evaluate(states_x_, U);
  const Eigen::VectorXd V = EvaluateV(out.P, states_x_);
  const Eigen::VectorXd n2 = states_x_.rowwise().squaredNorm();
  const Eigen::VectorXd rate_norm = -D.cwiseQuotient(n2);
  Eigen::VectorXd rate_v(J);
  for (int j = 0; j < J; ++j) rate_v(j) = V(j) > 0.0 ? -D(j) / V(j) : -kInf;
  out.eta_norm = rate_norm.minCoeff();
  out.eta_rate = rate_v.minCoeff();
  const Eigen::VectorXd rate = o_.form == DecreaseForm::kNorm ? rate_norm : rate_v;
  out.eta = o_.form == DecreaseForm::kNorm ? out.eta_norm : out.eta_rate;
  out.median_rate = Median(std::vector<double>(rate.data(), rate.data() + J));
  int satisfied = 0;
  for (int j = 0; j < J; ++j)
    if (rate(j) > rate_floor) ++satisfied;
  out.num_states = J;
  out.satisfied_fraction = static_cast<double>(satisfied) / J;
  out.num_violations = J - satisfied;
  std::vector<int> order(J);
  std::iota(order.begin(), order.end(), 0);
  const int k = std::min(J, 10);
  std::partial_sort(order.begin(), order.begin() + k, order.end(),
                    [&](int a, int b) { return rate(a) < rate(b); });
  for (int i = 0; i < k; ++i)
    out.worst.push_back(
        {state_traj_[order[i]], state_sample_[order[i]], state_t_[order[i]], rate(order[i])});
  return rate;
}

void PolicyEvaluator::HeldOutEvidence(const PolicyFunction& policy, double rate_floor,
                                      PolicyEvaluation& out) const {
  Residuals(fit_, out.P, &out.b, &out.b_rms, &out.vdot_rms);
  out.num_pairs = static_cast<int>(fit_.mid.rows());
  out.num_heldout_pairs = static_cast<int>(held_.mid.rows());
  if (out.num_heldout_pairs == 0) return;
  Residuals(held_, out.P, &out.b_heldout, &out.b_rms_heldout, nullptr);
  const Eigen::MatrixXd Uh = policy(heldout_x_);
  const Eigen::VectorXd Dh = out.d.Evaluate(heldout_x_, Uh);
  const Eigen::VectorXd Vh = EvaluateV(out.P, heldout_x_);
  const double threshold = std::max(out.eta, rate_floor);
  int ok = 0;
  for (int j = 0; j < heldout_x_.rows(); ++j) {
    const double denom = o_.form == DecreaseForm::kNorm ? heldout_x_.row(j).squaredNorm() : Vh(j);
    if (denom > 0.0 && -Dh(j) / denom >= threshold) ++ok;
  }
  out.num_heldout_states = static_cast<int>(heldout_x_.rows());
  out.heldout_satisfied_fraction = static_cast<double>(ok) / out.num_heldout_states;
}

PolicyEvaluation EvaluatePolicy(const Dataset& data, const PolicyFunction& policy,
                                const PolicyEvaluationOptions& options) {
  return PolicyEvaluator(data, options).Evaluate(policy);
}

}  // namespace cwp
