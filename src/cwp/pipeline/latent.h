#pragma once
// The latent-space view of a flight dataset and the image-feedback controller of
// the paper's section 4: the state the D-learning controller sees is
// e = s(I) - s(I*), the difference of the image encoder's codes of the current
// and the desired frame; its action is the velocity command u [m/s, W].
#include <Eigen/Core>
#include <functional>
#include <string>
#include <utility>

#include "cwp/core/dataset.h"
#include "cwp/core/image.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/vision/encoder.h"

namespace cwp {

/// One trajectory per flight: t_i, x_i = psi(I_i) - s_star (latent_dim), u_i =
/// v_cmd_i (3). Frames with index % stride != 0 are skipped (stride >= 1).
/// Throws cwp::Error if the data has no images or s_star has the wrong size.
/// `progress(done, total)`, when given, is called after each trajectory.
Dataset BuildLatentDataset(const ImageEncoder& encoder, const FlightDataset& data,
                           const Eigen::VectorXd& s_star, int stride = 1,
                           const std::function<void(int done, int total)>& progress = {});
/// The same with the frames read one trajectory at a time through `frames` (a
/// FlightFrameReader: one trajectory's frames in memory; `data` needs none).
Dataset BuildLatentDataset(const ImageEncoder& encoder, const FlightDataset& data,
                           const TrajectoryFrames& frames, const Eigen::VectorXd& s_star,
                           int stride = 1,
                           const std::function<void(int done, int total)>& progress = {});

/// How the latent dataset is sampled, derived from the data instead of set:
/// the encoder's frame-to-frame jitter sigma (per latent component, from second
/// differences at the frame rate: for white jitter var(e_{i+1} - 2e_i + e_{i-1}) =
/// 6 sigma^2, smooth motion adds little at 30 Hz), the noise floor on |e| and the
/// stride whose chord the jitter no longer dominates:
///   floor  = snr * sigma * sqrt(n)                       (|jitter| ~ sigma sqrt(n))
///   stride = the smallest s with median_i |e_{i+s} - e_i| >= snr * sigma * sqrt(2 n)
///            over the samples with |e_i| > floor (the chord's jitter is sigma sqrt(2n)).
struct LatentSampling {
  double snr = 3.0;             ///< signal-to-jitter ratio asked of |e| and of a chord
  double frame_period_s = 0.0;  ///< median time between frames [s]
  double jitter_sigma = 0.0;    ///< per-component jitter (latent units)
  double floor = 0.0;           ///< noise floor on |e|
  int stride = 1;               ///< frames per latent sample
  double chord_median = 0.0;    ///< median |e_{i+stride} - e_i| above the floor
  int frames = 0;               ///< frames the estimate used
};
/// Derives the sampling from a frame-rate latent dataset (stride 1). Throws
/// cwp::Error for fewer than 3 frames per trajectory everywhere. `max_stride`
/// caps the search (the stride that reaches the SNR or, if none, the cap).
LatentSampling DeriveLatentSampling(const Dataset& frame_rate, double snr = 3.0,
                                    int max_stride = 60);

/// Every `stride`-th frame of a frame-rate latent dataset, with u_i the mean of
/// the commands held over [i, i + stride) (the action that moved the chord; the
/// last sample of a trajectory keeps its own command).
Dataset SubsampleLatent(const Dataset& frame_rate, int stride);

/// The latent trajectories a latent controller recorded in an evaluation
/// (Observation::feature, stored every trajectory_stride steps): t, x = e,
/// u = v_cmd per recorded step, one trajectory per run ("<set><index>"); runs with
/// fewer than 2 recorded samples are left out. With the converged fraction and
/// the median time to converge of the runs: a FlightBatch for online D-learning.
/// Throws cwp::Error if a recorded feature is not latent_dim long.
FlightBatch FlightBatchFromEvaluation(const EvaluationSummary& s, int latent_dim);

/// u = c(psi(I) - s*): a latent-space policy closed through the camera, the one
/// learned image controller of the simulator's evaluation, `cwp fly` and `cwp
/// replay`. A frame of another size is area-resized to the encoder's input first.
/// psi runs as the encoder's fused oneDNN chain (ImageEncoder::MakeFused), equal
/// to ImageEncoder::Encode to float rounding: one chain for Act, one more for each
/// controller AsControllerFactory makes (flights in parallel do not share one).
class LatentImageController {
 public:
  /// Throws cwp::Error, prefixed by `what` (e.g. the directories it came from),
  /// when the policy's state dimension is not the encoder's latent dimension,
  /// it does not give a 3-D velocity, or s* has the wrong size.
  LatentImageController(ImageEncoder encoder, Policy policy, Eigen::VectorXd s_star,
                        const std::string& what = "latent controller");
  /// s* = psi(target), the code of the desired image.
  static LatentImageController WithTarget(ImageEncoder encoder, Policy policy,
                                          const GrayImage& target,
                                          const std::string& what = "latent controller");
  int width() const { return encoder_.options().input_width; }
  int height() const { return encoder_.options().input_height; }
  const ImageEncoder& encoder() const { return encoder_; }
  const Eigen::VectorXd& s_star() const { return s_star_; }
  /// `frame` at the encoder's input size (area resize when it differs).
  GrayImage Learning(const GrayImage& frame) const;
  /// e = psi(I) - s* and the command c(e) [m/s, W] of a frame of any size.
  std::pair<Eigen::VectorXd, Eigen::Vector3d> Act(const GrayImage& frame) const;
  /// The evaluation harness's form: reads only the observation's image (throws
  /// without one) and records e in Observation::feature.
  ControllerFactory AsControllerFactory() const;

 private:
  std::pair<Eigen::VectorXd, Eigen::Vector3d> Act(const GrayImage& frame,
                                                  const FusedEncoder& psi) const;

  ImageEncoder encoder_;
  std::shared_ptr<const FusedEncoder> fused_;
  Policy policy_;
  Eigen::VectorXd s_star_;
};

/// LatentImageController(encoder, policy, s_star).AsControllerFactory().
ControllerFactory MakeLatentPolicyController(const ImageEncoder& encoder, const Policy& policy,
                                             const Eigen::VectorXd& s_star);

/// `factory`, each of whose controllers is made after setting libtorch (and so
/// oneDNN's OpenMP) to one thread on the thread that will fly it. The
/// parallelism of flights is over runs (threads, processes); a batch-1 forward
/// split over threads is slower and sums in another order, so the results would
/// depend on the thread count. OpenMP's thread count is per calling thread, so
/// each run's thread sets it.
ControllerFactory OnOneThreadPerRun(ControllerFactory factory);

}  // namespace cwp
