// Training of the metric-learning encoders (see encoder.h).
#include <torch/optim/adam.h>
#include <torch/utils.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/hash.h"
#include "cwp/core/image_resize.h"
#include "cwp/core/json_seal.h"
#include "cwp/core/json_strict.h"
#include "cwp/learn/data_parallel.h"
#include "cwp/learn/job_channel.h"
#include "cwp/vision/encoder.h"
#include "cwp/vision/encoder_impl.h"
#include "cwp/vision/encoder_metadata.h"

namespace cwp {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// The frames used for training or validation. The frames are held as bytes at
// the encoder's input size, 1 byte a pixel; a batch converts its rows to [0,1]
// (UnitImages), so the float images of the whole set are never in memory.
struct FrameSet {
  std::vector<int> traj, frame;           // origin of each sample
  std::vector<std::vector<int>> by_traj;  // sample indices per trajectory, in time order
  std::vector<Eigen::Vector3d> r;
  torch::Tensor x_bytes, r_m;     // (N,1,H,W) uint8; (N,3) [m]
  std::vector<int> kept;          // the samples whose images are kept, ascending
  std::vector<GrayImage> images;  // their images (as read)
  int size() const { return static_cast<int>(traj.size()); }
};

// Rows of FrameSet::x_bytes as (B,1,H,W) floats in [0,1]: the float operations
// of ImagesToUnitTensor (a byte times 1/255 in float).
torch::Tensor UnitImages(const torch::Tensor& bytes) {
  return bytes.to(torch::kFloat32).mul_(1.0f / 255.0f);
}

// The number of frames 0, stride, ... of `trajectories`.
long CountFrames(const FlightDataset& data, const std::vector<int>& trajectories, int stride) {
  long n = 0;
  for (int t : trajectories) n += FramesAtStride(data.trajectories[t].size(), stride);
  return n;
}

// Frames 0, stride, ... of `trajectories`, read one trajectory at a time through
// `frames`, keeping the images of every `keep_every`-th sample.
FrameSet Gather(const FlightDataset& data, const TrajectoryFrames& frames,
                const std::vector<int>& trajectories, int stride, const EncoderOptions& enc,
                int keep_every) {
  const long n = CountFrames(data, trajectories, stride);
  FrameSet s;
  s.by_traj.resize(trajectories.size());
  const int W = enc.input_width, H = enc.input_height;
  const size_t plane = static_cast<size_t>(W) * H;
  s.x_bytes = torch::empty({n, 1, H, W}, torch::kUInt8);
  std::uint8_t* out = s.x_bytes.data_ptr<std::uint8_t>();
  for (size_t ti = 0; ti < trajectories.size(); ++ti) {
    const FlightTrajectory& tr = data.trajectories[trajectories[ti]];
    std::vector<GrayImage> images = frames(trajectories[ti], stride);
    CWP_THROW_IF(static_cast<long>(images.size()) != FramesAtStride(tr.size(), stride),
                 "encoder training: trajectory ", trajectories[ti], " has ", tr.size(),
                 " frames in the data but ", images.size(), " images at stride ", stride,
                 " (frames of another data set?)");
    for (size_t j = 0; j < images.size(); ++j) {
      const int i = static_cast<int>(j) * stride;
      const int sample = s.size();
      GrayImage& g = images[j];
      CWP_THROW_IF(g.empty(), "encoder: empty image ", sample);
      GrayImage resized;
      const bool resize = g.width != W || g.height != H;
      if (resize) resized = ResizeArea(g, W, H);
      std::copy_n((resize ? resized : g).pixels.data(), plane,
                  out + static_cast<size_t>(sample) * plane);
      s.by_traj[ti].push_back(sample);
      s.traj.push_back(static_cast<int>(ti));
      s.frame.push_back(i);
      s.r.push_back(tr.p_WB.row(i).transpose());
      if (sample % keep_every == 0) {
        s.kept.push_back(sample);
        s.images.push_back(std::move(g));
      }
    }
  }
  s.r_m = torch::empty({static_cast<long>(s.r.size()), 3}, torch::kFloat32);
  auto a = s.r_m.accessor<float, 2>();
  for (size_t i = 0; i < s.r.size(); ++i)
    for (int k = 0; k < 3; ++k) a[i][k] = static_cast<float>(s.r[i](k));
  return s;
}

// Brightness/contrast, noise and erasing on (B,1,H,W) images in [0,1].
torch::Tensor Augment(torch::Tensor x, const EncoderTrainOptions& o, std::mt19937_64& rng) {
  const long B = x.size(0), H = x.size(2), W = x.size(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  torch::Tensor gain = torch::empty({B, 1, 1, 1}), offset = torch::empty({B, 1, 1, 1}),
                sigma = torch::empty({B, 1, 1, 1});
  for (long i = 0; i < B; ++i) {
    gain[i] = 1.0 + o.augment_contrast * (2 * u(rng) - 1);
    offset[i] = o.augment_brightness * (2 * u(rng) - 1) / 255.0;
    sigma[i] = o.augment_noise * u(rng) / 255.0;
  }
  x = (x - 0.5) * gain + 0.5 + offset;
  if (o.augment_noise > 0) x = x + sigma * torch::randn_like(x);
  x = x.clone();
  for (long i = 0; i < B; ++i) {
    if (u(rng) >= o.augment_erase_probability) continue;
    const long h = std::max<long>(1, std::lround(H * (0.1 + 0.3 * u(rng))));
    const long w = std::max<long>(1, std::lround(W * (0.1 + 0.3 * u(rng))));
    const long v0 = static_cast<long>(u(rng) * (H - h + 1)),
               u0 = static_cast<long>(u(rng) * (W - w + 1));
    x[i].narrow(1, v0, h).narrow(2, u0, w).fill_(u(rng));
  }
  return x.clamp(0.0, 1.0);
}

// Sample indices of one step: anchors from the permutation, then near partners.
std::vector<long> StepBatch(const FrameSet& s, const std::vector<int>& perm, size_t& cursor,
                            int anchors, int batch, int window, std::mt19937_64& rng) {
  std::vector<long> idx;
  for (int a = 0; a < anchors && cursor < perm.size(); ++a) idx.push_back(perm[cursor++]);
  const size_t n_anchor = idx.size();
  std::uniform_int_distribution<int> off(-window, window);
  for (int k = 0; n_anchor > 0 && static_cast<int>(idx.size()) < batch; ++k) {
    const long anchor = idx[k % n_anchor];
    const std::vector<int>& list = s.by_traj[s.traj[anchor]];
    const int pos =
        static_cast<int>(std::lower_bound(list.begin(), list.end(), anchor) - list.begin());
    int o = off(rng);
    if (o == 0) o = 1;
    idx.push_back(list[std::clamp(pos + o, 0, static_cast<int>(list.size()) - 1)]);
  }
  return idx;
}

struct Terms {
  double loss = 0, phi = 0, psi = 0, cross = 0;
};

Terms ValidationLoss(ImageEncoder::Impl& m, const FrameSet& val, int batch, std::uint64_t seed) {
  torch::NoGradGuard no_grad;
  m.psi->eval();
  m.phi->eval();
  std::vector<int> perm(val.size());
  std::iota(perm.begin(), perm.end(), 0);
  std::mt19937_64 rng(MixSeed(seed, 0x7A1));
  std::shuffle(perm.begin(), perm.end(), rng);
  Terms t;
  int n = 0;
  for (size_t b = 0; b + 1 < perm.size(); b += batch) {
    const size_t e = std::min(perm.size(), b + batch);
    torch::Tensor idx = torch::from_blob(perm.data() + b, {static_cast<long>(e - b)}, torch::kInt32)
                            .to(torch::kLong);
    const torch::Tensor x = NormalizeImages(UnitImages(val.x_bytes.index_select(0, idx)));
    const torch::Tensor r = val.r_m.index_select(0, idx);
    std::vector<Eigen::Vector3d> rr;
    for (size_t i = b; i < e; ++i) rr.push_back(val.r[perm[i]]);
    const MetricLossTerms l =
        MetricLoss(m.psi->forward(x), m.phi->forward(m.NormalizePositions(rr)), r);
    t.phi += l.phi.item<double>();
    t.psi += l.psi.item<double>();
    t.cross += l.cross.item<double>();
    ++n;
  }
  if (n > 0) {
    t.phi /= n;
    t.psi /= n;
    t.cross /= n;
  }
  t.loss = t.phi + t.psi + t.cross;
  return t;
}

std::string DataFingerprint(const FlightDataset& data) {
  double sum = 0;
  long frames = 0;
  for (const auto& tr : data.trajectories) {
    sum += tr.p_WB.sum() + tr.t.sum();
    frames += tr.size();
  }
  char buf[128];
  std::snprintf(buf, sizeof(buf), "%zu trajectories, %ld frames, seed %llu, sum %.9g",
                data.trajectories.size(), frames, static_cast<unsigned long long>(data.seed), sum);
  return buf;
}

}  // namespace

void EncoderTrainOptions::Validate() const {
  encoder.Validate();
  EncoderTrainingTable().Check(*this);
}

std::vector<int> ValidationTrajectories(int n, double fraction, std::uint64_t seed) {
  CWP_THROW_IF(n < 2, "encoder training needs at least 2 trajectories (one held out), got ", n);
  const int k = std::clamp(static_cast<int>(std::lround(fraction * n)), 1, n - 1);
  std::vector<int> all(n);
  std::iota(all.begin(), all.end(), 0);
  std::mt19937_64 rng(MixSeed(seed, 0x5E1));
  std::shuffle(all.begin(), all.end(), rng);
  std::vector<int> val(all.begin(), all.begin() + k);
  std::sort(val.begin(), val.end());
  return val;
}

namespace {

// Restores the weights and the optimiser of checkpoint.json in `dir` after
// checking that it was made with these options from this data, that its seal
// holds and that the weights file matches its SHA-256. Returns its epoch;
// `history` gets its epochs' statistics.
int RestoreCheckpoint(const fs::path& dir, const EncoderTrainOptions& o, const json& options_json,
                      const std::string& fingerprint, ImageEncoder::Impl& m,
                      torch::optim::Adam& adam, std::vector<EncoderEpochStats>& history) {
  const fs::path ckpt_meta = dir / "checkpoint.json";
  CWP_THROW_IF(!fs::exists(ckpt_meta), ckpt_meta.string(), ": no checkpoint to resume from");
  const EncoderCheckpointMetadata meta =
      ParseEncoderCheckpointMetadata(ReadJsonText(ckpt_meta), ckpt_meta.string(), o.epochs);
  CWP_THROW_IF(
      meta.options != options_json, ckpt_meta.string(),
      ": made with other training options; rerun without --resume or with the same options");
  CWP_THROW_IF(meta.data != fingerprint, ckpt_meta.string(), ": made from other data (", meta.data,
               "; now ", fingerprint, ")");
  history = meta.history;
  // The weights file it names, checked against its SHA-256 (and the JSON's seal).
  const json j = ReadJsonFile(ckpt_meta);
  CheckJsonSeal(j, ckpt_meta);
  const JsonObject top(j, ckpt_meta.string(), "");
  const std::string weights = top.Str("weights", "");
  CWP_THROW_IF(weights.empty() || weights.find('/') != std::string::npos, ckpt_meta.string(),
               ": no weights file named");
  const fs::path ckpt = dir / weights;
  CheckFileSha256(ckpt, top.Str("sha256", ""), ckpt_meta);
  torch::serialize::InputArchive ar;
  LoadArchive(ar, ckpt);
  try {
    m.Read(ar);
    torch::serialize::InputArchive opt_ar;
    ar.read("optimizer", opt_ar);
    adam.load(opt_ar);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    std::string what = e.what();
    throw Error(ckpt.string() + ": cannot restore the checkpoint (" +
                what.substr(0, what.find('\n')) + ")");
  }
  return meta.epoch;
}

// RestoreCheckpoint, its every refusal an EncoderCheckpointError (what cwp run
// starts over on).
int ResumeFromCheckpoint(const fs::path& dir, const EncoderTrainOptions& o,
                         const json& options_json, const std::string& fingerprint,
                         ImageEncoder::Impl& m, torch::optim::Adam& adam,
                         std::vector<EncoderEpochStats>& history) {
  try {
    return RestoreCheckpoint(dir, o, options_json, fingerprint, m, adam, history);
  } catch (const Error& e) {
    throw EncoderCheckpointError(e.what());
  }
}

// Writes checkpoint.json and the weights of `epoch`. checkpoint.json names the
// weights of its epoch (checkpoint-EPOCH.pt) and holds their SHA-256: the weights
// are written under a new name first, the JSON replaces the old one, then the
// old weights are removed, so at every moment the JSON on disk names a complete
// file that matches it.
void WriteCheckpoint(const fs::path& dir, int epoch, ImageEncoder::Impl& m,
                     torch::optim::Adam& adam, const json& options_json,
                     const std::string& fingerprint,
                     const std::vector<EncoderEpochStats>& history) {
  torch::serialize::OutputArchive ar, opt_ar;
  m.Write(ar);
  adam.save(opt_ar);
  ar.write("optimizer", opt_ar);
  const std::string weights = "checkpoint-" + std::to_string(epoch) + ".pt";
  FileSet set;
  const std::string weights_sha256 = SaveArchive(ar, dir / weights, set);
  const json history_json = EncoderHistoryJson(history);
  json meta = {{"format", "cwp-encoder-checkpoint"},
               {"schema_version", 2},
               {"epoch", epoch},
               {"options", options_json},
               {"data", fingerprint},
               {"weights", weights},
               {"sha256", weights_sha256},
               {"history", history_json}};
  SealJson(meta);
  set.Add(dir / "checkpoint.json", meta.dump(1) + "\n");
  set.Commit();
  // Earlier epochs' weights (and any left by a killed run) are no longer named.
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name != weights && name.rfind("checkpoint", 0) == 0 &&
        (entry.path().extension() == ".pt" || IsAtomicTemp(entry.path())))
      fs::remove(entry.path());
  }
}

