#include "cwp/vision/encoder.h"

#include <c10/core/InferenceMode.h>
#include <torch/autograd.h>
#include <torch/utils.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/image_resize.h"
#include "cwp/core/json_seal.h"
#include "cwp/core/json_strict.h"
#include "cwp/learn/mlp.h"
#include "cwp/vision/encoder_impl.h"
#include "cwp/vision/encoder_metadata.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

torch::Tensor ImageEncoder::Impl::NormalizePositions(const std::vector<Eigen::Vector3d>& r) const {
  torch::Tensor t = torch::empty({static_cast<long>(r.size()), 3}, torch::kFloat32);
  auto a = t.accessor<float, 2>();
  for (size_t i = 0; i < r.size(); ++i)
    for (int k = 0; k < 3; ++k) a[i][k] = static_cast<float>((r[i](k) - offset(k)) / scale(k));
  return t;
}

void ImageEncoder::Impl::Write(torch::serialize::OutputArchive& archive) const {
  torch::serialize::OutputArchive psi_ar, phi_ar;
  psi->save(psi_ar);
  phi->save(phi_ar);
  archive.write("psi", psi_ar);
  archive.write("phi", phi_ar);
  torch::Tensor norm = torch::empty({2, 3}, torch::kFloat64);
  for (int k = 0; k < 3; ++k) {
    norm[0][k] = offset(k);
    norm[1][k] = scale(k);
  }
  archive.write("position_normalization", norm);
}

void ImageEncoder::Impl::Read(torch::serialize::InputArchive& archive) {
  torch::serialize::InputArchive psi_ar, phi_ar;
  archive.read("psi", psi_ar);
  archive.read("phi", phi_ar);
  psi->load(psi_ar);
  phi->load(phi_ar);
  torch::Tensor norm;
  archive.read("position_normalization", norm);
  CWP_THROW_IF(norm.dim() != 2 || norm.size(0) != 2 || norm.size(1) != 3,
               "encoder archive: position_normalization must be 2x3");
  norm = norm.to(torch::kFloat64);
  for (int k = 0; k < 3; ++k) {
    offset(k) = norm[0][k].item<double>();
    scale(k) = norm[1][k].item<double>();
  }
}

torch::Tensor ImagesToUnitTensor(const std::vector<GrayImage>& images, int width, int height) {
  torch::Tensor t =
      torch::empty({static_cast<long>(images.size()), 1, height, width}, torch::kFloat32);
  float* out = t.data_ptr<float>();
  const size_t plane = static_cast<size_t>(width) * height;
  for (size_t i = 0; i < images.size(); ++i) {
    CWP_THROW_IF(images[i].empty(), "encoder: empty image ", i);
    const GrayImage& g = (images[i].width == width && images[i].height == height)
                             ? images[i]
                             : ResizeArea(images[i], width, height);
    for (size_t p = 0; p < plane; ++p) out[i * plane + p] = g.pixels[p] * (1.0f / 255.0f);
  }
  return t;
}

torch::Tensor NormalizeImages(const torch::Tensor& unit) { return (unit - 0.5) * 4.0; }

void LoadArchive(torch::serialize::InputArchive& archive, const fs::path& path) {
  CWP_THROW_IF(!fs::exists(path), path.string(), ": no such file");
  try {
    archive.load_from(path.string());
  } catch (const std::exception& e) {
    std::string what = e.what();
    what = what.substr(0, what.find('\n'));
    throw Error(internal::Concat(path.string(), ": not a valid checkpoint (", what, ")"));
  }
}

std::string SaveArchive(torch::serialize::OutputArchive& archive, const fs::path& path,
                        FileSet& set) {
  return set.AddWith(path, [&](const fs::path& tmp) { archive.save_to(tmp.string()); });
}

namespace {
std::shared_ptr<ImageEncoder::Impl> MakeImpl(const EncoderOptions& options, std::uint64_t seed) {
  options.Validate();
  auto impl = std::make_shared<ImageEncoder::Impl>();
  impl->options = options;
  {
    const auto lock = LockGlobalGenerator();
    torch::manual_seed(seed);
    impl->psi = ResNetEncoder(options.width_multiplier, options.latent_dim);
    impl->phi =
        PositionEncoder(options.position_hidden, options.position_layers, options.latent_dim);
  }
  impl->psi->eval();
  impl->phi->eval();
  return impl;
}
}  // namespace

ImageEncoder::ImageEncoder(const EncoderOptions& options, std::uint64_t seed)
    : impl_(MakeImpl(options, seed)) {}
ImageEncoder::ImageEncoder(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}

ImageEncoder ImageEncoder::Load(const fs::path& dir) {
  const fs::path meta = dir / "encoder.json", weights = dir / "encoder.pt";
  CWP_THROW_IF(!fs::exists(meta), meta.string(), ": no such file (not an encoder directory?)");
  const std::string text = ReadJsonText(meta);
  const EncoderMetadata m = ParseEncoderMetadata(text, meta.string());
  const EncoderOptions& o = m.options;
  const json j = ParseJsonStrict(text, meta.string());
  CheckJsonSeal(j, meta);
  CWP_THROW_IF(!j.contains("sha256") || !j["sha256"].is_object() ||
                   !j["sha256"].contains("encoder.pt") || !j["sha256"]["encoder.pt"].is_string(),
               meta.string(), ": no sha256 of encoder.pt");
  CheckFileSha256(weights, j["sha256"]["encoder.pt"].get<std::string>(), meta);
  auto impl = MakeImpl(o, 0);
  torch::serialize::InputArchive ar;
  LoadArchive(ar, weights);
  try {
    impl->Read(ar);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    std::string what = e.what();
    throw Error(weights.string() + ": does not match the options in encoder.json (" +
                what.substr(0, what.find('\n')) + ")");
  }
  impl->psi->eval();
  impl->phi->eval();
  impl->psi->FuseBatchNorm();  // a loaded encoder is for inference
  return ImageEncoder(impl);
}

