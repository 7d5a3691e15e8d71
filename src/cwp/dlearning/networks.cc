#include "cwp/dlearning/networks.h"

#include <torch/serialize.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/json_seal.h"
#include "cwp/core/json_strict.h"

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
  CWP_THROW_IF(!j.contains(key) || !j[key].is_array(), file.string(), ": missing array '", key,
               "'");
  const json& a = j[key];
  Eigen::VectorXd v(static_cast<Eigen::Index>(a.size()));
  for (std::size_t i = 0; i < a.size(); ++i)
    v(static_cast<Eigen::Index>(i)) =
        JsonNumber(a[i], file.string() + ": " + key + "[" + std::to_string(i) + "]");
  return v;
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

std::string SaveModule(const Mlp& net, const fs::path& path, FileSet& set) {
  return set.AddWith(path, [&](const fs::path& tmp) { torch::save(net, tmp.string()); });
}
Eigen::VectorXd RmsPerColumn(const Eigen::MatrixXd& a) {
  Eigen::VectorXd s = (a.array().square().colwise().mean()).sqrt().transpose();
  const double floor = std::max(1e-12, 1e-9 * s.maxCoeff());
  return s.cwiseMax(floor);
}

void Policy::Impl::MakeTensors() {
  x_scale_t = RowTensor(x_scale);
  u_max_t = RowTensor(u_max);
  if (linear.rows() != u_max.size() || linear.cols() != x_scale.size())
    linear = Eigen::MatrixXd::Zero(u_max.size(), x_scale.size());
  linear_t = EigenToTensor(linear.transpose() * u_max.cwiseInverse().asDiagonal());
}

void Policy::Impl::SyncLinear() {
  linear = (TensorToEigen(linear_t) * u_max.asDiagonal()).transpose();
}

torch::Tensor Policy::Impl::Forward(const torch::Tensor& x) const {
  return u_max_t * torch::tanh(PreActivation(x));
}

torch::Tensor Policy::Impl::PreActivation(const torch::Tensor& x) const {
  const auto xs = x / x_scale_t;
  torch::Tensor residual;
  if (homogeneous) {
    const auto r = xs.norm(2, 1, /*keepdim=*/true);
    residual = r * net->forward(xs / r.clamp_min(1e-12));
  } else {
    residual = net->forward(xs) - net->forward(torch::zeros({1, x.size(1)}, torch::kFloat64));
  }
  return torch::matmul(x, linear_t) + residual;
}

std::shared_ptr<Policy::Impl> Policy::Impl::Clone() const {
  auto c = std::make_shared<Impl>(*this);
  c->net = CloneMlp(net);
  c->MakeTensors();  // own tensors (linear_t may be trained)
  return c;
}

void DFunction::Impl::MakeTensors() {
  Q_t = EigenToTensor(d.Q);
  R_t = EigenToTensor(d.R);
  P_t = EigenToTensor(P);
}

torch::Tensor DFunction::Impl::Forward(const torch::Tensor& x, const torch::Tensor& u) const {
  return (torch::matmul(x, Q_t) * x).sum(1) + 2.0 * (torch::matmul(x, R_t) * u).sum(1);
}

