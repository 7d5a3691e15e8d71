#include "cwp/vision/encoder.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/test_temp.h"
#include "cwp/flightdata/collect.h"
#include "cwp/learn/threads.h"
#include "cwp/render/camera.h"
#include "cwp/render/scene_renderer.h"
#include "cwp/vision/encoder_nets.h"
#include "cwp/vision/mlvs.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;

EncoderOptions Tiny() {
  EncoderOptions o;
  o.input_width = 32;
  o.input_height = 24;
  o.width_multiplier = 0.25;
  o.position_hidden = 64;
  return o;
}

GrayImage Noise(int w, int h, int seed) {
  GrayImage g(w, h);
  for (size_t i = 0; i < g.pixels.size(); ++i)
    g.pixels[i] = static_cast<std::uint8_t>((i * 37 + seed * 101) % 251);
  return g;
}

TEST(EncoderTest, ShapesAndDeterminism) {
  const ImageEncoder a(Tiny(), 3), b(Tiny(), 3), c(Tiny(), 4);
  const GrayImage img = Noise(32, 24, 1);
  const Eigen::VectorXd sa = a.Encode(img);
  EXPECT_EQ(sa.size(), 32);
  EXPECT_EQ(sa, b.Encode(img));
  EXPECT_GT((sa - c.Encode(img)).norm(), 1e-4);
  // A frame of another size is area-resized first; batches equal single calls.
  const Eigen::MatrixXd batch = a.EncodeBatch({img, Noise(64, 48, 2), img}, 2);
  ASSERT_EQ(batch.rows(), 3);
  ASSERT_EQ(batch.cols(), 32);
  EXPECT_NEAR((batch.row(0).transpose() - sa).norm(), 0.0, 1e-5);
  EXPECT_NEAR((batch.row(2) - batch.row(0)).norm(), 0.0, 1e-6);
  EXPECT_EQ(a.EmbedPosition({1, 2, 3}).size(), 32);
  EXPECT_GT(a.num_image_parameters(), 100000);
  EXPECT_GT(a.num_position_parameters(), 1000);
  EncoderOptions bad = Tiny();
  bad.width_multiplier = 0;
  EXPECT_THROW(ImageEncoder(bad, 1), Error);
}

TEST(EncoderTest, FoldingBatchNormKeepsTheOutput) {
  torch::manual_seed(3);
  ResNetEncoder net(0.25, 32);
  // Non-trivial running statistics: a few training-mode passes.
  net->train();
  for (int i = 0; i < 3; ++i) net->forward(torch::randn({8, 1, 24, 32}) * 2 + 0.5);
  net->eval();
  const torch::Tensor x = torch::randn({2, 1, 24, 32});
  const torch::Tensor before = net->forward(x);
  net->FuseBatchNorm();
  const torch::Tensor after = net->forward(x);
  EXPECT_LT((before - after).abs().max().item<double>(),
            1e-4 * (1 + before.abs().max().item<double>()));
}

TEST(EncoderTest, LossTermsOnAHandComputedPair) {
  const torch::Tensor psi = torch::tensor({0.0f, 0.0f, 3.0f, 4.0f}).reshape({2, 2});
  const torch::Tensor phi = torch::tensor({0.0f, 0.0f, 0.0f, 1.0f}).reshape({2, 2});
  const torch::Tensor r = torch::tensor({0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 2.0f}).reshape({2, 3});
  const MetricLossTerms t = MetricLoss(psi, phi, r);
  // |r_j - r_k| = [[0,2],[2,0]], |phi_j - phi_k| = [[0,1],[1,0]]: (0 + 1 + 1 + 0) / 4.
  EXPECT_NEAR(t.phi.item<double>(), 0.5, 1e-5);
  // |psi_j - phi_k| = [[0,1],[5,sqrt 18]]: (0 + 0 + 16 + 18) / 4.
  EXPECT_NEAR(t.psi.item<double>(), 8.5, 1e-4);
  // |psi_j - psi_k| = [[0,5],[5,0]]: (0 + 16 + 16 + 0) / 4.
  EXPECT_NEAR(t.cross.item<double>(), 8.0, 1e-4);
  EXPECT_NEAR(t.total().item<double>(), 17.0, 1e-4);
}