void ImageEncoder::Save(const fs::path& dir, const std::string& extra_json) const {
  EnsureDirectory(dir);
  torch::serialize::OutputArchive ar;
  impl_->Write(ar);
  // encoder.pt, then encoder.json holding its SHA-256, committed as one set.
  FileSet set;
  const std::string weights_sha256 = SaveArchive(ar, dir / "encoder.pt", set);
  json j = {{"format", "cwp-encoder"},
            {"schema_version", 2},  // 2: SHA-256 of encoder.pt and of this JSON (1: FNV-1a)
            {"options", EncoderOptionsTable().Write(impl_->options)},
            {"position_offset_m", {impl_->offset(0), impl_->offset(1), impl_->offset(2)}},
            {"position_scale_m", {impl_->scale(0), impl_->scale(1), impl_->scale(2)}},
            {"sha256", {{"encoder.pt", weights_sha256}}},
            {"extra", json::parse(extra_json)}};
  SealJson(j);
  set.Add(dir / "encoder.json", j.dump(1) + "\n");
  set.Commit();
}

Eigen::MatrixXd ImageEncoder::EncodeBatch(const std::vector<GrayImage>& images, int batch) const {
  CWP_THROW_IF(batch < 1, "encoder: batch must be >= 1");
  c10::InferenceMode inference;  // no autograd bookkeeping at all (cheaper than NoGradGuard)
  Eigen::MatrixXd out(static_cast<Eigen::Index>(images.size()), impl_->options.latent_dim);
  for (size_t b = 0; b < images.size(); b += batch) {
    const size_t e = std::min(images.size(), b + batch);
    std::vector<GrayImage> chunk(images.begin() + b, images.begin() + e);
    const torch::Tensor x = NormalizeImages(
        ImagesToUnitTensor(chunk, impl_->options.input_width, impl_->options.input_height));
    const torch::Tensor y = impl_->psi->forward(x).to(torch::kFloat64).contiguous();
    const double* p = y.data_ptr<double>();
    for (size_t i = 0; i < e - b; ++i)
      for (int k = 0; k < impl_->options.latent_dim; ++k)
        out(static_cast<Eigen::Index>(b + i), k) = p[i * impl_->options.latent_dim + k];
  }
  return out;
}

Eigen::VectorXd ImageEncoder::Encode(const GrayImage& image) const {
  return EncodeBatch({image}, 1).row(0).transpose();
}

FusedEncoder ImageEncoder::MakeFused() const {
  return FusedEncoder(
      impl_->psi->FoldedLayers(impl_->options.input_width, impl_->options.input_height));
}

Eigen::MatrixXd ImageEncoder::EmbedPositions(const std::vector<Eigen::Vector3d>& r_W) const {
  torch::NoGradGuard no_grad;
  const torch::Tensor y =
      impl_->phi->forward(impl_->NormalizePositions(r_W)).to(torch::kFloat64).contiguous();
  Eigen::MatrixXd out(static_cast<Eigen::Index>(r_W.size()), impl_->options.latent_dim);
  const double* p = y.data_ptr<double>();
  for (Eigen::Index i = 0; i < out.rows(); ++i)
    for (Eigen::Index k = 0; k < out.cols(); ++k) out(i, k) = p[i * out.cols() + k];
  return out;
}

Eigen::VectorXd ImageEncoder::EmbedPosition(const Eigen::Vector3d& r_W) const {
  return EmbedPositions({r_W}).row(0).transpose();
}

Eigen::MatrixXd ImageEncoder::PositionJacobian(const Eigen::Vector3d& r_W) const {
  // d phi / d r = (d phi / d r_n) diag(1 / scale); rows by one backward pass each.
  torch::Tensor rn = impl_->NormalizePositions({r_W}).requires_grad_(true);
  const torch::Tensor y = impl_->phi->forward(rn);
  const int d = impl_->options.latent_dim;
  Eigen::MatrixXd L(d, 3);
  for (int i = 0; i < d; ++i) {
    const torch::Tensor g = torch::autograd::grad({y[0][i]}, {rn}, {}, /*retain_graph=*/true)[0];
    for (int k = 0; k < 3; ++k) L(i, k) = g[0][k].item<double>() / impl_->scale(k);
  }
  return L;
}

const EncoderOptions& ImageEncoder::options() const { return impl_->options; }
Eigen::Vector3d ImageEncoder::position_offset() const { return impl_->offset; }
Eigen::Vector3d ImageEncoder::position_scale() const { return impl_->scale; }
void ImageEncoder::SetPositionNormalization(const Eigen::Vector3d& offset,
                                            const Eigen::Vector3d& scale) {
  CWP_THROW_IF(!offset.allFinite() || !(scale.minCoeff() > 0) || !scale.allFinite(),
               "encoder: position normalization needs finite offset and positive scale");
  impl_->offset = offset;
  impl_->scale = scale;
}
long ImageEncoder::num_image_parameters() const {
  long n = 0;
  for (const auto& p : impl_->psi->parameters()) n += p.numel();
  return n;
}
long ImageEncoder::num_position_parameters() const {
  long n = 0;
  for (const auto& p : impl_->phi->parameters()) n += p.numel();
  return n;
}

}  // namespace cwp
