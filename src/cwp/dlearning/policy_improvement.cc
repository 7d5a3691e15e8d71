#include "cwp/dlearning/policy_improvement.h"

#include <cblas.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <utility>

#include "cwp/core/error.h"

namespace cwp {
namespace {

using RowMap = Eigen::Map<RowMatrixXd>;
using ConstRowMap = Eigen::Map<const RowMatrixXd>;

// C (rows x cols) = alpha op(A) op(B) + beta C, all row-major.
void Gemm(bool trans_a, bool trans_b, int rows, int cols, int inner, const double* a, int lda,
          const double* b, int ldb, double beta, double* c, int ldc) {
  cblas_dgemm(CblasRowMajor, trans_a ? CblasTrans : CblasNoTrans,
              trans_b ? CblasTrans : CblasNoTrans, rows, cols, inner, 1.0, a, lda, b, ldb, beta, c,
              ldc);
}

std::vector<torch::Tensor> Parameters(const Policy::Impl& policy) {
  auto params = policy.net->parameters();
  params.push_back(policy.linear_t);
  return params;
}

}  // namespace

ImprovementLoss::ImprovementLoss(const Policy::Impl& policy, ImprovementData data)
    : data_(std::move(data)),
      x_scale_(policy.x_scale.transpose()),
      u_max_(policy.u_max.transpose()),
      homogeneous_(policy.homogeneous) {
  const auto params = policy.net->parameters();
  CWP_CHECK(params.size() >= 4 && params.size() % 2 == 0);
  int offset = 0;
  for (size_t k = 0; k < params.size(); k += 2) {
    const int out = static_cast<int>(params[k].size(0)), in = static_cast<int>(params[k].size(1));
    layers_.push_back({in, out, offset, offset + out * in});
    offset += out * in + out;
  }
  linear_offset_ = offset;
  num_parameters_ = offset + static_cast<int>(x_scale_.size() * u_max_.size());
  const int n = static_cast<int>(x_scale_.size()), m = static_cast<int>(u_max_.size());
  CWP_CHECK(layers_.front().in == n && layers_.back().out == m);
  CWP_CHECK(data_.x.cols() == n && data_.u_ref.cols() == m && data_.u_c0.cols() == m);
  CWP_CHECK(data_.Q.rows() == n && data_.R.rows() == n && data_.R.cols() == m);
  act_.resize(layers_.size());
  zero_act_.resize(layers_.size());
  zero_in_ = RowMatrixXd::Zero(1, n);
}

Eigen::VectorXd ImprovementLoss::Flatten(const Policy::Impl& policy) {
  const auto params = Parameters(policy);
  int64_t size = 0;
  for (const auto& p : params) size += p.numel();
  Eigen::VectorXd theta(size);
  int64_t at = 0;
  for (const auto& p : params) {
    const auto c = p.detach().contiguous();
    std::memcpy(theta.data() + at, c.data_ptr<double>(), sizeof(double) * c.numel());
    at += c.numel();
  }
  return theta;
}

void ImprovementLoss::Unflatten(const Eigen::VectorXd& theta, Policy::Impl* policy) {
  torch::NoGradGuard no_grad;
  int64_t at = 0;
  for (auto& p : policy->net->parameters()) {
    const auto src =
        torch::from_blob(const_cast<double*>(theta.data()) + at, p.sizes(), torch::kFloat64);
    p.copy_(src);
    at += p.numel();
  }
  const auto& lt = policy->linear_t;
  policy->linear_t =
      torch::from_blob(const_cast<double*>(theta.data()) + at, lt.sizes(), torch::kFloat64).clone();
  CWP_CHECK(at + policy->linear_t.numel() == theta.size());
}

// Each layer's output: the bias broadcast, then += A W' (the order of
// torch::addmm, which libtorch's Linear runs), then ReLU but after the last.
void ImprovementLoss::Perceptron(const Eigen::VectorXd& theta, const double* input, int rows,
                                 std::vector<RowMatrixXd>* act) {
  const double* a = input;
  for (size_t l = 0; l < layers_.size(); ++l) {
    const Layer& ly = layers_[l];
    RowMatrixXd& h = (*act)[l];
    h.resize(rows, ly.out);
    h.rowwise() = Eigen::Map<const Eigen::RowVectorXd>(theta.data() + ly.bias, ly.out);
    Gemm(false, true, rows, ly.out, ly.in, a, ly.in, theta.data() + ly.weight, ly.in, 1.0, h.data(),
         ly.out);
    if (l + 1 < layers_.size()) h = h.cwiseMax(0.0);
    a = h.data();
  }
}

// Back through the perceptron from d_out (the gradient of its output, rows x
// out); the weights' and biases' gradients are written (beta 0) or added
// (beta 1) into `grad`. Overwrites the buffers in d_act_.
void ImprovementLoss::PerceptronBackward(const Eigen::VectorXd& theta, const double* input,
                                         int rows, const std::vector<RowMatrixXd>& act,
                                         const RowMatrixXd& d_out, double beta,
                                         Eigen::VectorXd* grad) {
  d_act_.resize(layers_.size());
  const RowMatrixXd* dh = &d_out;
  for (size_t l = layers_.size(); l-- > 0;) {
    const Layer& ly = layers_[l];
    const double* a = l == 0 ? input : act[l - 1].data();
    Gemm(true, false, ly.out, ly.in, rows, dh->data(), ly.out, a, ly.in, beta,
         grad->data() + ly.weight, ly.in);
    Eigen::Map<Eigen::RowVectorXd> db(grad->data() + ly.bias, ly.out);
    if (beta == 0.0)
      db = dh->colwise().sum();
    else
      db += dh->colwise().sum();
    if (l == 0) break;
    RowMatrixXd& da = d_act_[l - 1];
    da.resize(rows, ly.in);
    Gemm(false, false, rows, ly.in, ly.out, dh->data(), ly.out, theta.data() + ly.weight, ly.in,
         0.0, da.data(), ly.in);
    da = (act[l - 1].array() > 0.0).select(da, 0.0);
    dh = &da;
  }
}

void ImprovementLoss::Gather(const int64_t* idx, int len) {
  xb_.resize(len, data_.x.cols());
  for (int k = 0; k < len; ++k) xb_.row(k) = data_.x.row(idx[k]);
}

// The loss from u_ (the actions of the batch) and its gradient in u, into du_.
double ImprovementLoss::LossAndActionGradient(const int64_t* idx, int len) {
  const int m = static_cast<int>(u_max_.size());
  const ImprovementData& d = data_;
  xr_ = xb_ * d.R;
  const Eigen::VectorXd xq = ((xb_ * d.Q).array() * xb_.array()).rowwise().sum();
  Eigen::VectorXd q(len), scale(len);
  for (int k = 0; k < len; ++k) {
    scale(k) = 1.0 / (d.den(idx[k]) * d.q_scale);
    q(k) = -(xq(k) + 2.0 * xr_.row(k).dot(u_.row(k))) * scale(k);
  }
  const double inv_len = 1.0 / len, tau = d.softmin_temperature;
  const Eigen::ArrayXd shortfall = (d.q_target - q.array()).max(0.0);
  const Eigen::ArrayXd a = -q.array() / tau;
  const double a_max = a.maxCoeff();
  const double lse = a_max + std::log((a - a_max).exp().sum());
  double loss = (shortfall * shortfall).sum() * inv_len + tau * (lse - std::log(len)) -
                d.mean_weight * q.sum() * inv_len;
  const Eigen::ArrayXd dq = -2.0 * inv_len * shortfall - (a - lse).exp() - d.mean_weight * inv_len;
  du_.resize(len, m);
  for (int k = 0; k < len; ++k) du_.row(k) = (-2.0 * dq(k) * scale(k)) * xr_.row(k);
  if (d.trust_weight > 0.0) {
    const double w = d.trust_weight * inv_len / m;
    auto band = [&](const RowMatrixXd& centre, double width) {
      for (int k = 0; k < len; ++k)
        for (int j = 0; j < m; ++j) {
          const double diff = u_(k, j) - centre(idx[k], j);
          const double excess = std::abs(diff) / u_max_(j) - width * d.radius(idx[k]);
          if (excess <= 0.0) continue;
          loss += w * excess * excess;
          du_(k, j) += 2.0 * w * excess * (diff > 0.0 ? 1.0 : -1.0) / u_max_(j);
        }
    };
    band(d.u_ref, d.trust_region);
    if (d.support > 0.0) band(d.u_c0, d.support);
  }
  return loss;
}

double ImprovementLoss::Evaluate(const Eigen::VectorXd& theta, const int64_t* idx, int len,
                                 Eigen::VectorXd* grad) {
  CWP_CHECK(theta.size() == num_parameters_ && len > 0);
  grad->resize(num_parameters_);
  const int n = static_cast<int>(x_scale_.size()), m = static_cast<int>(u_max_.size());
  Gather(idx, len);
  // The perceptron's input: xs = x ./ s_x, or its direction xs / |xs|.
  input_ = xb_.array().rowwise() / x_scale_.array();
  if (homogeneous_) {
    r_ = input_.rowwise().norm();
    input_ = r_.cwiseMax(1e-12).cwiseInverse().asDiagonal() * input_;
  }
  Perceptron(theta, input_.data(), len, &act_);
  RowMatrixXd residual = act_.back();
  if (homogeneous_) {
    residual = r_.asDiagonal() * residual;
  } else {
    Perceptron(theta, zero_in_.data(), 1, &zero_act_);
    residual.rowwise() -= zero_act_.back().row(0);
  }
  const ConstRowMap linear(theta.data() + linear_offset_, n, m);
  pre_ = xb_ * linear + residual;  // then tanh(pre)
  pre_ = pre_.array().tanh();
  u_ = pre_.array().rowwise() * u_max_.array();
  const double loss = LossAndActionGradient(idx, len);
  // d pre = du .* u_max .* (1 - tanh^2); L' gets x' d pre, the perceptron the rest.
  RowMatrixXd d_pre = du_.array().rowwise() * u_max_.array();
  d_pre.array() *= 1.0 - pre_.array().square();
  RowMap(grad->data() + linear_offset_, n, m) = xb_.transpose() * d_pre;
  if (homogeneous_) {
    PerceptronBackward(theta, input_.data(), len, act_, r_.asDiagonal() * d_pre, 0.0, grad);
  } else {
    PerceptronBackward(theta, input_.data(), len, act_, d_pre, 0.0, grad);
    d_zero_ = -d_pre.colwise().sum();
    PerceptronBackward(theta, zero_in_.data(), 1, zero_act_, d_zero_, 1.0, grad);
  }
  return loss;
}

FlatAdam::FlatAdam(int size, double learning_rate)
    : lr_(learning_rate), m_(Eigen::VectorXd::Zero(size)), v_(Eigen::VectorXd::Zero(size)) {}

void FlatAdam::Step(const Eigen::VectorXd& grad, Eigen::VectorXd* theta) {
  constexpr double kBeta1 = 0.9, kBeta2 = 0.999, kEps = 1e-8;
  ++t_;
  const double bias1 = 1.0 - std::pow(kBeta1, t_), bias2 = 1.0 - std::pow(kBeta2, t_);
  m_ = kBeta1 * m_ + (1.0 - kBeta1) * grad;
  v_ = kBeta2 * v_ + (1.0 - kBeta2) * grad.cwiseProduct(grad);
  const double step = lr_ / bias1, sqrt_bias2 = std::sqrt(bias2);
  theta->array() -= step * m_.array() / (v_.array().sqrt() / sqrt_bias2 + kEps);
}

}  // namespace cwp
