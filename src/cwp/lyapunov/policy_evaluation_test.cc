#include "cwp/lyapunov/policy_evaluation.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>

#include "cwp/core/error.h"
#include "cwp/systems/system.h"

namespace cwp {
namespace {

double MaxEig(const Eigen::MatrixXd& S) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (S + S.transpose()));
  return eig.eigenvalues().maxCoeff();
}

// Relative Frobenius error, reporting both matrices on failure.
::testing::AssertionResult RelativelyClose(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                                           double tol) {
  const double err = (a - b).norm() / std::max(b.norm(), 1e-300);
  if (err <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "relative error " << err << " > " << tol << "\n"
                                       << a << "\nvs\n"
                                       << b;
}

// The non-normal linear system under c_0 = Kx with held Gaussian exploration:
// u = Kx + sigma * 100 * xi, xi held for hold_s (|u| <= 100 is the bound).
Dataset ExploratoryLinearLog(double sigma, ExplorationKind kind = ExplorationKind::kHeld,
                             double hold_s = 0.2, std::uint64_t seed = 3) {
  LinearSystem sys;
  RolloutOptions o;
  o.sample_period = 0.02;
  o.horizon = 6.0;
  o.exploration_noise = sigma;
  o.exploration = kind;
  o.exploration_hold_s = hold_s;
  const Controller c0 = [&](const Eigen::VectorXd& x) { return sys.NominalControl(x); };
  return RolloutMany(sys, c0, sys.GridStarts(27), o, seed);
}

PolicyFunction LinearPolicy(const Eigen::MatrixXd& K) {
  return [K](const Eigen::MatrixXd& x) { return Eigen::MatrixXd(x * K.transpose()); };
}

// The evaluation learns the true D of a linear system, D = x'(A'P + PA)x + 2x'PBu,
// from exploratory data on which the strict program (V decreasing along every
// logged pair) finds no Lyapunov function, and certifies c_0 with the right eta.
TEST(PolicyEvaluation, LinearSystemWithHeldExplorationRecoversTheTrueDAndCertifiesC0) {
  LinearSystem sys;
  const Dataset data = ExploratoryLinearLog(0.05);
  // The strict program refuses this log: exploration makes V grow along some pairs.
  const LyapunovSummary strict = SolveLyapunov(data, LyapunovOptions{});
  EXPECT_FALSE(strict.certified) << strict.BriefReport();

  const PolicyEvaluation ev =
      EvaluatePolicy(data, LinearPolicy(sys.K()), PolicyEvaluationOptions{});
  SCOPED_TRACE(ev.BriefReport());
  ASSERT_TRUE(ev.certified);
  EXPECT_EQ(ev.satisfied_fraction, 1.0);
  EXPECT_EQ(ev.num_violations, 0);
  EXPECT_GT(ev.k1, 1e-6);
  EXPECT_LE(ev.k2, 1.0 + 1e-12);
  // D is the derivative of V along the true dynamics (midpoint rule: O(dt^2 |A|^2)).
  const Eigen::MatrixXd Q_true = sys.A().transpose() * ev.P + ev.P * sys.A();
  const Eigen::MatrixXd R_true = ev.P * sys.B();
  EXPECT_TRUE(RelativelyClose(ev.d.Q, Q_true, 5e-3));
  EXPECT_TRUE(RelativelyClose(ev.d.R, R_true, 5e-3));
  // V is a Lyapunov function of the true closed loop, and eta is what it achieves
  // on the data's states (never more).
  const Eigen::MatrixXd Acl = sys.ClosedLoopA();
  const Eigen::MatrixXd L = Acl.transpose() * ev.P + ev.P * Acl;
  EXPECT_LT(MaxEig(L), 0.0);
  double eta_true = std::numeric_limits<double>::infinity();
  const PolicyEvaluator evaluator(data, PolicyEvaluationOptions{});
  const Eigen::MatrixXd& X = evaluator.states();
  for (int j = 0; j < X.rows(); ++j) {
    const Eigen::VectorXd x = X.row(j).transpose();
    eta_true = std::min(eta_true, -x.dot(L * x) / x.squaredNorm());
  }
  EXPECT_NEAR(ev.eta, eta_true, 0.01 * eta_true);
  // The fit explains the exploratory pairs, and held-out trajectories as well.
  EXPECT_LT(ev.b_rms, 1e-2 * ev.vdot_rms);
  EXPECT_GT(ev.num_heldout_pairs, 0);
  EXPECT_LT(ev.b_rms_heldout, 1e-2 * ev.vdot_rms);
  EXPECT_EQ(ev.heldout_satisfied_fraction, 1.0);
  EXPECT_GT(ev.action_excitation, 0.05);
}

// Evaluating the open loop (u = 0, eigenvalues 1, 0.5, -0.5) on the same data:
// not certified, and the reported eta is what the fitted D says for the returned
// P, which is the truth's (no overclaiming).
TEST(PolicyEvaluation, UnstablePolicyIsNotCertifiedAndEtaIsNotOverclaimed) {
  LinearSystem sys;
  const Dataset data = ExploratoryLinearLog(0.05);
  const PolicyEvaluation ev =
      EvaluatePolicy(data, LinearPolicy(Eigen::MatrixXd::Zero(1, 3)), PolicyEvaluationOptions{});
  SCOPED_TRACE(ev.BriefReport());
  EXPECT_FALSE(ev.certified);
  EXPECT_LE(ev.eta, 0.0);
  EXPECT_GT(ev.num_violations, 0);
  ASSERT_FALSE(ev.worst.empty());
  EXPECT_LE(ev.worst.front().rate, 0.0);
  const Eigen::MatrixXd L = sys.A().transpose() * ev.P + ev.P * sys.A();
  const PolicyEvaluator evaluator(data, PolicyEvaluationOptions{});
  const Eigen::MatrixXd& X = evaluator.states();
  double eta_true = std::numeric_limits<double>::infinity();
  for (int j = 0; j < X.rows(); ++j) {
    const Eigen::VectorXd x = X.row(j).transpose();
    eta_true = std::min(eta_true, -x.dot(L * x) / x.squaredNorm());
  }
  EXPECT_LE(ev.eta, eta_true + 1e-3 * std::abs(eta_true) + 1e-9);
}

// The same for white and Ornstein-Uhlenbeck exploration, and for the rate form
// D <= -eta V, which certifies at least the rate the norm form's P gives.
TEST(PolicyEvaluation, WhiteAndOuExplorationAndTheRateForm) {
  LinearSystem sys;
  for (const ExplorationKind kind :
       {ExplorationKind::kWhite, ExplorationKind::kOrnsteinUhlenbeck}) {
    const Dataset data = ExploratoryLinearLog(0.05, kind);
    PolicyEvaluationOptions norm_options;
    const PolicyEvaluation norm = EvaluatePolicy(data, LinearPolicy(sys.K()), norm_options);
    SCOPED_TRACE(norm.BriefReport());
    EXPECT_TRUE(norm.certified);
    PolicyEvaluationOptions rate_options;
    rate_options.form = DecreaseForm::kRate;
    const PolicyEvaluation rate = EvaluatePolicy(data, LinearPolicy(sys.K()), rate_options);
    SCOPED_TRACE(rate.BriefReport());
    EXPECT_TRUE(rate.certified);
    EXPECT_EQ(rate.form, DecreaseForm::kRate);
    EXPECT_DOUBLE_EQ(rate.eta, rate.eta_rate);
    // It keeps the V whose bound reaches 2% soonest; the norm form's V, read as
    // a rate certificate, guarantees no sooner.
    const double norm_as_rate =
        std::log(std::sqrt(norm.k2 / norm.k1) / 0.02) / (0.5 * norm.eta_rate);
    EXPECT_LE(rate.settling_bound_s, norm_as_rate * (1.0 + 1e-2));
    EXPECT_GT(rate.solves, 2);  // bisection
    // The rate form's eta bounds the decay of V on every state: -D / V >= eta.
    const PolicyEvaluator evaluator(data, rate_options);
    const Eigen::MatrixXd& X = evaluator.states();
    const Eigen::MatrixXd U = X * sys.K().transpose();
    const Eigen::VectorXd D = rate.d.Evaluate(X, U);
    const Eigen::VectorXd V = EvaluateV(rate.P, X);
    for (int j = 0; j < X.rows(); ++j) EXPECT_GE(-D(j) / V(j), rate.eta * (1.0 - 1e-9));
  }
}

// Without exploration the actions are a function of the state: the evaluation
// still runs, but says that D's dependence on u is not identified.
TEST(PolicyEvaluation, DataWithoutExplorationIsReportedAsNotExcitingTheActions) {
  LinearSystem sys;
  const Dataset data = ExploratoryLinearLog(0.0);
  const PolicyEvaluation ev =
      EvaluatePolicy(data, LinearPolicy(sys.K()), PolicyEvaluationOptions{});
  EXPECT_LT(ev.action_excitation, 1e-6);
  EXPECT_NE(ev.BriefReport().find("do not tell how D depends on u"), std::string::npos)
      << ev.BriefReport();
}

TEST(PolicyEvaluation, BadInputIsRefusedWithAClearMessage) {
  LinearSystem sys;
  Dataset data = ExploratoryLinearLog(0.05);
  PolicyEvaluationOptions o;
  o.holdout_every = 1;
  EXPECT_THROW(EvaluatePolicy(data, LinearPolicy(sys.K()), o), Error);
  o = PolicyEvaluationOptions{};
  o.cv_folds = 1;
  EXPECT_THROW(EvaluatePolicy(data, LinearPolicy(sys.K()), o), Error);
  // A policy of the wrong shape.
  try {
    EvaluatePolicy(data, LinearPolicy(Eigen::MatrixXd::Zero(2, 3)), PolicyEvaluationOptions{});
    FAIL() << "expected cwp::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("expected"), std::string::npos) << e.what();
  }
  // No actions.
  Dataset no_u = data;
  no_u.m = 0;
  for (auto& tr : no_u.trajectories) tr.u.resize(tr.size(), 0);
  EXPECT_THROW(EvaluatePolicy(no_u, LinearPolicy(sys.K()), PolicyEvaluationOptions{}), Error);
  EXPECT_THROW(ParseDecreaseForm("fast"), Error);
}

}  // namespace
}  // namespace cwp