// Positions are normalised by the training frames' mean and standard deviation
// per axis (at least 1 cm).
void NormalizePositionsByData(ImageEncoder& encoder, const std::vector<Eigen::Vector3d>& r) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero(), var = Eigen::Vector3d::Zero();
  for (const auto& x : r) mean += x;
  mean /= static_cast<double>(r.size());
  for (const auto& x : r) var += (x - mean).cwiseAbs2();
  var /= static_cast<double>(r.size());
  Eigen::Vector3d scale = var.cwiseSqrt();
  for (int k = 0; k < 3; ++k) scale(k) = std::max(scale(k), 1e-2);
  encoder.SetPositionNormalization(mean, scale);
}

// The cosine schedule from learning_rate to final_learning_rate_fraction of it.
double EpochLearningRate(const EncoderTrainOptions& o, int epoch) {
  const double progress_frac = o.epochs > 1 ? (epoch - 1.0) / (o.epochs - 1.0) : 1.0;
  return o.learning_rate *
         (o.final_learning_rate_fraction +
          (1 - o.final_learning_rate_fraction) * 0.5 * (1 + std::cos(M_PI * progress_frac)));
}

// The steps of every epoch: `anchors` frames per batch, the rest near them.
struct EpochPlan {
  int anchors, steps, window, total_steps;
  std::chrono::steady_clock::time_point wall0;
  int done_steps = 0;
  const DataParallelGroup* group = nullptr;  // several processes: this one's group
};

