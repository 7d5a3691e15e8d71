// The normalized row program (row_program.h): SDPA and a dense interior-point
// method on a working set of rows, and constraint generation over all rows.
#include "cwp/lyapunov/row_program.h"

#include <sdpa_call.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <numeric>
#include <sstream>

#include "cwp/core/error.h"
#include "cwp/core/thread_budget.h"

namespace cwp::internal {

Eigen::MatrixXd Smat(int n, const Eigen::VectorXd& p) {
  CWP_CHECK(p.size() == SvecSize(n));
  Eigen::MatrixXd P(n, n);
  int k = 0;
  for (int i = 0; i < n; ++i)
    for (int j = i; j < n; ++j, ++k) {
      P(i, j) = p(k);
      P(j, i) = p(k);
    }
  return P;
}

Eigen::VectorXd SvecBilinear(const Eigen::VectorXd& x, const Eigen::VectorXd& y) {
  const int n = static_cast<int>(x.size());
  Eigen::VectorXd c(SvecSize(n));
  int k = 0;
  for (int i = 0; i < n; ++i)
    for (int j = i; j < n; ++j, ++k) c(k) = i == j ? x(i) * y(i) : x(i) * y(j) + x(j) * y(i);
  return c;
}

Eigen::VectorXd DenseRows::Values(const Eigen::MatrixXd& P) const {
  Eigen::VectorXd p(SvecSize(n_));
  int k = 0;
  for (int i = 0; i < n_; ++i)
    for (int j = i; j < n_; ++j, ++k) p(k) = P(i, j);
  return A_ * p;
}

Eigen::MatrixXd DenseRows::Coefficients(const std::vector<int>& rows) const {
  Eigen::MatrixXd out(rows.size(), A_.cols());
  for (size_t r = 0; r < rows.size(); ++r) out.row(r) = A_.row(rows[r]);
  return out;
}

namespace {

// Buffers std::cout while SDPA runs (SDPA's rMessage writes diagnostics such as
// "dUNBD criteria" to cout) and discards it, keeping stdout clean for `cwp act`;
// the outcome is reported through the SDPA phase instead.
class CoutGuard {
 public:
  CoutGuard() : old_(std::cout.rdbuf(buffer_.rdbuf())) {}
  ~CoutGuard() { std::cout.rdbuf(old_); }
  CoutGuard(const CoutGuard&) = delete;
  CoutGuard& operator=(const CoutGuard&) = delete;