torch::Tensor DFunction::Impl::Denominator(const torch::Tensor& x) const {
  if (form == DecreaseForm::kRate) return (torch::matmul(x, P_t) * x).sum(1);
  return (x * x).sum(1);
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
  // policy.pt, then policy.json holding its SHA-256, committed as one set.
  FileSet set;
  const std::string weights_sha256 = SaveModule(impl_->net, dir / "policy.pt", set);
  const std::string script_sha256 =
      SavePolicyTorchScript(*impl_, dir / "policy_torchscript.pt", set);
  json j;
  j["format"] = impl_->homogeneous ? "cwp-policy-2" : "cwp-policy-1";
  j["schema_version"] = impl_->homogeneous ? 2 : 1;  // the format name's number (docs/schemas)
  j["state_dim"] = state_dim();
  j["action_dim"] = action_dim();
  j["hidden"] = impl_->hidden;
  j["layers"] = impl_->layers;
  j["x_scale"] = ToVector(impl_->x_scale);
  j["u_max"] = ToVector(impl_->u_max);
  json lin = json::array();
  for (int i = 0; i < impl_->linear.rows(); ++i)
    lin.push_back(ToVector(impl_->linear.row(i).transpose()));
  j["linear"] = lin;
  j["parametrization"] =
      impl_->homogeneous
          ? "u = u_max * tanh((L x) / u_max + |xs| N(xs / |xs|)), xs = x / x_scale, L = linear (m "
            "x n)"
          : "u = u_max * tanh((L x) / u_max + N(x / x_scale) - N(0)), L = linear (m x n)";
  j["torchscript"] = "policy_torchscript.pt: torch.jit.load(path)(x) -> u, the same policy";
  j["sha256"] = {{"policy.pt", weights_sha256}, {"policy_torchscript.pt", script_sha256}};
  SealJson(j);
  set.Add(dir / "policy.json", j.dump(2) + "\n");
  set.Commit();
}

Policy Policy::Load(const fs::path& dir) {
  const fs::path meta = dir / "policy.json";
  CWP_THROW_IF(!fs::exists(meta), meta.string(), ": no such file (is ", dir.string(),
               " a policy directory written by cwp learn / cwp example?)");
  const json j = ReadJsonFile(meta);
  CheckJsonSeal(j, meta);
  CWP_THROW_IF(!j.contains("sha256") || !j["sha256"].is_object() ||
                   !j["sha256"].contains("policy.pt") || !j["sha256"]["policy.pt"].is_string(),
               meta.string(), ": no sha256 of policy.pt");
  CheckFileSha256(dir / "policy.pt", j["sha256"]["policy.pt"].get<std::string>(), meta);
  const JsonObject top(j, meta.string(), "");
  const std::string format = top.Str("format", "");
  CWP_THROW_IF(format != "cwp-policy-1" && format != "cwp-policy-2", meta.string(),
               ": unknown format, expected \"cwp-policy-2\" (or -1)");
  auto impl = std::make_shared<Impl>();
  impl->homogeneous = format == "cwp-policy-2";
  // Widths are capped before the network is built from them (docs/inputs.md).
  impl->hidden = top.Int("hidden", 0, 1, kMaxNetworkWidth);
  impl->layers = top.Int("layers", 0, 2, kMaxNetworkLayers);
  impl->x_scale = FromJson(j, "x_scale", meta);
  impl->u_max = FromJson(j, "u_max", meta);
  const int n = top.Int("state_dim", 0, 1, kMaxNetworkWidth);
  const int m = top.Int("action_dim", 0, 1, kMaxNetworkWidth);
  CWP_THROW_IF(n < 1 || m < 1 || impl->x_scale.size() != n || impl->u_max.size() != m ||
                   impl->hidden < 1 || impl->layers < 2,
               meta.string(), ": inconsistent shapes (state_dim=", n, ", action_dim=", m,
               ", x_scale has ", impl->x_scale.size(), ", u_max has ", impl->u_max.size(), ")");
  impl->linear = Eigen::MatrixXd::Zero(m, n);
  if (j.contains("linear")) {
    const json& L = j["linear"];
    CWP_THROW_IF(!L.is_array() || static_cast<int>(L.size()) != m, meta.string(),
                 ": 'linear' must have ", m, " rows");
    for (int i = 0; i < m; ++i) {
      CWP_THROW_IF(!L[i].is_array() || static_cast<int>(L[i].size()) != n, meta.string(),
                   ": 'linear' row ", i + 1, " must have ", n, " numbers");
      for (int k = 0; k < n; ++k) {
        CWP_THROW_IF(!L[i][k].is_number(), meta.string(), ": 'linear' has a non-number");
        impl->linear(i, k) = L[i][k].get<double>();
        CWP_THROW_IF(!std::isfinite(impl->linear(i, k)), meta.string(),
                     ": 'linear' has a non-finite entry");
      }
    }
  }
  {
    const auto lock = LockGlobalGenerator();  // the layers draw before they are loaded
    impl->net = Mlp(n, impl->hidden, m, impl->layers);
  }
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
  return impl_->d.Evaluate(x, u);
}
const QuadraticDFunction& DFunction::basis() const {
  CWP_CHECK(impl_ != nullptr);
  return impl_->d;
}
const Eigen::MatrixXd& DFunction::P() const {
  CWP_CHECK(impl_ != nullptr);
  return impl_->P;
}