// One epoch of Adam on the metric loss. Returns the summed loss terms over its
// steps; sets `interrupted` when `progress` asks to stop (the partial epoch is
// then discarded).
Terms TrainEpoch(const EncoderTrainOptions& o, int epoch, const FrameSet& train,
                 ImageEncoder::Impl& m, torch::optim::Adam& adam, EpochPlan& plan,
                 const EncoderProgressFn& progress, bool& interrupted) {
  std::mt19937_64 rng(MixSeed(o.seed, static_cast<std::uint64_t>(epoch)));
  torch::manual_seed(MixSeed(o.seed ^ 0xA5A5, static_cast<std::uint64_t>(epoch)));
  std::vector<int> perm(train.size());
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), rng);
  m.psi->train();
  m.phi->train();
  Terms sum;
  size_t cursor = 0;
  for (int step = 0; step < plan.steps; ++step) {
    std::vector<long> idx =
        StepBatch(train, perm, cursor, plan.anchors, o.batch_size, plan.window, rng);
    const torch::Tensor it =
        torch::from_blob(idx.data(), {static_cast<long>(idx.size())}, torch::kLong);
    const torch::Tensor x =
        NormalizeImages(Augment(UnitImages(train.x_bytes.index_select(0, it)), o, rng));
    std::vector<Eigen::Vector3d> rr;
    for (long i : idx) rr.push_back(train.r[i]);
    const torch::Tensor r = train.r_m.index_select(0, it);
    adam.zero_grad();
    torch::Tensor psi_x;
    if (plan.group) {  // psi on this process's rows, the loss on all of them
      const auto [b, e] = plan.group->Shard(x.size(0));
      psi_x = plan.group->GatherRows(m.psi->forward(x.narrow(0, b, e - b)), x.size(0));
    } else {
      psi_x = m.psi->forward(x);
    }
    const MetricLossTerms l = MetricLoss(psi_x, m.phi->forward(m.NormalizePositions(rr)), r);
    const torch::Tensor loss = l.total();
    loss.backward();
    if (plan.group) plan.group->SumGradients(m.psi->parameters());
    adam.step();
    sum.loss += loss.item<double>();
    sum.phi += l.phi.item<double>();
    sum.psi += l.psi.item<double>();
    sum.cross += l.cross.item<double>();
    ++plan.done_steps;
    if (!progress) continue;
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - plan.wall0).count();
    const EncoderTrainProgress p{epoch,
                                 o.epochs,
                                 step + 1,
                                 plan.steps,
                                 sum.loss / (step + 1),
                                 elapsed,
                                 elapsed / plan.done_steps * (plan.total_steps - plan.done_steps)};
    if (!progress(p)) {
      interrupted = true;
      break;
    }
  }
  return sum;
}

