#pragma once
// Image features by deep metric learning (the paper's appendix "Details
// of Feature Extraction", after Felton et al., ICRA 2023). Torch-free header.
//
// Two encoders share a latent space R^d (d = 32): psi maps a gray camera frame to
// s(I), phi maps a position r in W [m] to phi(r). Training makes latent distances
// copy position distances (in metres): for pairs (j, k) of samples,
//   L_S = L_phi + L_psi + L_phi,psi
//   L_phi     = MSE(|r_j - r_k|,            |phi(r_j) - phi(r_k)|)
//   L_psi     = MSE(|psi(I_j) - phi(r_k)|,  |phi(r_j) - phi(r_k)|)
//   L_phi,psi = MSE(|psi(I_j) - psi(I_k)|,  |phi(r_j) - phi(r_k)|)
// so the controller can servo on e = s(I) - s(I*) with |e| ~ |r - r*| [m].
//
// Image preprocessing (Encode): the frame is area-resized to the input size if it
// differs, scaled to [0, 1] and normalized as (x - 0.5) / 0.25. Positions enter
// phi as (r - position_offset) / position_scale (per axis, from the training data).
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "cwp/core/distributed_options.h"
#include "cwp/core/error.h"
#include "cwp/core/image.h"
#include "cwp/core/options_table.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/vision/fused_encoder.h"

namespace cwp {

class JobChannel;  // cwp/learn/job_channel.h

struct EncoderOptions {
  int input_width = 64;   ///< [px]
  int input_height = 48;  ///< [px]
  /// ResNet-18 channel multiplier (1 = the paper's full width; Felton's code
  /// defaults to 0.5). 0.375 was chosen for the batch-1 latency (README's
  /// encoder_bench table) at a held-out Spearman of 0.980 against 0.982 at 0.5
  /// (docs/encoder.md).
  double width_multiplier = 0.375;
  int latent_dim = 32;
  int position_hidden = 128;  ///< phi's hidden width
  int position_layers = 4;    ///< phi's layers (ReLU after each hidden layer)
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

/// psi and phi with their normalization; copies share the networks.
class ImageEncoder {
 public:
  /// Fresh networks, initialized from `seed`.
  ImageEncoder(const EncoderOptions& options, std::uint64_t seed);
  /// Reads DIR/encoder.pt and DIR/encoder.json (written by Save or training).
  /// Throws cwp::Error naming the file when missing, corrupted or inconsistent.
  static ImageEncoder Load(const std::filesystem::path& dir);
  /// Writes DIR/encoder.pt and DIR/encoder.json atomically (the JSON records the
  /// options, normalization, a checksum of the .pt file and `extra`).
  void Save(const std::filesystem::path& dir, const std::string& extra_json = "{}") const;

  /// s(I) = psi(I): (d). Thread-safe.
  Eigen::VectorXd Encode(const GrayImage& image) const;
  /// psi as one fused oneDNN chain for frames one at a time (the control step):
  /// the same network, equal to Encode to float rounding. Built in ~10 ms.
  FusedEncoder MakeFused() const;
  /// Writes psi as TorchScript to `path` (atomically): forward(x) maps gray levels
  /// x (N, 1, H, W) in [0, 255] at the input size to (N, d), the folded network of
  /// MakeFused, so that PyTorch (torch.jit.load) encodes frames without cwp.
  void SaveTorchScript(const std::filesystem::path& path) const;
  /// Rows psi(I_i): (N x d), evaluated in batches of `batch`.
  Eigen::MatrixXd EncodeBatch(const std::vector<GrayImage>& images, int batch = 256) const;
  /// phi(r) for r in W [m]: (d).
  Eigen::VectorXd EmbedPosition(const Eigen::Vector3d& r_W) const;
  /// Rows phi(r_i): (N x d).
  Eigen::MatrixXd EmbedPositions(const std::vector<Eigen::Vector3d>& r_W) const;
  /// The latent interaction matrix L = d phi(r) / d r at r [1/m... latent per m],
  /// (d x 3), by autograd.
  Eigen::MatrixXd PositionJacobian(const Eigen::Vector3d& r_W) const;