TEST(EncoderTest, InteractionMatrixMatchesCentralDifferences) {
  ImageEncoder e(Tiny(), 5);
  e.SetPositionNormalization({1.5, 0.0, 1.5}, {0.2, 0.5, 0.3});
  for (const Eigen::Vector3d& r :
       {Eigen::Vector3d(1.5, 0.0, 1.5), Eigen::Vector3d(1.3, 0.4, 1.2)}) {
    const Eigen::MatrixXd L = e.PositionJacobian(r);
    ASSERT_EQ(L.rows(), 32);
    ASSERT_EQ(L.cols(), 3);
    const double h = 2e-4;  // small: phi is piecewise linear (ReLU), float32
    Eigen::MatrixXd fd(32, 3);
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d dr = Eigen::Vector3d::Zero();
      dr(k) = h;
      fd.col(k) = (e.EmbedPosition(r + dr) - e.EmbedPosition(r - dr)) / (2 * h);
    }
    EXPECT_LT((L - fd).cwiseAbs().maxCoeff(), 1e-2 * L.cwiseAbs().maxCoeff());
    // MLVS's gain is the pseudo-inverse: gain * L = I (3x3).
    const Eigen::MatrixXd G = MlvsGainMatrix(e, r);
    EXPECT_LT((G * L - Eigen::Matrix3d::Identity()).norm(), 1e-6);
  }
}

TEST(EncoderTest, Correlations) {
  EXPECT_NEAR(PearsonCorrelation({1, 2, 3, 4}, {2, 4, 6, 8}), 1.0, 1e-12);
  EXPECT_NEAR(PearsonCorrelation({1, 2, 3, 4}, {4, 3, 2, 1}), -1.0, 1e-12);
  EXPECT_NEAR(SpearmanCorrelation({1, 2, 3, 4}, {1, 4, 9, 100}), 1.0, 1e-12);
  // Ties take average ranks: x ranks (1.5, 1.5, 3), y ranks (1, 2, 3).
  EXPECT_NEAR(SpearmanCorrelation({5, 5, 7}, {1, 2, 3}), 0.8660254037844386, 1e-12);
}

fs::path SmallDatasetPath() { return cwp::testing_util::TestTempPath("encoder_test_data.h5"); }

// A small simulated dataset: 8 PBVS flights of the kinematic vehicle, 32x24 frames
// (written to SmallDatasetPath()).
const FlightDataset& SmallDataset() {
  static const FlightDataset data = [] {
    CollectOptions o;
    o.scenario = ScenarioOptions::RealFlight();
    o.scenario.grid_points = {2, 3, 3};
    o.scenario.num_starts = 12;
    o.vehicle = "kinematic";
    o.max_duration_s = 4.0;
    o.seed = 2;
    SceneOptions so;
    so.painting_centre_W = TargetPosition(o.scenario);
    so.painting_centre_W.x() = 0.0;
    const SceneRenderer renderer(so, CameraIntrinsics::TelloEdu().Scaled(32, 24));
    const fs::path path = SmallDatasetPath();
    {
      FlightDatasetWriter w(path);
      Collect(o, renderer.MakeRenderFn(CameraMount()), w);
      w.Finish();
    }
    return ReadFlightDataset(path);
  }();
  return data;
}

// The weights file a training directory's checkpoint.json names.
fs::path CheckpointWeights(const fs::path& dir) {
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir / "checkpoint.json"));
  return dir / j.at("weights").get<std::string>();
}

EncoderTrainOptions SmallTraining() {
  EncoderTrainOptions o;
  o.encoder = Tiny();
  o.epochs = 4;
  o.batch_size = 32;
  o.frame_stride = 2;
  o.validation_fraction = 0.25;
  o.learning_rate = 2e-3;
  o.seed = 11;
  return o;
}

