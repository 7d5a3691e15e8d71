#include "cwp/dlearning/networks.h"

#include <algorithm>
#include <fstream>

#include <nlohmann/json.hpp>
#include <torch/serialize.h>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

torch::Tensor EigenToTensor(const Eigen::MatrixXd& m) {
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  RowMajor r = m;
  return torch::from_blob(r.data(), {r.rows(), r.cols()}, torch::kFloat64).clone();
}

Eigen::MatrixXd TensorToEigen(const torch::Tensor& t) {
  auto c = t.detach().to(torch::kFloat64).contiguous();
  if (c.dim() == 1) c = c.unsqueeze(1);
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  return Eigen::Map<const RowMajor>(c.data_ptr<double>(), c.size(0), c.size(1));
}

namespace {
torch::Tensor RowTensor(const Eigen::VectorXd& v) {
  return EigenToTensor(v.transpose());  // (1 x k), broadcasts over rows
}
std::vector<double> ToVector(const Eigen::VectorXd& v) { return {v.data(), v.data() + v.size()}; }
Eigen::VectorXd FromJson(const json& j, const std::string& key, const fs::path& file) {
  CWP_THROW_IF(!j.contains(key) || !j[key].is_array(), file.string(), ": missing array '", key, "'");
  std::vector<double> v = j[key].get<std::vector<double>>();
  return Eigen::Map<Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}
void LoadModule(Mlp& net, const fs::path& path) {
  CWP_THROW_IF(!fs::exists(path), path.string(), ": no such file");
  try {
    torch::load(net, path.string());
  } catch (const std::exception& e) {
    std::string what = e.what();
    what = what.substr(0, what.find('\n'));
    throw Error(internal::Concat(path.string(), ": not a valid network checkpoint (", what, ")"));
  }
}
}  // namespace

void SaveModule(const Mlp& net, const fs::path& path) {
  EnsureDirectory(path.parent_path());
  const fs::path tmp = path.string() + ".tmp.save";
  torch::save(net, tmp.string());
  std::error_code ec;
  fs::rename(tmp, path, ec);
  CWP_THROW_IF(ec, path.string(), ": cannot rename into place: ", ec.message());
}
Eigen::VectorXd RmsPerColumn(const Eigen::MatrixXd& a) {
  Eigen::VectorXd s = (a.array().square().colwise().mean()).sqrt().transpose();
  const double floor = std::max(1e-12, 1e-9 * s.maxCoeff());
  return s.cwiseMax(floor);
}

void Policy::Impl::MakeTensors() {
  x_scale_t = RowTensor(x_scale);
  u_max_t = RowTensor(u_max);
}

torch::Tensor Policy::Impl::Forward(const torch::Tensor& x) const {
  const auto raw = net->forward(x / x_scale_t);
  const auto at_zero = net->forward(torch::zeros({1, x.size(1)}, torch::kFloat64));
  return u_max_t * torch::tanh(raw - at_zero);
}

std::shared_ptr<Policy::Impl> Policy::Impl::Clone() const {
  auto c = std::make_shared<Impl>(*this);
  c->net = Mlp(std::dynamic_pointer_cast<MlpImpl>(net->clone()));
  return c;
}

void DFunction::Impl::MakeTensors() {
  x_scale_t = RowTensor(x_scale);
  u_scale_t = RowTensor(u_scale);
}

torch::Tensor DFunction::Impl::Normalized(const torch::Tensor& x, const torch::Tensor& u) const {
  // Homogeneous features: direction of x, action per unit |x|, and |x|. Near the
  // origin dV/dt / |x|^2 depends on the direction of x and on u/|x| (for a linear
  // system it is a function of those alone), which a continuous function of (x, u)
  // could not represent at x -> 0.
  const auto xs = x / x_scale_t;
  const auto r = xs.norm(2, 1, /*keepdim=*/true).clamp_min(1e-12);
  return net->forward(torch::cat({xs / r, (u / u_scale_t) / r, r}, 1)).squeeze(1);
}

// ---- Policy ----
Policy::Policy() = default;
Policy::~Policy() = default;
Policy::Policy(const Policy&) = default;
Policy& Policy::operator=(const Policy&) = default;

int Policy::state_dim() const { return static_cast<int>(impl_->x_scale.size()); }
int Policy::action_dim() const { return static_cast<int>(impl_->u_max.size()); }
Eigen::VectorXd Policy::action_bound() const { return impl_->u_max; }