 private:
  std::ostringstream buffer_;
  std::streambuf* old_;
};

struct SolveResult {
  Eigen::MatrixXd P;
  double eta_scaled = 0.0;  // eta / rho
  double sigma = 0.0;
  double objective = 0.0;  // eta' + w sigma
  std::string status;
  bool usable = false;
  int iterations = 0;
};

// Solves the program on the rows A (W x n(n+1)/2) with SDPA.
// Long: SDPA's C++ interface in its required order (sizes, block structure,
// constraint matrices entry by entry, solve, status), one block per matrix.
SolveResult SolveWorkingSetSdpa(int n, const Eigen::MatrixXd& A, const LyapunovOptions& options) {
  const int np = n * (n + 1) / 2;
  const int m = np + 2;                      // P entries, eta', sigma
  const int kEta = np + 1, kSigma = np + 2;  // 1-based SDPA indices
  const int W = static_cast<int>(A.rows());

  CoutGuard guard;
  SDPA sdpa;
  sdpa.setDisplay(nullptr);
  sdpa.setResultFile(nullptr);
  sdpa.setParameterType(SDPA::PARAMETER_DEFAULT);
  sdpa.setParameterEpsilonStar(options.sdpa_epsilon);
  sdpa.setParameterEpsilonDash(options.sdpa_epsilon);
  sdpa.setParameterMaxIteration(options.sdpa_max_iterations);
  sdpa.setNumThreads(BudgetedThreads(options.num_threads));

  sdpa.inputConstraintNumber(m);
  sdpa.inputBlockNumber(3);
  sdpa.inputBlockSize(1, n);
  sdpa.inputBlockType(1, SDPA::SDP);
  sdpa.inputBlockSize(2, n);
  sdpa.inputBlockType(2, SDPA::SDP);
  sdpa.inputBlockSize(3, -(W + 1));
  sdpa.inputBlockType(3, SDPA::LP);
  sdpa.initializeUpperTriangleSpace();

  // minimize -eta' - w sigma
  sdpa.inputCVec(kEta, -1.0);
  sdpa.inputCVec(kSigma, -options.w);
  // Block 1: P - sigma I >= 0. Block 2: I - P >= 0 (F_0 = -I).
  int k = 1;
  for (int i = 0; i < n; ++i) {
    for (int j = i; j < n; ++j, ++k) {
      sdpa.inputElement(k, 1, i + 1, j + 1, 1.0);
      sdpa.inputElement(k, 2, i + 1, j + 1, -1.0);
    }
  }
  for (int i = 0; i < n; ++i) {
    sdpa.inputElement(kSigma, 1, i + 1, i + 1, -1.0);
    sdpa.inputElement(0, 2, i + 1, i + 1, -1.0);
  }
  // Block 3: a_r' p - eta' >= 0.
  for (int r = 0; r < W; ++r) {
    for (int kk = 0; kk < np; ++kk)
      if (A(r, kk) != 0.0) sdpa.inputElement(kk + 1, 3, r + 1, r + 1, A(r, kk));
    sdpa.inputElement(kEta, 3, r + 1, r + 1, -1.0);
  }
  // Last LP row: sigma >= 0 (P in the psd cone; bounds the program, since with a
  // free sigma P -> -c I makes eta' + w sigma unbounded on growing data).
  sdpa.inputElement(kSigma, 3, W + 1, W + 1, 1.0);
  sdpa.initializeUpperTriangle();
  sdpa.initializeSolve();
  sdpa.solve();

  SolveResult result;
  const double* xv = sdpa.getResultXVec();
  result.P.resize(n, n);
  k = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = i; j < n; ++j, ++k) {
      result.P(i, j) = xv[k];
      result.P(j, i) = xv[k];
    }
  }
  result.eta_scaled = xv[kEta - 1];
  result.sigma = xv[kSigma - 1];
  result.objective = result.eta_scaled + options.w * result.sigma;
  char phase[64] = {0};
  sdpa.getPhaseString(phase);
  result.status = phase;
  while (!result.status.empty() && result.status.back() == ' ') result.status.pop_back();
  result.iterations = sdpa.getIteration();
  const SDPA::PhaseType pv = sdpa.getPhaseValue();
  const double p = sdpa.getPrimalObj(), dd = sdpa.getDualObj();
  const double gap = std::abs(p - dd) / std::max(1.0, 0.5 * (std::abs(p) + std::abs(dd)));
  result.usable = pv == SDPA::pdOPT || ((pv == SDPA::pdFEAS || pv == SDPA::noINFO) &&
                                        gap < 1e3 * options.sdpa_epsilon && result.P.allFinite());
  sdpa.terminate();
  return result;
}

// Dense primal-dual interior-point method (HKM direction, Mehrotra predictor-
// corrector) for exactly the program SDPA solves in SolveWorkingSet:
//   maximize eta' + w sigma  over y = (p, eta', sigma)
//   Z1 = P - sigma I >= 0, Z2 = I - P >= 0, z3 = A p - eta' >= 0, z4 = sigma >= 0,
// with dual (primal in SDP terms) multipliers X1, X2 >= 0, x3, x4 >= 0. The dual
// iterate stays feasible (Z = C + Lin(y)), the multipliers are infeasible-start.
// Unlike SDPA's sparse LP-block loop, the LP part of the Schur complement,
// A' diag(x3/z3) A, is one dense rank-update (BLAS-3 speed), which is what makes
// n = 32 with thousands of rows fast.
class DenseIpm {
 public:
  DenseIpm(int n, const Eigen::MatrixXd& A, double w) : n_(n), np_(n * (n + 1) / 2), A_(A), w_(w) {
    m_ = np_ + 2;
    W_ = static_cast<int>(A.rows());
    idx_i_.resize(np_);
    idx_j_.resize(np_);
    int k = 0;
    for (int i = 0; i < n; ++i)
      for (int j = i; j < n; ++j, ++k) {
        idx_i_[k] = i;
        idx_j_[k] = j;
      }
  }

  struct Block {
    Eigen::MatrixXd S1, S2;
    Eigen::VectorXd s3;
    double s4 = 0.0;
  };