namespace {
json MatrixJson(const Eigen::MatrixXd& M) {
  json rows = json::array();
  for (int i = 0; i < M.rows(); ++i) rows.push_back(ToVector(M.row(i).transpose()));
  return rows;
}
Eigen::MatrixXd MatrixFromJson(const json& j, const std::string& key, int rows, int cols,
                               const fs::path& file) {
  CWP_THROW_IF(!j.contains(key) || !j[key].is_array() || static_cast<int>(j[key].size()) != rows,
               file.string(), ": '", key, "' must be a list of ", rows, " rows");
  Eigen::MatrixXd M(rows, cols);
  for (int i = 0; i < rows; ++i) {
    const json& r = j[key][i];
    CWP_THROW_IF(!r.is_array() || static_cast<int>(r.size()) != cols, file.string(), ": '", key,
                 "' row ", i + 1, " must have ", cols, " numbers");
    for (int k = 0; k < cols; ++k) {
      CWP_THROW_IF(!r[k].is_number(), file.string(), ": '", key, "' row ", i + 1, " entry ", k + 1,
                   " is not a number");
      M(i, k) = r[k].get<double>();
      CWP_THROW_IF(!std::isfinite(M(i, k)), file.string(), ": '", key, "' has a non-finite entry");
    }
  }
  return M;
}
}  // namespace

void DFunction::Save(const fs::path& dir) const {
  CWP_CHECK(impl_ != nullptr);
  json j;
  j["format"] = "cwp-dfunction-2";
  j["schema_version"] = 2;  // the format name's number (docs/schemas)
  j["state_dim"] = impl_->d.Q.rows();
  j["action_dim"] = impl_->d.R.cols();
  j["form"] = DecreaseFormName(impl_->form);
  j["parametrization"] = "D(x,u) = x'Qx + 2x'Ru, the derivative of V(x) = x'Px along the data";
  j["Q"] = MatrixJson(impl_->d.Q);
  j["R"] = MatrixJson(impl_->d.R);
  j["P"] = MatrixJson(impl_->P);
  SealJson(j);  // the matrices are the model: their SHA-256 is checked on load
  WriteFileAtomic(dir / "dfunction.json", j.dump(2) + "\n");
}

DFunction DFunction::Load(const fs::path& dir) {
  const fs::path meta = dir / "dfunction.json";
  CWP_THROW_IF(!fs::exists(meta), meta.string(), ": no such file (is ", dir.string(),
               " a directory written by cwp learn?)");
  const json j = ReadJsonFile(meta);
  CheckJsonSeal(j, meta);
  const JsonObject top(j, meta.string(), "");
  CWP_THROW_IF(top.Str("format", "") != "cwp-dfunction-2", meta.string(),
               ": unknown format, expected \"cwp-dfunction-2\"");
  const int n = top.Int("state_dim", 0, 1, kMaxNetworkWidth);
  const int m = top.Int("action_dim", 0, 1, kMaxNetworkWidth);
  CWP_THROW_IF(n < 1 || m < 1, meta.string(), ": state_dim and action_dim must be >= 1");
  auto impl = std::make_shared<Impl>();
  impl->form = ParseDecreaseForm(top.Str("form", "norm"));
  impl->d.Q = MatrixFromJson(j, "Q", n, n, meta);
  impl->d.R = MatrixFromJson(j, "R", n, m, meta);
  impl->P = MatrixFromJson(j, "P", n, n, meta);
  impl->MakeTensors();
  DFunction d;
  d.impl_ = impl;
  return d;
}

}  // namespace cwp
