#include "cwp/pipeline/encoder_commands.h"

#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/json_strict.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/learn/job_channel.h"
#include "cwp/learn/threads.h"
#include "cwp/pipeline/camera_setup.h"
#include "cwp/pipeline/commands.h"
#include "cwp/pipeline/latent.h"
#include "cwp/plot/figure.h"
#include "cwp/report/progress.h"
#include "cwp/report/report.h"
#include "cwp/vision/encoder.h"
#include "cwp/vision/encoder_metadata.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

EncoderTrainOptions EncoderOptionsFromJson(const json& j, const fs::path& path) {
  return EncoderTrainOptionsFromConfig(j, path.string());
}

namespace {

EncoderTrainOptions OptionsFromConfig(const fs::path& path) {
  if (path.empty()) return EncoderTrainOptions();
  return EncoderOptionsFromJson(ParseConfig(path), path);
}

json QualityJson(const EncoderQuality& q) {
  return {{"held_out_images", q.images},
          {"reference_images", q.reference_images},
          {"pairs", q.pairs},
          {"pearson_latent_vs_position_distance", q.pearson},
          {"spearman_latent_vs_position_distance", q.spearman},
          {"nn_retrieval_error_median_cm", q.nn_median_cm},
          {"nn_retrieval_error_mean_cm", q.nn_mean_cm},
          {"nn_retrieval_error_p90_cm", q.nn_p90_cm},
          {"nn_position_spacing_median_cm", q.nn_floor_median_cm},
          {"match_psi_phi_median", q.match_median},
          {"match_psi_phi_mean", q.match_mean}};
}

/// The "render" section of the dataset's config (how its images were made; null
/// when absent). The reader has already checked that the config is a JSON object.
json RenderSectionOf(const FlightDataset& data) {
  return ParseJsonStrict(data.config_json, "the dataset's config").value("render", json());
}

// The panel of WriteLatentPca: each direction's latent path and its position
// embedding projected on `axes`, and circles of radius |r - r*| = radius/3..radius.
PlotPanel LatentPcaPanel(const std::vector<Eigen::MatrixXd>& latent,
                         const std::vector<Eigen::MatrixXd>& embed, const Eigen::MatrixXd& axes,
                         double radius) {
  const int kDirections = static_cast<int>(latent.size());
  PlotPanel p;
  p.title = "latent s(I) - s(I*) along planar motions (PCA)";
  p.xlabel = "PC 1 [latent ~ m]";
  p.ylabel = "PC 2 [latent ~ m]";
  p.equal_aspect = true;
  for (int d = 0; d < kDirections; ++d) {
    const Eigen::MatrixXd proj = latent[d] * axes, pe = embed[d] * axes;
    PlotLine l, e;
    for (int k = 0; k < proj.rows(); ++k) {
      l.x.push_back(proj(k, 0));
      l.y.push_back(proj(k, 1));
      e.x.push_back(pe(k, 0));
      e.y.push_back(pe(k, 1));
    }
    l.color = e.color = PaletteColor(d);
    l.markers = true;
    l.width_px = 1.4;
    e.dashed = true;
    e.width_px = 1.0;
    if (d == 0) {
      l.label = "psi(I) - psi(I*), 8 directions";
      e.label = "phi(r) - phi(r*)";
    }
    p.lines.push_back(l);
    p.lines.push_back(e);
  }
  for (int c = 1; c <= 3; ++c) {
    const double dist = radius * c / 3.0;
    char label[64];
    std::snprintf(label, sizeof(label), "|r - r*| = %.2f m", dist);
    p.circles.push_back({0, 0, dist, {0.35, 0.35, 0.35}, 1.0, true, c == 3 ? label : ""});
  }
  return p;
}

// The paper's MetricLearning panel b: latent trajectories s(I) - s(I*) of planar
// motions (straight lines to r* from a ring in the y-z plane), projected on their
// two principal directions, and circles of radius d: the latent distance the
// metric promises for a position error of d metres.
json WriteLatentPca(const fs::path& png, const ImageEncoder& encoder, const FlightDataset& data) {
  const json render = RenderSectionOf(data);
  const json config = ConfigFromRenderJson(render);
  ScenarioOptions scenario;  // only r* matters for the scene placement
  const Eigen::Vector3d r_star = *data.r_star;
  const CameraSetup cam = ParseCameraSetup(config, "dataset render config", scenario, "", 1);
  SceneOptions so = cam.scene;
  so.painting_centre_W = r_star;
  so.painting_centre_W.x() = 0.0;
  const SceneRenderer renderer(so, cam.render_camera());
  const RenderFn frame = LearningFrames(cam, renderer.MakeRenderFn(CameraMount()), 1);
  const Eigen::VectorXd s_star =
      encoder.Encode(DesiredImage(cam, renderer.MakeRenderFn(CameraMount()), r_star));
  VehicleState s;
  s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
  const Eigen::VectorXd phi_star = encoder.EmbedPosition(r_star);
  // Ring radius: the smaller half-extent of the data's positions around r* in y, z.
  double ry = 0, rz = 0;
  for (const auto& tr : data.trajectories)
    for (int i = 0; i < tr.size(); ++i) {
      ry = std::max(ry, std::abs(tr.p_WB(i, 1) - r_star.y()));
      rz = std::max(rz, std::abs(tr.p_WB(i, 2) - r_star.z()));
    }
  const double radius = 0.8 * std::max(0.05, std::min(ry, rz));
  const int kDirections = 8, kSamples = 25;
  std::vector<Eigen::MatrixXd> latent(kDirections), embed(kDirections);
  Eigen::MatrixXd all(kDirections * kSamples, encoder.options().latent_dim);
  for (int d = 0; d < kDirections; ++d) {
    const double a = 2 * M_PI * d / kDirections;
    std::vector<GrayImage> frames;
    std::vector<Eigen::Vector3d> rs;
    for (int k = 0; k < kSamples; ++k) {
      const double f = 1.0 - static_cast<double>(k) / (kSamples - 1);
      s.p_WB = r_star + f * radius * Eigen::Vector3d(0, std::cos(a), std::sin(a));
      frames.push_back(frame(s));
      rs.push_back(s.p_WB);
    }
    latent[d] = encoder.EncodeBatch(frames).rowwise() - s_star.transpose();
    embed[d] = encoder.EmbedPositions(rs).rowwise() - phi_star.transpose();
    all.middleRows(d * kSamples, kSamples) = latent[d];
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(all.rowwise() - all.colwise().mean(), Eigen::ComputeThinV);
  const Eigen::MatrixXd axes = svd.matrixV().leftCols(2);
  const Eigen::VectorXd sv = svd.singularValues();
  const double explained = (sv(0) * sv(0) + sv(1) * sv(1)) / sv.squaredNorm();
  const PlotPanel p = LatentPcaPanel(latent, embed, axes, radius);
  WriteFigurePng(png, {p},
                 {.title = "", .columns = 1, .panel_width_px = 720, .panel_height_px = 620});
  // The latent distance per metre along the rings (ideal 1).
  double ratio = 0;
  int n = 0;
  for (int d = 0; d < kDirections; ++d)
    for (int k = 0; k + 1 < kSamples; ++k) {
      const double dist = radius * (1.0 - static_cast<double>(k) / (kSamples - 1));
      ratio += latent[d].row(k).norm() / dist;
      ++n;
    }
  return {{"ring_radius_m", radius},
          {"directions", kDirections},
          {"samples", kSamples},
          {"pca_explained_variance", explained},
          {"mean_latent_distance_per_m", ratio / n}};
}

void WriteLossFigure(const fs::path& png, const EncoderTrainSummary& s) {
  PlotPanel p;
  p.title = "metric-learning loss L_S";
  p.xlabel = "epoch";
  p.ylabel = "loss";
  p.log_y = true;
  PlotLine tr, va;
  for (const auto& e : s.history) {
    tr.x.push_back(e.epoch);
    tr.y.push_back(e.train_loss);
    va.x.push_back(e.epoch);
    va.y.push_back(e.val_loss);
  }
  tr.label = "training (augmented)";
  va.label = "held-out flights";
  tr.color = PaletteColor(0);
  va.color = PaletteColor(1);
  tr.markers = va.markers = true;
  p.lines = {tr, va};
  WriteFigurePng(png, {p});
}

}  // namespace

namespace {

// TrainEncoder with progress, SIGINT/SIGTERM ending the epoch early (the
// checkpoint stays; --resume continues).
EncoderTrainSummary TrainWithProgress(const EncoderTrainOptions& o, const FlightDataset& data,
                                      const TrajectoryFrames& frames, const TrainEncoderCommand& c,
                                      const DistributedOptions& distributed) {
  const StopSignals stop;
  Progress progress("train-encoder", c.quiet || distributed.rank > 0);
  return TrainEncoder(
      o, data, frames, c.out, c.resume,
      [&](const EncoderTrainProgress& p) {
        char detail[64];
        std::snprintf(detail, sizeof detail, "steps (epoch %d/%d)  loss %.4f", p.epoch, p.epochs,
                      p.loss);
        progress.Update(static_cast<long>(p.epoch - 1) * p.steps + p.step,
                        static_cast<long>(p.epochs) * p.steps, detail, p.eta_s);
        return !stop.requested();
      },
      distributed, c.job);
}

// --world-size/--rank/--master, or the launcher's environment when not given.
DistributedOptions DistributedOf(const TrainEncoderCommand& c) {
  DistributedOptions d =
      c.job ? c.job->options()
            : DistributedOptions::FromFlagsOrEnvironment(c.world_size, c.rank, c.master);
  d.sync_batchnorm = !c.shard_batchnorm;
  return d;
}

// The control loop's case, one frame at batch 1: the median of 30 encodes [ms].
// The median of 30 encodings of `probe` by the fused chain on one thread, psi
// as the control step runs it in flight (ImageEncoder::MakeFused); the
// command's thread setting `threads` is restored after.
double MedianEncodeLatencyMs(const ImageEncoder& encoder, const GrayImage& probe, int threads) {
  ConfigureThreads(1);
  const FusedEncoder fused = encoder.MakeFused();
  std::vector<double> ms;
  for (int i = 0; i < 30; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    (void)fused.Encode(probe);
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  ConfigureThreads(threads);
  std::sort(ms.begin(), ms.end());
  return ms[ms.size() / 2];
}

}  // namespace

int RunTrainEncoderCommand(const TrainEncoderCommand& c) {
  EncoderTrainOptions o = OptionsFromConfig(c.config);
  if (c.epochs > 0) o.epochs = c.epochs;
  if (c.seed >= 0) o.seed = static_cast<std::uint64_t>(c.seed);
  o.Validate();
  CWP_THROW_IF(c.out.empty(), "--out: an output directory is required");
  // The numeric data whole, the frames from the file one trajectory at a time.
  const FlightDataset data = ReadFlightDataset(c.data, FrameImages::kNone);
  CWP_THROW_IF(!data.r_star, c.data.string(),
               ": the dataset has no r* (not made by `cwp collect`?)");
  CWP_THROW_IF(data.trajectories.empty(), c.data.string(), ": no trajectories");
  const FlightFrameReader frames(c.data);
  const DistributedOptions distributed = DistributedOf(c);
  const int threads = ConfigureThreads(c.threads);
  if (distributed.rank == 0) EnsureDirectory(c.out);
  const EncoderTrainSummary s = TrainWithProgress(o, data, FramesOf(frames), c, distributed);
  if (!c.quiet && distributed.rank == 0) std::fprintf(stderr, "\n");
  if (distributed.rank > 0) {  // rank 0 writes the outputs
    if (!c.quiet)
      std::fprintf(stderr, "[train-encoder] rank %d of %d: %zu epochs, %.0f s\n", distributed.rank,
                   distributed.world_size, s.history.size(), s.wall_time_s);
    return 0;
  }
  CWP_THROW_IF(s.interrupted, "training interrupted; ", s.history.size(),
               " epoch(s) checkpointed in ", c.out.string(), ": ", c.continue_hint);

  const ImageEncoder encoder = ImageEncoder::Load(c.out);
  const double latency_ms =
      MedianEncodeLatencyMs(encoder, frames.Read(0, data.trajectories[0].size())[0], threads);
  const json pca = WriteLatentPca(c.out / "latent_pca.png", encoder, data);
  WriteLossFigure(c.out / "training_loss.png", s);
  const json report = {{"format", "cwp-encoder-report"},
                       {"schema_version", 1},
                       {"data", c.data.string()},
                       {"data_seed", data.seed},
                       {"r_star", {(*data.r_star)(0), (*data.r_star)(1), (*data.r_star)(2)}},
                       {"render", RenderSectionOf(data)},
                       {"seed", o.seed},
                       {"options", EncoderOptionsTable().Write(o.encoder)},
                       {"epochs", o.epochs},
                       {"threads", threads},
                       {"data_parallel_processes", distributed.world_size},
                       {"data_parallel_batchnorm", distributed.BatchNormName()},
                       {"train_images", s.train_images},
                       {"val_images", s.val_images},
                       {"val_trajectories", s.val_trajectories},
                       {"resumed_from_epoch", s.resumed_from_epoch},
                       {"wall_time_s", s.wall_time_s},
                       {"image_parameters", encoder.num_image_parameters()},
                       {"position_parameters", encoder.num_position_parameters()},
                       {"encode_latency_ms_median", latency_ms},
                       {"history", EncoderHistoryJson(s.history)},
                       {"quality_held_out", QualityJson(s.quality)},
                       {"latent_pca", pca},
                       {"figures", {"latent_pca.png", "training_loss.png"}}};
  WriteFileAtomic(c.out / "encoder_report.json", report.dump(1) + "\n");
  if (!c.quiet)
    std::fprintf(
        stderr,
        "[train-encoder] %zu epochs, %.0f s; held-out: Pearson %.3f, Spearman %.3f, NN retrieval "
        "%.1f cm median (data spacing %.1f cm), |psi - phi| %.3f; encode %.2f ms -> %s\n",
        s.history.size(), s.wall_time_s, s.quality.pearson, s.quality.spearman,
        s.quality.nn_median_cm, s.quality.nn_floor_median_cm, s.quality.match_median, latency_ms,
        c.out.string().c_str());
  return 0;
}

void WriteLatentCsv(const fs::path& data_path, const fs::path& encoder_dir, const fs::path& csv,
                    int stride, bool quiet) {
  CWP_THROW_IF(stride < 1, "--stride must be >= 1, got ", stride);
  const ImageEncoder encoder = ImageEncoder::Load(encoder_dir);
  const FlightDataset data = ReadFlightDataset(data_path, FrameImages::kNone);
  CWP_THROW_IF(!data.r_star, data_path.string(), ": the dataset has no r*");
  const FlightFrameReader frames(data_path);
  const json render = RenderSectionOf(data);
  CameraSetup cam =
      ParseCameraSetup(ConfigFromRenderJson(render), data_path.string() + " (render config)",
                       ScenarioOptions(), "", 1);
  cam.scene.painting_centre_W = *data.r_star;  // the dataset's scenario, whatever its preset
  cam.scene.painting_centre_W.x() = 0.0;
  CWP_THROW_IF(cam.learn.width != encoder.options().input_width ||
                   cam.learn.height != encoder.options().input_height,
               data_path.string(), ": frames are ", cam.learn.width, "x", cam.learn.height,
               ", the encoder takes ", encoder.options().input_width, "x",
               encoder.options().input_height);
  const SceneRenderer renderer(cam.scene, cam.render_camera());
  const Eigen::VectorXd s_star =
      encoder.Encode(DesiredImage(cam, renderer.MakeRenderFn(CameraMount()), *data.r_star));
  Progress progress("latent", quiet);
  WriteCsv(csv, BuildLatentDataset(encoder, data, FramesOf(frames), s_star, stride,
                                   [&](int done, int total) {
                                     progress.Update(done, total, "trajectories encoded");
                                   }));
}

int RunEncodeDatasetCommand(const fs::path& data_path, const fs::path& encoder_dir,
                            const fs::path& out, int stride, bool quiet) {
  CheckOutputDirectory(out);
  WriteLatentCsv(data_path, encoder_dir, out / "latent.csv", stride, quiet);
  return 0;
}

}  // namespace cwp