// The epoch's record: its mean training terms and, on the process that writes
// (rank 0), the held-out loss.
EncoderEpochStats RecordEpoch(int epoch, double lr, const Terms& sum, int steps,
                              ImageEncoder::Impl& m, const FrameSet& val,
                              const EncoderTrainOptions& o, bool writer,
                              std::chrono::steady_clock::time_point e0) {
  EncoderEpochStats st;
  st.epoch = epoch;
  st.train_loss = sum.loss / steps;
  st.train_phi = sum.phi / steps;
  st.train_psi = sum.psi / steps;
  st.train_cross = sum.cross / steps;
  st.learning_rate = lr;
  if (writer) {
    const Terms v = ValidationLoss(m, val, o.batch_size, o.seed);
    st.val_loss = v.loss;
    st.val_phi = v.phi;
    st.val_psi = v.psi;
    st.val_cross = v.cross;
  }
  st.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - e0).count();
  return st;
}

// The held-out quality of the trained encoder (against at most 4000 training
// frames as the retrieval reference), then encoder.pt and encoder.json.
void SaveTrainedEncoder(const fs::path& dir, const ImageEncoder& encoder, const FrameSet& train,
                        const FrameSet& val, const EncoderTrainOptions& o, const json& options_json,
                        const std::string& fingerprint, EncoderTrainSummary& summary,
                        const DistributedOptions& distributed) {
  std::vector<Eigen::Vector3d> ref_r;
  for (int i : train.kept) ref_r.push_back(train.r[i]);
  summary.quality = MeasureEncoderQuality(encoder, val.images, val.r, train.images, ref_r, o.seed);
  const json history = EncoderHistoryJson(summary.history);
  encoder.Save(dir, json{{"training", options_json},
                         {"data", fingerprint},
                         {"val_trajectories", summary.val_trajectories},
                         {"data_parallel_processes", distributed.world_size},
                         {"data_parallel_batchnorm", distributed.BatchNormName()},
                         {"history", history}}
                        .dump());
}

}  // namespace