Eigen::MatrixXd Policy::ActBatch(const Eigen::MatrixXd& x) const {
  CWP_CHECK(impl_ != nullptr);
  CWP_THROW_IF(x.cols() != state_dim(), "policy expects states of dimension ", state_dim(),
               ", got ", x.cols());
  torch::NoGradGuard no_grad;
  return TensorToEigen(impl_->Forward(EigenToTensor(x)));
}

Eigen::VectorXd Policy::Act(const Eigen::VectorXd& x) const {
  return ActBatch(x.transpose()).row(0).transpose();
}

Controller Policy::AsController() const {
  Policy copy = *this;
  return [copy](const Eigen::VectorXd& x) { return copy.Act(x); };
}

void Policy::Save(const fs::path& dir) const {
  SaveModule(impl_->net, dir / "policy.pt");
  json j;
  j["format"] = "cwp-policy-1";
  j["state_dim"] = state_dim();
  j["action_dim"] = action_dim();
  j["hidden"] = impl_->hidden;
  j["layers"] = impl_->layers;
  j["x_scale"] = ToVector(impl_->x_scale);
  j["u_max"] = ToVector(impl_->u_max);
  j["parametrization"] = "u = u_max * tanh(N(x / x_scale) - N(0))";
  WriteFileAtomic(dir / "policy.json", j.dump(2) + "\n");
}

Policy Policy::Load(const fs::path& dir) {
  const fs::path meta = dir / "policy.json";
  CWP_THROW_IF(!fs::exists(meta), meta.string(), ": no such file (is ", dir.string(),
               " a policy directory written by cwp learn / cwp example?)");
  json j;
  try {
    j = json::parse(ReadFile(meta));
  } catch (const json::exception& e) {
    throw Error(internal::Concat(meta.string(), ": invalid JSON: ", e.what()));
  }
  CWP_THROW_IF(j.value("format", "") != "cwp-policy-1", meta.string(),
               ": unknown format, expected \"cwp-policy-1\"");
  auto impl = std::make_shared<Impl>();
  impl->hidden = j.value("hidden", 0);
  impl->layers = j.value("layers", 0);
  impl->x_scale = FromJson(j, "x_scale", meta);
  impl->u_max = FromJson(j, "u_max", meta);
  const int n = j.value("state_dim", 0), m = j.value("action_dim", 0);
  CWP_THROW_IF(n < 1 || m < 1 || impl->x_scale.size() != n || impl->u_max.size() != m ||
                   impl->hidden < 1 || impl->layers < 2,
               meta.string(), ": inconsistent shapes (state_dim=", n, ", action_dim=", m,
               ", x_scale has ", impl->x_scale.size(), ", u_max has ", impl->u_max.size(), ")");
  impl->net = Mlp(n, impl->hidden, m, impl->layers);
  LoadModule(impl->net, dir / "policy.pt");
  impl->net->eval();
  impl->MakeTensors();
  Policy p;
  p.impl_ = impl;
  return p;
}

// ---- DFunction ----
DFunction::DFunction() = default;
DFunction::~DFunction() = default;

Eigen::VectorXd DFunction::Evaluate(const Eigen::MatrixXd& x, const Eigen::MatrixXd& u) const {
  CWP_CHECK(impl_ != nullptr);
  torch::NoGradGuard no_grad;
  const auto xt = EigenToTensor(x);
  const auto d = impl_->Normalized(xt, EigenToTensor(u)) * (xt * xt).sum(1) * impl_->y_scale;
  return TensorToEigen(d).col(0);
}

void DFunction::Save(const fs::path& dir) const {
  SaveModule(impl_->net, dir / "dfunction.pt");
  json j;
  j["format"] = "cwp-dfunction-1";
  j["hidden"] = impl_->hidden;
  j["layers"] = impl_->layers;
  j["x_scale"] = ToVector(impl_->x_scale);
  j["u_scale"] = ToVector(impl_->u_scale);
  j["y_scale"] = impl_->y_scale;
  j["parametrization"] =
      "D(x,u) = |x|^2 * y_scale * N([xs/|xs|, (u/u_scale)/|xs|, |xs|]), xs = x/x_scale";
  WriteFileAtomic(dir / "dfunction.json", j.dump(2) + "\n");
}

}  // namespace cwp
