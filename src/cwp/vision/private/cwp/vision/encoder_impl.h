#pragma once
// Internals of ImageEncoder shared by encoder.cc and train_encoder.cc (torch).
#include <torch/serialize/input-archive.h>
#include <torch/serialize/output-archive.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "cwp/core/file_util.h"
#include "cwp/vision/encoder.h"
#include "cwp/vision/encoder_nets.h"

namespace cwp {

struct ImageEncoder::Impl {
  EncoderOptions options;
  ResNetEncoder psi{nullptr};
  PositionEncoder phi{nullptr};
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();

  /// (N, 3) normalized positions from W positions [m].
  torch::Tensor NormalizePositions(const std::vector<Eigen::Vector3d>& r) const;
  void Write(torch::serialize::OutputArchive& archive) const;
  void Read(torch::serialize::InputArchive& archive);
};

/// (N, 1, H, W) float tensor of the images, area-resized to width x height,
/// in [0, 1] (not yet normalized).
torch::Tensor ImagesToUnitTensor(const std::vector<GrayImage>& images, int width, int height);
/// (x - 0.5) / 0.25, psi's input normalization.
torch::Tensor NormalizeImages(const torch::Tensor& unit);

/// Reads a torch archive, translating torch's errors into one-line cwp::Error.
void LoadArchive(torch::serialize::InputArchive& archive, const std::filesystem::path& path);
/// Stages an archive for `path` in `set` (a unique temporary name, fsynced;
/// renamed at set.Commit()) and returns the file's SHA-256.
std::string SaveArchive(torch::serialize::OutputArchive& archive, const std::filesystem::path& path,
                        FileSet& set);

}  // namespace cwp
