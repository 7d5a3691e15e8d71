#pragma once
// Internal to cwp_lyapunov: the normalized semidefinite program that both the
// strict Lyapunov program (lyapunov_program.h) and the joint policy evaluation
// (policy_evaluation.h) reduce to, solved by constraint generation.
//
//     maximize_{p, eta', sigma}   eta' + w sigma
//     subject to  a_r' p >= eta'         for every row r   (LP block)
//                 P - sigma I >= 0,  I - P >= 0,  sigma >= 0   (P = smat(p))
//
// p = svec(P): the upper triangle of the symmetric n x n matrix P, row-major,
// (0,0), (0,1), ..., (0,n-1), (1,1), ..., (n-1,n-1), so that
//     x'P y = sum_k p_k (x_i y_i            if k = (i,i)
//                        x_i y_j + x_j y_i  if k = (i,j), i < j).
// Rows are dimensionless (the callers divide by their rate scale rho).
#include <Eigen/Core>
#include <string>
#include <vector>

#include "cwp/lyapunov/lyapunov_program.h"

namespace cwp::internal {

/// The rows a_r of the LP block, produced on demand (the strict program has up
/// to ~10^5 rows of n(n+1)/2 coefficients each, too many to store at n = 32).
class ProgramRows {
 public:
  virtual ~ProgramRows() = default;
  virtual int n() const = 0;     ///< size of P
  virtual int size() const = 0;  ///< number of rows
  /// a_r' svec(P) for every row (size()).
  virtual Eigen::VectorXd Values(const Eigen::MatrixXd& P) const = 0;
  /// The coefficient rows a_r, r in `rows`: (rows.size() x n(n+1)/2).
  virtual Eigen::MatrixXd Coefficients(const std::vector<int>& rows) const = 0;
};

/// Rows stored as a dense matrix A (N x n(n+1)/2).
class DenseRows final : public ProgramRows {
 public:
  DenseRows(int n, Eigen::MatrixXd A) : n_(n), A_(std::move(A)) {}
  int n() const override { return n_; }
  int size() const override { return static_cast<int>(A_.rows()); }
  Eigen::VectorXd Values(const Eigen::MatrixXd& P) const override;
  Eigen::MatrixXd Coefficients(const std::vector<int>& rows) const override;

 private:
  int n_;
  Eigen::MatrixXd A_;
};

struct ProgramSolution {
  Eigen::MatrixXd P;        ///< (n x n) symmetric, from the last working-set solve
  double eta_scaled = 0.0;  ///< eta' of the last solve
  double sigma = 0.0;
  std::string status;  ///< solver phase, e.g. "pdOPT"
  bool usable = false;
  int rounds = 0, iterations = 0, fallbacks = 0, working_set_size = 0;
};

/// Solves the program above by constraint generation (LyapunovOptions: solver,
/// w, sdpa_epsilon, sdpa_max_iterations, initial_working_set, max_rounds,
/// generation_tolerance, num_threads). Never prints to stdout.
ProgramSolution SolveProgram(const ProgramRows& rows, const LyapunovOptions& options);

/// Number of entries of svec(P) for an n x n P.
inline int SvecSize(int n) { return n * (n + 1) / 2; }
/// smat: the symmetric matrix of an svec vector.
Eigen::MatrixXd Smat(int n, const Eigen::VectorXd& p);
/// Coefficients c with c' svec(P) = x'P y (x, y of size n): (n(n+1)/2).
Eigen::VectorXd SvecBilinear(const Eigen::VectorXd& x, const Eigen::VectorXd& y);

}  // namespace cwp::internal