  Eigen::MatrixXd Smat(const Eigen::VectorXd& p) const {
    Eigen::MatrixXd P(n_, n_);
    for (int k = 0; k < np_; ++k) {
      P(idx_i_[k], idx_j_[k]) = p(k);
      P(idx_j_[k], idx_i_[k]) = p(k);
    }
    return P;
  }
  // Lin(y): the linear part of Z = C + Lin(y).
  Block Lin(const Eigen::VectorXd& y) const {
    Block b;
    const Eigen::MatrixXd P = Smat(y.head(np_));
    const double eta = y(np_), sigma = y(np_ + 1);
    b.S1 = P - sigma * Eigen::MatrixXd::Identity(n_, n_);
    b.S2 = -P;
    b.s3 = A_ * y.head(np_) - Eigen::VectorXd::Constant(W_, eta);
    b.s4 = sigma;
    return b;
  }
  // LinAdj(Y)_k = <L_k, Y> (Y1, Y2 symmetrized).
  Eigen::VectorXd LinAdj(const Block& Y) const {
    Eigen::VectorXd g(m_);
    for (int k = 0; k < np_; ++k) {
      const int a = idx_i_[k], b = idx_j_[k];
      const double e1 = a == b ? Y.S1(a, a) : Y.S1(a, b) + Y.S1(b, a);
      const double e2 = a == b ? Y.S2(a, a) : Y.S2(a, b) + Y.S2(b, a);
      g(k) = e1 - e2;
    }
    g.head(np_) += A_.transpose() * Y.s3;
    g(np_) = -Y.s3.sum();
    g(np_ + 1) = -Y.S1.trace() + Y.s4;
    return g;
  }
  // K_{kl} = tr(E_k X E_l Zi), added into M.
  void AddSdpSchur(const Eigen::MatrixXd& X, const Eigen::MatrixXd& Zi, Eigen::MatrixXd* M) const {
    for (int l = 0; l < np_; ++l) {
      const int c = idx_i_[l], d = idx_j_[l];
      const double fl = c == d ? 0.5 : 1.0;
      for (int k = 0; k <= l; ++k) {
        const int a = idx_i_[k], b = idx_j_[k];
        const double f = (a == b ? 0.5 : 1.0) * fl;
        const double v =
            X(a, c) * Zi(d, b) + X(a, d) * Zi(c, b) + X(b, c) * Zi(d, a) + X(b, d) * Zi(c, a);
        (*M)(k, l) += f * v;
      }
    }
  }

