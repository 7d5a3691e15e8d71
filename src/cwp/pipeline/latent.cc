#include "cwp/pipeline/latent.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "cwp/core/error.h"
#include "cwp/core/image_resize.h"
#include "cwp/learn/threads.h"

namespace cwp {

Dataset BuildLatentDataset(const ImageEncoder& encoder, const FlightDataset& data,
                           const Eigen::VectorXd& s_star, int stride,
                           const std::function<void(int done, int total)>& progress) {
  return BuildLatentDataset(encoder, data, FramesInMemory(data), s_star, stride, progress);
}

Dataset BuildLatentDataset(const ImageEncoder& encoder, const FlightDataset& data,
                           const TrajectoryFrames& frames, const Eigen::VectorXd& s_star,
                           int stride, const std::function<void(int done, int total)>& progress) {
  const int d = encoder.options().latent_dim;
  CWP_THROW_IF(s_star.size() != d, "latent dataset: s* has ", s_star.size(),
               " entries, the encoder ", d);
  CWP_THROW_IF(stride < 1, "latent dataset: stride must be >= 1, got ", stride);
  Dataset out;
  out.n = d;
  out.m = 3;
  for (size_t k = 0; k < data.trajectories.size(); ++k) {
    const FlightTrajectory& tr = data.trajectories[k];
    const std::vector<GrayImage> images = frames(static_cast<int>(k), stride);
    std::vector<int> rows;
    for (int i = 0; i < tr.size(); i += stride) rows.push_back(i);
    CWP_THROW_IF(images.size() != rows.size(), "latent dataset: trajectory ", k, " (", tr.label,
                 ") has ", tr.size(), " frames in the data but ", images.size(),
                 " images at stride ", stride, " (frames of another data set?)");
    const int total = static_cast<int>(data.trajectories.size());
    if (rows.size() < 2) {
      if (progress) progress(static_cast<int>(k) + 1, total);
      continue;
    }
    const Eigen::MatrixXd s = encoder.EncodeBatch(images);
    Trajectory t;
    t.label = tr.label;
    t.t.resize(static_cast<Eigen::Index>(rows.size()));
    t.x = s.rowwise() - s_star.transpose();
    t.u.resize(static_cast<Eigen::Index>(rows.size()), 3);
    for (size_t j = 0; j < rows.size(); ++j) {
      t.t(static_cast<Eigen::Index>(j)) = tr.t(rows[j]);
      t.u.row(static_cast<Eigen::Index>(j)) = tr.v_cmd.row(rows[j]);
    }
    out.trajectories.push_back(std::move(t));
    if (progress) progress(static_cast<int>(k) + 1, total);
  }
  out.Validate("latent dataset");
  return out;
}

LatentSampling DeriveLatentSampling(const Dataset& frame_rate, double snr, int max_stride) {
  CWP_THROW_IF(!(snr > 0.0), "latent sampling: snr must be > 0, got ", snr);
  CWP_THROW_IF(max_stride < 1, "latent sampling: max_stride must be >= 1, got ", max_stride);
  LatentSampling out;
  out.snr = snr;
  const int n = frame_rate.n;
  double ss = 0.0;
  long count = 0;
  std::vector<double> dts;
  for (const auto& tr : frame_rate.trajectories) {
    for (int i = 1; i + 1 < tr.size(); ++i) {
      ss += (tr.x.row(i + 1) - 2.0 * tr.x.row(i) + tr.x.row(i - 1)).squaredNorm();
      ++count;
    }
    for (int i = 0; i + 1 < tr.size(); ++i) dts.push_back(tr.t(i + 1) - tr.t(i));
  }
  CWP_THROW_IF(count == 0 || n < 1,
               "latent sampling: no trajectory has 3 frames to estimate the jitter from");
  std::nth_element(dts.begin(), dts.begin() + dts.size() / 2, dts.end());
  out.frame_period_s = dts[dts.size() / 2];
  out.frames = static_cast<int>(count);
  out.jitter_sigma = std::sqrt(ss / (6.0 * n * static_cast<double>(count)));
  out.floor = snr * out.jitter_sigma * std::sqrt(static_cast<double>(n));
  const double chord_noise = out.jitter_sigma * std::sqrt(2.0 * n);
  for (int s = 1; s <= max_stride; ++s) {
    std::vector<double> chords;
    for (const auto& tr : frame_rate.trajectories)
      for (int i = 0; i + s < tr.size(); ++i)
        if (tr.x.row(i).norm() > out.floor)
          chords.push_back((tr.x.row(i + s) - tr.x.row(i)).norm());
    if (chords.empty()) break;
    std::nth_element(chords.begin(), chords.begin() + chords.size() / 2, chords.end());
    out.stride = s;
    out.chord_median = chords[chords.size() / 2];
    if (out.chord_median >= snr * chord_noise) break;
  }
  return out;
}

Dataset SubsampleLatent(const Dataset& frame_rate, int stride) {
  CWP_THROW_IF(stride < 1, "latent dataset: stride must be >= 1, got ", stride);
  Dataset out;
  out.n = frame_rate.n;
  out.m = frame_rate.m;
  for (const auto& tr : frame_rate.trajectories) {
    std::vector<int> rows;
    for (int i = 0; i < tr.size(); i += stride) rows.push_back(i);
    if (rows.size() < 2) continue;
    Trajectory t;
    t.label = tr.label;
    const auto N = static_cast<Eigen::Index>(rows.size());
    t.t.resize(N);
    t.x.resize(N, out.n);
    t.u.resize(N, out.m);
    for (Eigen::Index j = 0; j < N; ++j) {
      const int i = rows[static_cast<size_t>(j)];
      t.t(j) = tr.t(i);
      t.x.row(j) = tr.x.row(i);
      const int end = std::min(i + stride, tr.size());
      t.u.row(j) = j + 1 < N ? Eigen::RowVectorXd(tr.u.middleRows(i, end - i).colwise().mean())
                             : Eigen::RowVectorXd(tr.u.row(i));
    }
    out.trajectories.push_back(std::move(t));
  }
  out.Validate("latent dataset");
  return out;
}

FlightBatch FlightBatchFromEvaluation(const EvaluationSummary& s, int latent_dim) {
  FlightBatch b;
  b.data.n = latent_dim;
  b.data.m = 3;
  for (const auto& r : s.runs) {
    Trajectory t;
    t.label = r.start_set + std::to_string(r.start_index);
    std::vector<const TrajectorySample*> kept;
    for (const auto& smp : r.trajectory) {
      if (smp.feature.size() == 0) continue;
      CWP_THROW_IF(smp.feature.size() != latent_dim, "flights: run ", r.index, " recorded a ",
                   smp.feature.size(), "-dimensional feature, expected ", latent_dim);
      kept.push_back(&smp);
    }
    if (kept.size() < 2) continue;
    const auto N = static_cast<Eigen::Index>(kept.size());
    t.t.resize(N);
    t.x.resize(N, latent_dim);
    t.u.resize(N, 3);
    for (Eigen::Index i = 0; i < N; ++i) {
      t.t(i) = kept[static_cast<size_t>(i)]->t;
      t.x.row(i) = kept[static_cast<size_t>(i)]->feature.transpose();
      t.u.row(i) = kept[static_cast<size_t>(i)]->v_cmd.transpose();
    }
    b.data.trajectories.push_back(std::move(t));
  }
  b.converged_fraction = s.overall.convergence_rate;
  b.median_settling_time_s = s.overall.median_time_to_converge_s;
  return b;
}

LatentImageController::LatentImageController(ImageEncoder encoder, Policy policy,
                                             Eigen::VectorXd s_star, const std::string& what)
    : encoder_(std::move(encoder)),
      fused_(std::make_shared<const FusedEncoder>(encoder_.MakeFused())),
      policy_(std::move(policy)),
      s_star_(std::move(s_star)) {
  const int n = encoder_.options().latent_dim;
  CWP_THROW_IF(policy_.state_dim() != n, what, ": the policy takes ", policy_.state_dim(),
               "-dimensional states, the encoder gives ", n);
  CWP_THROW_IF(policy_.action_dim() != 3, what, ": the policy gives ", policy_.action_dim(),
               " actions, a velocity command has 3");
  CWP_THROW_IF(s_star_.size() != n, what, ": s* has ", s_star_.size(), " components, the encoder ",
               "gives ", n);
}

LatentImageController LatentImageController::WithTarget(ImageEncoder encoder, Policy policy,
                                                        const GrayImage& target,
                                                        const std::string& what) {
  const int w = encoder.options().input_width, h = encoder.options().input_height;
  Eigen::VectorXd s_star =
      encoder.Encode(target.width == w && target.height == h ? target : ResizeArea(target, w, h));
  return LatentImageController(std::move(encoder), std::move(policy), std::move(s_star), what);
}

GrayImage LatentImageController::Learning(const GrayImage& frame) const {
  return frame.width == width() && frame.height == height() ? frame
                                                            : ResizeArea(frame, width(), height());
}

std::pair<Eigen::VectorXd, Eigen::Vector3d> LatentImageController::Act(
    const GrayImage& frame) const {
  return Act(frame, *fused_);
}

std::pair<Eigen::VectorXd, Eigen::Vector3d> LatentImageController::Act(
    const GrayImage& frame, const FusedEncoder& psi) const {
  const Eigen::VectorXd e = psi.Encode(frame) - s_star_;
  return {e, policy_.Act(e)};
}

ControllerFactory LatentImageController::AsControllerFactory() const {
  const LatentImageController self = *this;
  return [self]() -> VelocityController {
    auto psi = std::make_shared<const FusedEncoder>(self.encoder_.MakeFused());
    return [self, psi](const Observation& obs) -> Eigen::Vector3d {
      CWP_THROW_IF(obs.image.empty(), "latent controller: the observation has no image");
      auto [e, u] = self.Act(obs.image, *psi);
      if (obs.feature) *obs.feature = e;
      return u;
    };
  };
}

ControllerFactory MakeLatentPolicyController(const ImageEncoder& encoder, const Policy& policy,
                                             const Eigen::VectorXd& s_star) {
  return LatentImageController(encoder, policy, s_star).AsControllerFactory();
}

ControllerFactory OnOneThreadPerRun(ControllerFactory factory) {
  return [inner = std::move(factory)] {
    ConfigureThreads(1);
    return inner();
  };
}

}  // namespace cwp