EncoderTrainSummary TrainEncoder(const EncoderTrainOptions& o, const FlightDataset& data,
                                 const fs::path& dir, bool resume,
                                 const EncoderProgressFn& progress,
                                 const DistributedOptions& distributed, const JobChannel* job) {
  return TrainEncoder(o, data, FramesInMemory(data), dir, resume, progress, distributed, job);
}

EncoderTrainSummary TrainEncoder(const EncoderTrainOptions& o, const FlightDataset& data,
                                 const TrajectoryFrames& frames, const fs::path& dir, bool resume,
                                 const EncoderProgressFn& progress,
                                 const DistributedOptions& distributed, const JobChannel* job) {
  o.Validate();
  distributed.Validate();
  CWP_THROW_IF(resume && distributed.enabled(),
               "encoder training: --resume is for one process (rerun the job from the start)");
  const bool writer = distributed.rank == 0;
  const auto wall0 = std::chrono::steady_clock::now();
  EncoderTrainSummary summary;
  summary.val_trajectories = ValidationTrajectories(static_cast<int>(data.trajectories.size()),
                                                    o.validation_fraction, o.seed);
  std::vector<int> train_traj;
  for (int t = 0; t < static_cast<int>(data.trajectories.size()); ++t)
    if (!std::binary_search(summary.val_trajectories.begin(), summary.val_trajectories.end(), t))
      train_traj.push_back(t);
  // The retrieval reference: at most ~4000 training frames, evenly spread.
  const int reference_every =
      static_cast<int>(std::max(1L, CountFrames(data, train_traj, o.frame_stride) / 4000));
  const FrameSet train =
      Gather(data, frames, train_traj, o.frame_stride, o.encoder, reference_every);
  const FrameSet val = Gather(data, frames, summary.val_trajectories, o.frame_stride, o.encoder, 1);
  summary.train_images = train.size();
  summary.val_images = val.size();
  CWP_THROW_IF(summary.train_images < o.batch_size, "encoder training: only ", summary.train_images,
               " training frames for batch_size ", o.batch_size);

  ImageEncoder encoder(o.encoder, o.seed);
  ImageEncoder::Impl& m = *encoder.impl();
  NormalizePositionsByData(encoder, train.r);
  std::vector<torch::Tensor> params = m.psi->parameters();
  for (const auto& p : m.phi->parameters()) params.push_back(p);
  torch::optim::Adam adam(params,
                          torch::optim::AdamOptions(o.learning_rate).weight_decay(o.weight_decay));

  const json options_json = EncoderTrainOptionsJson(o);
  const std::string fingerprint = DataFingerprint(data);
  int start_epoch = 0;
  if (resume) {
    start_epoch = ResumeFromCheckpoint(dir, o, options_json, fingerprint, m, adam, summary.history);
    summary.resumed_from_epoch = start_epoch;
  }

  EpochPlan plan;
  plan.anchors = std::max(1, static_cast<int>(std::lround(o.batch_size * (1 - o.near_fraction))));
  plan.steps = (train.size() + plan.anchors - 1) / plan.anchors;
  plan.window = std::max(1, o.near_window_frames / o.frame_stride);
  plan.total_steps = (o.epochs - start_epoch) * plan.steps;
  plan.wall0 = wall0;
  std::unique_ptr<DataParallelGroup> own_group;
  if (distributed.enabled() && !job) own_group = std::make_unique<DataParallelGroup>(distributed);
  plan.group = job ? &job->group() : own_group.get();
  if (plan.group) {
    plan.group->CheckSameAsRankZero("data", fingerprint);
    plan.group->CheckSameAsRankZero("options", options_json.dump());
  }
  if (distributed.sync_batchnorm) m.psi->SetBatchNormGroup(plan.group);
  for (int epoch = start_epoch + 1; epoch <= o.epochs; ++epoch) {
    const auto e0 = std::chrono::steady_clock::now();
    const double lr = EpochLearningRate(o, epoch);
    for (auto& g : adam.param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
    const Terms sum = TrainEpoch(o, epoch, train, m, adam, plan, progress, summary.interrupted);
    if (summary.interrupted) break;  // the partial epoch is discarded; the last checkpoint stays
    summary.history.push_back(RecordEpoch(epoch, lr, sum, plan.steps, m, val, o, writer, e0));
    if (writer) WriteCheckpoint(dir, epoch, m, adam, options_json, fingerprint, summary.history);
  }
  m.psi->SetBatchNormGroup(nullptr);
  m.psi->eval();
  m.phi->eval();
  if (!summary.interrupted && writer)
    SaveTrainedEncoder(dir, encoder, train, val, o, options_json, fingerprint, summary,
                       distributed);
  summary.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return summary;
}

double PearsonCorrelation(const std::vector<double>& a, const std::vector<double>& b) {
  CWP_THROW_IF(a.size() != b.size() || a.size() < 2,
               "correlation needs two samples of equal size >= 2");
  const double n = static_cast<double>(a.size());
  const double ma = std::accumulate(a.begin(), a.end(), 0.0) / n;
  const double mb = std::accumulate(b.begin(), b.end(), 0.0) / n;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : std::nan("");
}

namespace {
std::vector<double> Ranks(const std::vector<double>& x) {
  std::vector<size_t> order(x.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t i, size_t j) { return x[i] < x[j]; });
  std::vector<double> r(x.size());
  for (size_t i = 0; i < order.size();) {
    size_t j = i;
    while (j + 1 < order.size() && x[order[j + 1]] == x[order[i]]) ++j;
    const double avg = 0.5 * (i + j) + 1.0;
    for (size_t k = i; k <= j; ++k) r[order[k]] = avg;
    i = j + 1;
  }
  return r;
}
double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}
}  // namespace