  const EncoderOptions& options() const;
  Eigen::Vector3d position_offset() const;  ///< [m]
  Eigen::Vector3d position_scale() const;   ///< [m]
  void SetPositionNormalization(const Eigen::Vector3d& offset, const Eigen::Vector3d& scale);
  /// Number of trainable parameters of psi and of phi.
  long num_image_parameters() const;
  long num_position_parameters() const;

  struct Impl;
  const std::shared_ptr<Impl>& impl() const { return impl_; }

 private:
  explicit ImageEncoder(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

struct EncoderTrainOptions {
  EncoderOptions encoder;
  int epochs = 12;
  /// Samples per step: `batch_size` (1 - near_fraction) anchors drawn without
  /// replacement from the shuffled training frames, each with
  /// near_fraction / (1 - near_fraction) partners from its own trajectory within
  /// near_window_frames frames, so the B^2 pairs mix near and far ones.
  int batch_size = 64;
  double near_fraction = 0.5;
  int near_window_frames = 10;
  double learning_rate = 1e-3;  ///< Adam
  double weight_decay = 1e-5;
  /// Cosine decay of the learning rate to this fraction over the epochs.
  double final_learning_rate_fraction = 0.05;
  double validation_fraction = 0.15;  ///< of trajectories, held out
  int frame_stride =
      3;  ///< use every n-th frame of each trajectory (30 Hz frames are 1-2 cm apart)
  // Augmentations of psi's input (invariance to them), per image:
  double augment_brightness = 25.0;        ///< uniform offset in [-b, b] gray levels
  double augment_contrast = 0.25;          ///< gain uniform in [1 - c, 1 + c]
  double augment_noise = 6.0;              ///< Gaussian noise std uniform in [0, n] gray levels
  double augment_erase_probability = 0.4;  ///< one random rectangle, 10-40% of each side
  std::uint64_t seed = 1;
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

/// The declarations of the encoder's fields (the "encoder" section of a
/// train-encoder config and the "options" of encoder.json) and of the training
/// fields (the "training" section), core/options_table.h; Validate() checks them.
const OptionsTable<EncoderOptions>& EncoderOptionsTable();
const OptionsTable<EncoderTrainOptions>& EncoderTrainingTable();
/// The whole training configuration as outputs record it: {"encoder": {...},
/// every training field}.
nlohmann::json EncoderTrainOptionsJson(const EncoderTrainOptions& o);
/// A train-encoder config {"encoder": {...}, "training": {...}} (each optional);
/// `file` names it in errors. Does not validate cross-field constraints.
EncoderTrainOptions EncoderTrainOptionsFromConfig(const nlohmann::json& config,
                                                  const std::string& file);

/// Latent-geometry quality on held-out images.
struct EncoderQuality {
  int images = 0;            ///< query (held-out) images
  int reference_images = 0;  ///< retrieval database (training images)
  long pairs = 0;            ///< pairs for the correlations
  double pearson = 0;        ///< corr(|psi_j - psi_k|, |r_j - r_k|)
  double spearman = 0;
  double nn_median_cm = 0;  ///< |r_q - r_nn|, nn = the reference image nearest in latent space
  double nn_mean_cm = 0;
  double nn_p90_cm = 0;
  double nn_floor_median_cm =
      0;                    ///< the same with the position-nearest reference (the data's spacing)
  double match_median = 0;  ///< |psi(I) - phi(r)| for matching pairs [latent ~ m]
  double match_mean = 0;
};

struct EncoderEpochStats {
  int epoch = 0;  ///< 1-based
  double train_loss = 0, train_phi = 0, train_psi = 0, train_cross = 0;
  double val_loss = 0, val_phi = 0, val_psi = 0, val_cross = 0;
  double learning_rate = 0;
  double wall_s = 0;  ///< this epoch's time
};

struct EncoderTrainProgress {
  int epoch = 0, epochs = 0;  ///< 1-based epoch in progress
  int step = 0, steps = 0;    ///< within the epoch
  double loss = 0;            ///< running mean of this epoch's training loss
  double elapsed_s = 0, eta_s = 0;
};
/// Called after every step; return false to interrupt (after the last checkpoint).
using EncoderProgressFn = std::function<bool(const EncoderTrainProgress&)>;

struct EncoderTrainSummary {
  std::vector<EncoderEpochStats> history;  ///< every epoch, also those before a resume
  int resumed_from_epoch = 0;              ///< 0: fresh start
  bool interrupted = false;                ///< stopped by the progress callback
  int train_images = 0, val_images = 0;
  std::vector<int> val_trajectories;
  EncoderQuality quality;  ///< on the validation images (after the last epoch)
  double wall_time_s = 0;  ///< this call
};

/// What TrainEncoder throws when `resume` finds no checkpoint it can continue
/// (missing, corrupted, or made with other options or data); every other
/// failure is a plain cwp::Error (an interruption is not a failure: it returns
/// with `interrupted` set).
class EncoderCheckpointError : public Error {
 public:
  using Error::Error;
};

/// Trains psi and phi on `data` (which must carry images and r*). Writes into DIR:
/// checkpoint-EPOCH.pt + checkpoint.json after every epoch (networks, optimizer,
/// epoch, history, options; the JSON names the weights with their SHA-256), and when training
/// completes encoder.pt + encoder.json (ImageEncoder::Save). With `resume`, starts
/// from DIR's checkpoint (refused with cwp::Error if it is missing, corrupted, or
/// made with other options or data); every epoch's randomness derives from
/// (seed, epoch), so an interrupted and resumed run equals an uninterrupted one.
///
/// With `distributed` of several processes, each process runs this with the same
/// data and options: every step's batch is drawn alike on all of them, each runs
/// psi on its shard of the batch, the loss is computed on every row (the shards'
/// codes are exchanged) and psi's gradients are summed before each Adam step, so
/// the processes hold the same networks throughout; BatchNorm normalizes over the
/// whole batch (SyncBatchNorm), so the result is the one-process run's to float
/// rounding (docs/distributed.md). Rank 0 alone validates and writes DIR;
/// `resume` is refused.
/// `job`, when given, is the job's channel (cwp run holds one for all its
/// stages) and replaces a group of this training's own; `distributed` still
/// says how BatchNorm is shared.
///
/// Memory: the frames are read one trajectory at a time through `frames` (a
/// FlightFrameReader reads them from the file) and only every
/// `frame_stride`-th is kept, as 1 byte a pixel at the input size, with the
/// images of the held-out frames and of at most ~4000 training frames (the
/// retrieval reference); `data` needs no images then (FrameImages::kNone).
EncoderTrainSummary TrainEncoder(const EncoderTrainOptions& options, const FlightDataset& data,
                                 const TrajectoryFrames& frames, const std::filesystem::path& dir,
                                 bool resume, const EncoderProgressFn& progress = {},
                                 const DistributedOptions& distributed = {},
                                 const JobChannel* job = nullptr);
/// The same with the frames `data` holds (FramesInMemory).
EncoderTrainSummary TrainEncoder(const EncoderTrainOptions& options, const FlightDataset& data,
                                 const std::filesystem::path& dir, bool resume,
                                 const EncoderProgressFn& progress = {},
                                 const DistributedOptions& distributed = {},
                                 const JobChannel* job = nullptr);

/// Quality of `encoder` with `query` images/positions against the `reference`
/// set (retrieval); correlations over up to max_pairs random query pairs (seeded).
EncoderQuality MeasureEncoderQuality(const ImageEncoder& encoder,
                                     const std::vector<GrayImage>& query,
                                     const std::vector<Eigen::Vector3d>& query_r,
                                     const std::vector<GrayImage>& reference,
                                     const std::vector<Eigen::Vector3d>& reference_r,
                                     std::uint64_t seed, long max_pairs = 20000);

/// Pearson and Spearman (average ranks for ties) correlation of two samples.
double PearsonCorrelation(const std::vector<double>& a, const std::vector<double>& b);
double SpearmanCorrelation(const std::vector<double>& a, const std::vector<double>& b);

/// The validation trajectories TrainEncoder holds out for (options, data size).
std::vector<int> ValidationTrajectories(int num_trajectories, double fraction, std::uint64_t seed);

}  // namespace cwp