TEST(EncoderTest, TrainingLearnsTheMetric) {
  ConfigureThreads(2);
  const fs::path dir = cwp::testing_util::TestTempPath("encoder_test_train");
  fs::remove_all(dir);
  const EncoderTrainSummary s = TrainEncoder(SmallTraining(), SmallDataset(), dir, false);
  ASSERT_EQ(s.history.size(), 4u);
  EXPECT_EQ(s.val_trajectories.size(), 3u);
  EXPECT_LT(s.history.back().train_loss, 0.5 * s.history.front().train_loss);
  EXPECT_LT(s.history.back().val_loss, s.history.front().val_loss);
  // Stated threshold: on held-out flights latent distance ranks like position distance.
  EXPECT_GT(s.quality.spearman, 0.8) << s.quality.pearson;
  EXPECT_GT(s.quality.pearson, 0.8);
  // Retrieval within 10 cm of the data's own spacing (held-out flights lie between
  // training ones: the position-nearest training frame is ~11 cm away here).
  EXPECT_LT(s.quality.nn_median_cm, s.quality.nn_floor_median_cm + 10.0);
  EXPECT_LT(s.quality.match_median, 0.5);
  EXPECT_TRUE(fs::exists(dir / "encoder.pt"));
  // The saved encoder reproduces the trained one.
  const ImageEncoder loaded = ImageEncoder::Load(dir);
  EXPECT_EQ(loaded.options().input_width, 32);
  const auto& img = SmallDataset().trajectories[0].images[0];
  EXPECT_GT(loaded.Encode(img).norm(), 0.0);
}

TEST(EncoderTest, ResumeEqualsAnUninterruptedRunAndCorruptionIsRefused) {
  ConfigureThreads(1);
  EncoderTrainOptions o = SmallTraining();
  o.epochs = 2;
  const fs::path a = cwp::testing_util::TestTempPath("encoder_test_a");
  const fs::path b = cwp::testing_util::TestTempPath("encoder_test_b");
  fs::remove_all(a);
  fs::remove_all(b);
  TrainEncoder(o, SmallDataset(), a, false);
  // Interrupt halfway through epoch 2, then resume.
  int calls = 0;
  const EncoderTrainSummary cut =
      TrainEncoder(o, SmallDataset(), b, false, [&](const EncoderTrainProgress& p) {
        ++calls;
        return !(p.epoch == 2 && p.step == p.steps / 2);
      });
  EXPECT_TRUE(cut.interrupted);
  EXPECT_FALSE(fs::exists(b / "encoder.pt"));
  const EncoderTrainSummary resumed = TrainEncoder(o, SmallDataset(), b, true);
  EXPECT_EQ(resumed.resumed_from_epoch, 1);
  ASSERT_EQ(resumed.history.size(), 2u);
  const ImageEncoder ea = ImageEncoder::Load(a), eb = ImageEncoder::Load(b);
  const auto& img = SmallDataset().trajectories[1].images[5];
  EXPECT_EQ(ea.Encode(img), eb.Encode(img));
  EXPECT_EQ(ea.EmbedPosition({1.4, 0.2, 1.6}), eb.EmbedPosition({1.4, 0.2, 1.6}));

  // A corrupted checkpoint: one flipped byte in the weights checkpoint.json names.
  const fs::path weights = CheckpointWeights(b);
  {
    std::fstream f(weights, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(fs::file_size(weights) / 2));
    f.put('\x5a');
  }
  try {
    TrainEncoder(o, SmallDataset(), b, true);
    FAIL() << "corrupted checkpoint accepted";
  } catch (const EncoderCheckpointError& e) {  // cwp run starts over on this type
    EXPECT_NE(std::string(e.what()).find(weights.filename().string()), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("SHA-256 does not match checkpoint.json"),
              std::string::npos)
        << e.what();
  }
  // Frames read from the file one trajectory at a time, the numeric data without
  // images: the same training, byte for byte.
  const fs::path c = cwp::testing_util::TestTempPath("encoder_test_c");
  fs::remove_all(c);
  const FlightDataset numeric = ReadFlightDataset(SmallDatasetPath(), FrameImages::kNone);
  const FlightFrameReader reader(SmallDatasetPath());
  const EncoderTrainSummary streamed = TrainEncoder(o, numeric, FramesOf(reader), c, false);
  EXPECT_EQ(ReadFile(c / "encoder.pt"), ReadFile(a / "encoder.pt"));
  EXPECT_EQ(streamed.quality.spearman, resumed.quality.spearman);
  EXPECT_EQ(streamed.quality.nn_median_cm, resumed.quality.nn_median_cm);
  // Frames that do not match the data (one missing): refused, naming the trajectory.
  const TrajectoryFrames short_frames = [&](int k, int stride) {
    std::vector<GrayImage> v = reader.Read(k, stride);
    if (k == 3) v.pop_back();
    return v;
  };
  try {
    TrainEncoder(o, numeric, short_frames, c, false);
    FAIL() << "mismatched frames accepted";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("trajectory 3 has"), std::string::npos) << what;
    EXPECT_NE(what.find("frames of another data set"), std::string::npos) << what;
  }
  // Other options: refused.
  EncoderTrainOptions other = o;
  other.learning_rate = 1e-4;
  EXPECT_THROW(TrainEncoder(other, SmallDataset(), a, true), EncoderCheckpointError);
  // A truncated encoder.pt: refused on load, naming the file.
  fs::resize_file(a / "encoder.pt", fs::file_size(a / "encoder.pt") / 2);
  try {
    ImageEncoder::Load(a);
    FAIL() << "truncated encoder accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("encoder.pt"), std::string::npos) << e.what();
  }
}