  static bool Chol(const Eigen::MatrixXd& S, Eigen::MatrixXd* L) {
    Eigen::LLT<Eigen::MatrixXd> llt(S);
    if (llt.info() != Eigen::Success) return false;
    *L = llt.matrixL();
    return true;
  }
  // Largest step t with S + t dS >= 0 (S = L L').
  static double MaxStep(const Eigen::MatrixXd& L, const Eigen::MatrixXd& dS) {
    const Eigen::MatrixXd T = L.triangularView<Eigen::Lower>().solve(
        L.triangularView<Eigen::Lower>().solve(dS).transpose());
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (T + T.transpose()),
                                                       Eigen::EigenvaluesOnly);
    const double lmin = eig.eigenvalues().minCoeff();
    return lmin < 0.0 ? -1.0 / lmin : std::numeric_limits<double>::infinity();
  }
  static double MaxStepLp(const Eigen::VectorXd& s, const Eigen::VectorXd& ds) {
    double t = std::numeric_limits<double>::infinity();
    for (int i = 0; i < s.size(); ++i)
      if (ds(i) < 0.0) t = std::min(t, -s(i) / ds(i));
    return t;
  }

  // Returns y; fills status / iterations.
  // Long: the interior-point iteration (HKM direction, Mehrotra predictor-
  // corrector, step lengths to the cone boundaries, stopping tests) written as
  // the textbook method, whose state lives across its steps.
  Eigen::VectorXd Solve(double eps, int max_iter, std::string* status, int* iterations,
                        bool* usable) const {
    const int N = 2 * n_ + W_ + 1;
    const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n_, n_);
    Eigen::VectorXd bvec = Eigen::VectorXd::Zero(m_);
    bvec(np_) = 1.0;
    bvec(np_ + 1) = w_;
    // Dual start: P = I/2, sigma = 1/4, eta' below every row by 1.
    Eigen::VectorXd y = Eigen::VectorXd::Zero(m_);
    for (int k = 0; k < np_; ++k)
      if (idx_i_[k] == idx_j_[k]) y(k) = 0.5;
    y(np_ + 1) = 0.25;
    y(np_) = (A_ * y.head(np_)).minCoeff() - 1.0;
    Block Z = Lin(y);
    Z.S2 += I;
    Block X;
    X.S1 = I;
    X.S2 = I;
    X.s3 = Eigen::VectorXd::Ones(W_);
    X.s4 = 1.0;
    *status = "maxIter";
    *usable = false;
    Eigen::MatrixXd M(m_, m_);
    std::vector<double> history;
    int it = 0;
    for (; it < max_iter; ++it) {
      Eigen::MatrixXd LX1, LX2, LZ1, LZ2;
      if (!Chol(X.S1, &LX1) || !Chol(X.S2, &LX2) || !Chol(Z.S1, &LZ1) || !Chol(Z.S2, &LZ2)) {
        *status = "numericalError";
        break;
      }
      const double gap = (X.S1.cwiseProduct(Z.S1)).sum() + (X.S2.cwiseProduct(Z.S2)).sum() +
                         X.s3.dot(Z.s3) + X.s4 * Z.s4;
      const double mu = gap / N;
      const Eigen::VectorXd rp = bvec + LinAdj(X);  // b - A(X)
      const double obj = bvec.dot(y);
      const double pinf = rp.norm() / (1.0 + bvec.norm());
      const double rel_gap = gap / std::max(1.0, std::abs(obj));
      if (pinf < eps && rel_gap < eps) {
        *status = "pdOPT";
        *usable = true;
        break;
      }
      // Stall: less than a factor 10 of progress over the last 25 iterations.
      const double merit = std::max(pinf, rel_gap);
      history.push_back(merit);
      if (it >= 25 && merit > 0.1 * history[it - 25]) {
        *status = "stalled";
        break;
      }
      const Eigen::MatrixXd Zi1 = LZ1.transpose().triangularView<Eigen::Upper>().solve(
          LZ1.triangularView<Eigen::Lower>().solve(I));
      const Eigen::MatrixXd Zi2 = LZ2.transpose().triangularView<Eigen::Upper>().solve(
          LZ2.triangularView<Eigen::Lower>().solve(I));
      const Eigen::VectorXd zi3 = Z.s3.cwiseInverse();
      const double zi4 = 1.0 / Z.s4;
      // Schur complement.
      M.setZero();
      AddSdpSchur(X.S1, Zi1, &M);
      AddSdpSchur(X.S2, Zi2, &M);
      const Eigen::VectorXd dlp = X.s3.cwiseProduct(zi3);
      const Eigen::MatrixXd AD = dlp.cwiseSqrt().asDiagonal() * A_;
      M.topLeftCorner(np_, np_).selfadjointView<Eigen::Upper>().rankUpdate(AD.transpose());
      const Eigen::MatrixXd S = X.S1 * Zi1;
      for (int k = 0; k < np_; ++k) {
        const int a = idx_i_[k], b = idx_j_[k];
        M(k, np_ + 1) = -(a == b ? S(a, a) : S(a, b) + S(b, a));
      }
      M.col(np_).head(np_) = -(A_.transpose() * dlp);
      M(np_, np_) = dlp.sum();
      M(np_, np_ + 1) = 0.0;
      M(np_ + 1, np_ + 1) = S.trace() + X.s4 * zi4;
      Eigen::LLT<Eigen::MatrixXd> schur(M.selfadjointView<Eigen::Upper>());
      if (schur.info() != Eigen::Success) {
        M.diagonal().array() += 1e-12 * M.diagonal().cwiseAbs().maxCoeff();
        schur.compute(M.selfadjointView<Eigen::Upper>());
        if (schur.info() != Eigen::Success) {
          *status = "schurError";
          break;
        }
      }
      const Eigen::MatrixXd Mfull = M.selfadjointView<Eigen::Upper>();
      // Direction for centering sigma_c and corrector blocks `corr`.
      auto direction = [&](double sigma_c, const Block* corr, Eigen::VectorXd* dy, Block* dZ,
                           Block* dX) {
        Block R;
        R.S1 = sigma_c * mu * Zi1;
        R.S2 = sigma_c * mu * Zi2;
        R.s3 = sigma_c * mu * zi3;
        R.s4 = sigma_c * mu * zi4;
        if (corr) {
          R.S1 -= corr->S1;
          R.S2 -= corr->S2;
          R.s3 -= corr->s3;
          R.s4 -= corr->s4;
        }
        const Eigen::VectorXd rhs = bvec + LinAdj(R);
        *dy = schur.solve(rhs);
        for (int refine = 0; refine < 2; ++refine) *dy += schur.solve(rhs - Mfull * *dy);
        *dZ = Lin(*dy);
        Eigen::MatrixXd T1 = R.S1 - X.S1 - X.S1 * dZ->S1 * Zi1;
        Eigen::MatrixXd T2 = R.S2 - X.S2 - X.S2 * dZ->S2 * Zi2;
        dX->S1 = 0.5 * (T1 + T1.transpose());
        dX->S2 = 0.5 * (T2 + T2.transpose());
        dX->s3 = R.s3 - X.s3 - X.s3.cwiseProduct(dZ->s3).cwiseProduct(zi3);
        dX->s4 = R.s4 - X.s4 - X.s4 * dZ->s4 * zi4;
      };
      auto steps = [&](const Block& dZ, const Block& dX, double* ap, double* ad) {
        *ap = std::min({MaxStep(LX1, dX.S1), MaxStep(LX2, dX.S2), MaxStepLp(X.s3, dX.s3),
                        dX.s4 < 0 ? -X.s4 / dX.s4 : std::numeric_limits<double>::infinity()});
        *ad = std::min({MaxStep(LZ1, dZ.S1), MaxStep(LZ2, dZ.S2), MaxStepLp(Z.s3, dZ.s3),
                        dZ.s4 < 0 ? -Z.s4 / dZ.s4 : std::numeric_limits<double>::infinity()});
      };
      Eigen::VectorXd dy;
      Block dZ, dX;
      direction(0.0, nullptr, &dy, &dZ, &dX);
      double ap, ad;
      steps(dZ, dX, &ap, &ad);
      ap = std::min(1.0, ap);
      ad = std::min(1.0, ad);
      const double gap_aff = ((X.S1 + ap * dX.S1).cwiseProduct(Z.S1 + ad * dZ.S1)).sum() +
                             ((X.S2 + ap * dX.S2).cwiseProduct(Z.S2 + ad * dZ.S2)).sum() +
                             (X.s3 + ap * dX.s3).dot(Z.s3 + ad * dZ.s3) +
                             (X.s4 + ap * dX.s4) * (Z.s4 + ad * dZ.s4);
      double sigma_c = std::pow(std::max(0.0, gap_aff) / gap, 3);
      sigma_c = std::clamp(sigma_c, 0.0, 1.0);
      Block corr;
      corr.S1 = dX.S1 * dZ.S1 * Zi1;
      corr.S1 = (0.5 * (corr.S1 + corr.S1.transpose())).eval();
      corr.S2 = dX.S2 * dZ.S2 * Zi2;
      corr.S2 = (0.5 * (corr.S2 + corr.S2.transpose())).eval();
      corr.s3 = dX.s3.cwiseProduct(dZ.s3).cwiseProduct(zi3);
      corr.s4 = dX.s4 * dZ.s4 * zi4;
      direction(sigma_c, &corr, &dy, &dZ, &dX);
      steps(dZ, dX, &ap, &ad);
      ap = std::min(1.0, 0.95 * ap);
      ad = std::min(1.0, 0.95 * ad);
      X.S1 += ap * dX.S1;
      X.S2 += ap * dX.S2;
      X.s3 += ap * dX.s3;
      X.s4 += ap * dX.s4;
      y += ad * dy;
      Z = Lin(y);
      Z.S2 += I;
    }
    *iterations = it;
    return y;
  }

 private:
  int n_, np_, m_ = 0, W_ = 0;
  const Eigen::MatrixXd& A_;
  double w_;
  std::vector<int> idx_i_, idx_j_;
};