double SpearmanCorrelation(const std::vector<double>& a, const std::vector<double>& b) {
  return PearsonCorrelation(Ranks(a), Ranks(b));
}

EncoderQuality MeasureEncoderQuality(const ImageEncoder& encoder,
                                     const std::vector<GrayImage>& query,
                                     const std::vector<Eigen::Vector3d>& query_r,
                                     const std::vector<GrayImage>& reference,
                                     const std::vector<Eigen::Vector3d>& reference_r,
                                     std::uint64_t seed, long max_pairs) {
  CWP_THROW_IF(query.size() != query_r.size() || reference.size() != reference_r.size(),
               "encoder quality: images and positions differ in number");
  CWP_THROW_IF(query.size() < 2 || reference.empty(),
               "encoder quality: needs >= 2 query and >= 1 reference images");
  EncoderQuality q;
  q.images = static_cast<int>(query.size());
  q.reference_images = static_cast<int>(reference.size());
  const Eigen::MatrixXd sq = encoder.EncodeBatch(query), sr = encoder.EncodeBatch(reference);
  const Eigen::MatrixXd pq = encoder.EmbedPositions(query_r);
  // Correlations over pairs.
  std::vector<double> dl, dp;
  const long n = static_cast<long>(query.size());
  if (n * (n - 1) / 2 <= max_pairs) {
    for (long j = 0; j < n; ++j)
      for (long k = j + 1; k < n; ++k) {
        dl.push_back((sq.row(j) - sq.row(k)).norm());
        dp.push_back((query_r[j] - query_r[k]).norm());
      }
  } else {
    std::mt19937_64 rng(MixSeed(seed, 0xC0));
    std::uniform_int_distribution<long> pick(0, n - 1);
    while (static_cast<long>(dl.size()) < max_pairs) {
      const long j = pick(rng), k = pick(rng);
      if (j == k) continue;
      dl.push_back((sq.row(j) - sq.row(k)).norm());
      dp.push_back((query_r[j] - query_r[k]).norm());
    }
  }
  q.pairs = static_cast<long>(dl.size());
  q.pearson = PearsonCorrelation(dl, dp);
  q.spearman = SpearmanCorrelation(dl, dp);
  // Retrieval.
  std::vector<double> nn, floor, match;
  const Eigen::VectorXd ref_sq = sr.rowwise().squaredNorm();
  for (long i = 0; i < n; ++i) {
    const Eigen::VectorXd d2 = ref_sq - 2.0 * sr * sq.row(i).transpose();
    Eigen::Index best;
    d2.minCoeff(&best);
    nn.push_back(100.0 * (query_r[i] - reference_r[best]).norm());
    double f = INFINITY;
    for (const auto& r : reference_r) f = std::min(f, (query_r[i] - r).norm());
    floor.push_back(100.0 * f);
    match.push_back((sq.row(i) - pq.row(i)).norm());
  }
  q.nn_median_cm = Quantile(nn, 0.5);
  q.nn_mean_cm = std::accumulate(nn.begin(), nn.end(), 0.0) / nn.size();
  q.nn_p90_cm = Quantile(nn, 0.9);
  q.nn_floor_median_cm = Quantile(floor, 0.5);
  q.match_median = Quantile(match, 0.5);
  q.match_mean = std::accumulate(match.begin(), match.end(), 0.0) / match.size();
  return q;
}

}  // namespace cwp