// Rewrites the JSON file `p` with `edit` applied.
template <typename F>
void EditJson(const fs::path& p, F edit) {
  nlohmann::json j = nlohmann::json::parse(ReadFile(p));
  edit(j);
  WriteFileAtomic(p, j.dump(1));
}

std::string LoadError(const fs::path& dir) {
  try {
    ImageEncoder::Load(dir);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

// A hidden width of 200,000 would make phi 40 G weights; it is refused from
// encoder.json before any network is built, as are non-integers and overflows.
TEST(EncoderTest, OptionsPastTheCapsAreRefusedBeforeBuilding) {
  const fs::path dir = cwp::testing_util::TestTempPath("encoder_test_caps");
  fs::remove_all(dir);
  ImageEncoder(Tiny(), 1).Save(dir);
  const fs::path meta = dir / "encoder.json";
  const std::string good = ReadFile(meta);
  EditJson(meta, [](nlohmann::json& j) { j["options"]["position_hidden"] = 200000; });
  EXPECT_EQ(LoadError(dir),
            meta.string() + ": options.position_hidden must be in [1, 4096], got 200000");
  WriteFileAtomic(meta, good);
  EditJson(meta, [](nlohmann::json& j) { j["options"]["latent_dim"] = 64.7; });
  EXPECT_EQ(LoadError(dir), meta.string() + ": options.latent_dim must be an integer, got 64.7");
  WriteFileAtomic(meta, good);
  EditJson(meta, [](nlohmann::json& j) { j["options"]["input_width"] = 4294967297ull; });
  EXPECT_EQ(LoadError(dir),
            meta.string() + ": options.input_width must be in [16, 1024], got 4294967297");
  WriteFileAtomic(meta, good);
  EXPECT_NO_THROW(ImageEncoder::Load(dir));
  fs::remove_all(dir);
}

// A checkpoint claiming epoch 999 of a 1-epoch training is refused before its
// weights are loaded, and nothing in the directory changes.
TEST(EncoderTest, CheckpointEpochPastTheConfiguredEpochsIsRefused) {
  ConfigureThreads(1);
  EncoderTrainOptions o = SmallTraining();
  o.epochs = 1;
  const fs::path dir = cwp::testing_util::TestTempPath("encoder_test_epoch");
  fs::remove_all(dir);
  TrainEncoder(o, SmallDataset(), dir, false);
  const fs::path meta = dir / "checkpoint.json";
  ASSERT_TRUE(fs::exists(meta));
  EditJson(meta, [](nlohmann::json& j) { j["epoch"] = 999; });
  const std::string encoder_json = ReadFile(dir / "encoder.json");
  const fs::path weights = CheckpointWeights(dir);
  const auto checkpoint_time = fs::last_write_time(weights);
  try {
    TrainEncoder(o, SmallDataset(), dir, true);
    FAIL() << "epoch 999 of 1 accepted";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), (meta.string() + ": epoch must be in [0, 1], got 999").c_str());
  }
  EXPECT_EQ(ReadFile(dir / "encoder.json"), encoder_json);
  EXPECT_EQ(fs::last_write_time(weights), checkpoint_time);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cwp