SolveResult SolveWorkingSetDense(int n, const Eigen::MatrixXd& A, const LyapunovOptions& options) {
  const int np = n * (n + 1) / 2;
  DenseIpm ipm(n, A, options.w);
  SolveResult result;
  const Eigen::VectorXd y = ipm.Solve(options.sdpa_epsilon, options.sdpa_max_iterations,
                                      &result.status, &result.iterations, &result.usable);
  result.P = ipm.Smat(y.head(np));
  result.eta_scaled = y(np);
  result.sigma = y(np + 1);
  result.objective = result.eta_scaled + options.w * result.sigma;
  result.usable = result.usable && result.P.allFinite();
  return result;
}

// Initial working set: evenly spread rows (over trajectories and time) plus the
// rows that are hardest for the trivial candidate P = I.
std::vector<int> InitialWorkingSet(int N, const Eigen::VectorXd& identity_values, int target) {
  if (target >= N) {
    std::vector<int> all(N);
    std::iota(all.begin(), all.end(), 0);
    return all;
  }
  std::vector<char> in(N, 0);
  const int spread = target / 2;
  for (int i = 0; i < spread; ++i) {
    in[static_cast<int>((static_cast<long long>(i) * N) / spread)] = 1;
  }
  std::vector<int> order(N);
  std::iota(order.begin(), order.end(), 0);
  const int hard = target - spread;
  std::partial_sort(order.begin(), order.begin() + hard, order.end(),
                    [&](int a, int b) { return identity_values(a) < identity_values(b); });
  for (int i = 0; i < hard; ++i) in[order[i]] = 1;
  std::vector<int> working;
  for (int i = 0; i < N; ++i)
    if (in[i]) working.push_back(i);
  return working;
}

}  // namespace

