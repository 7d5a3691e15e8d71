#pragma once
// `cwp train-encoder`: metric learning of the image encoder on a
// flight dataset, with progress, checkpoints, resume, a report and figures.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cwp/vision/encoder.h"

namespace cwp {

class JobChannel;  // cwp/learn/job_channel.h

/// The options of a train-encoder config {"encoder": {...}, "training": {...}}
/// (unknown keys and wrong types refused, naming `path`).
EncoderTrainOptions EncoderOptionsFromJson(const nlohmann::json& config,
                                           const std::filesystem::path& path);

struct TrainEncoderCommand {
  std::filesystem::path data, out;
  std::filesystem::path config;  ///< optional JSON {"encoder": {...}, "training": {...}}
  bool resume = false;
  int epochs = 0;       ///< > 0 overrides the config
  long long seed = -1;  ///< >= 0 overrides the config
  int threads = 0;      ///< libtorch threads (0: all cores)
  bool quiet = false;
  /// Data-parallel training (docs/distributed.md): world_size 0 takes the job
  /// from WORLD_SIZE, RANK, MASTER_ADDR and MASTER_PORT (one process when unset).
  int world_size = 0;
  int rank = 0;
  std::string master;            ///< ADDR:PORT of rank 0
  bool shard_batchnorm = false;  ///< BatchNorm over each process's shard (see DistributedOptions)
  const JobChannel* job = nullptr;  ///< cwp run's job, when set: replaces the three above
  /// How to continue after an interruption, in its message.
  std::string continue_hint = "rerun with --resume to continue";
};
/// Writes DIR/checkpoint.{pt,json} every epoch, then DIR/encoder.{pt,json},
/// DIR/encoder_report.json (options, seed, data, per-epoch losses, held-out
/// quality, latency), DIR/latent_pca.png (PCA of s(I) - s(I*) along planar
/// motions with the metric's circles) and DIR/training_loss.png. Ctrl-C stops
/// after the current step, keeping the last epoch's checkpoint (`--resume`).
int RunTrainEncoderCommand(const TrainEncoderCommand& c);

/// The latent dataset of the paper's section 4 in the foundation's CSV format,
/// written to `csv`: x = s(I) - s(I*) (latent_dim columns), u = v_cmd, t; I* is
/// rendered at r* with the dataset's camera and scene. `cwp lyapunov` and `cwp
/// learn` take the file.
void WriteLatentCsv(const std::filesystem::path& data, const std::filesystem::path& encoder,
                    const std::filesystem::path& csv, int stride, bool quiet);
/// `cwp encode-dataset --data DATA.h5 --encoder DIR --out OUT [--stride N]`:
/// OUT/latent.csv (WriteLatentCsv).
int RunEncodeDatasetCommand(const std::filesystem::path& data, const std::filesystem::path& encoder,
                            const std::filesystem::path& out, int stride, bool quiet = false);

}  // namespace cwp