ProgramSolution SolveProgram(const ProgramRows& rows, const LyapunovOptions& options) {
  const int N = rows.size();
  const int n = rows.n();
  const int num_unknowns = SvecSize(n) + 2;
  CWP_CHECK(N > 0);
  ProgramSolution out;

  const Eigen::VectorXd identity_values = rows.Values(Eigen::MatrixXd::Identity(n, n));
  int target = options.initial_working_set;
  if (target == 0) target = std::max(2 * num_unknowns, 200);
  std::vector<int> working = InitialWorkingSet(N, identity_values, target);
  std::vector<char> in_working(N, 0);
  for (int r : working) in_working[r] = 1;
  const int batch = std::max(num_unknowns / 2, 100);

  SolveResult sol;
  for (int round = 1; round <= options.max_rounds; ++round) {
    const Eigen::MatrixXd A = rows.Coefficients(working);
    if (options.solver == LyapunovSolver::kSdpa) {
      sol = SolveWorkingSetSdpa(n, A, options);
    } else {
      sol = SolveWorkingSetDense(n, A, options);
      if (!sol.usable) {
        // The dense IPM stalled (it has no safeguards beyond Mehrotra's heuristic):
        // solve this working set with SDPA instead.
        out.iterations += sol.iterations;
        ++out.fallbacks;
        sol = SolveWorkingSetSdpa(n, A, options);
      }
    }
    out.rounds = round;
    out.iterations += sol.iterations;
    out.working_set_size = static_cast<int>(working.size());
    if (!sol.usable) break;
    const Eigen::VectorXd values = rows.Values(sol.P);
    // Violation of each row outside the working set.
    std::vector<std::pair<double, int>> violated;
    for (int r = 0; r < N; ++r) {
      if (in_working[r]) continue;
      const double v = sol.eta_scaled - values(r);
      if (v > options.generation_tolerance) violated.emplace_back(v, r);
    }
    if (violated.empty()) break;
    if (round == options.max_rounds) break;
    // Drop working rows with large slack (the solvers' cost grows with the
    // working-set size): keep the num_unknowns rows of smallest slack and every
    // row that is nearly active.
    if (static_cast<int>(working.size()) > 2 * num_unknowns) {
      std::vector<std::pair<double, int>> slack;
      slack.reserve(working.size());
      for (int r : working) slack.emplace_back(values(r) - sol.eta_scaled, r);
      std::nth_element(slack.begin(), slack.begin() + num_unknowns, slack.end());
      const double keep_below = std::max(slack[num_unknowns].first, 0.0);
      const double active = 1e-3 * (1.0 + std::abs(sol.eta_scaled));
      std::vector<int> kept;
      for (const auto& [sl, r] : slack) {
        if (sl < keep_below || sl < active) {
          kept.push_back(r);
        } else {
          in_working[r] = 0;
        }
      }
      working = std::move(kept);
    }
    const int add = std::min(static_cast<int>(violated.size()), batch);
    std::partial_sort(violated.begin(), violated.begin() + add, violated.end(),
                      [](const auto& a, const auto& b) { return a.first > b.first; });
    for (int i = 0; i < add; ++i) {
      working.push_back(violated[i].second);
      in_working[violated[i].second] = 1;
    }
    std::sort(working.begin(), working.end());
  }
  out.P = sol.P;
  out.eta_scaled = sol.eta_scaled;
  out.sigma = sol.sigma;
  out.status = sol.status;
  out.usable = sol.usable;
  return out;
}

}  // namespace cwp::internal
