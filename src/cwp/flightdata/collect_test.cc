#include "cwp/flightdata/collect.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>

#include "cwp/core/error.h"
#include "cwp/core/test_temp.h"

namespace cwp {
namespace {

namespace fs = std::filesystem;

bool TempLeft(const fs::path& target) { return cwp::testing_util::TemporaryLeftBeside(target); }

class CollectTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("cwp_collect_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

/// A tiny fake camera: pixel j encodes position component j % 3 in centimetres.
GrayImage FakeRender(const VehicleState& s) {
  GrayImage im(8, 6);
  for (size_t j = 0; j < im.pixels.size(); ++j)
    im.pixels[j] = static_cast<std::uint8_t>(
        static_cast<long>(std::lround(s.p_WB(static_cast<int>(j % 3)) * 100.0)) & 0xff);
  return im;
}

CollectOptions SmallScenario(const std::string& vehicle) {
  CollectOptions o;
  o.scenario = ScenarioOptions::RealFlight();
  o.scenario.grid_points = {2, 3, 2};
  o.scenario.num_starts = 11;  // 12 points; the one nearest r* left out
  o.vehicle = vehicle;
  o.seed = 5;
  return o;
}

FlightDataset CollectToFile(const CollectOptions& o, const fs::path& p, const RenderFn& render,
                            CollectSummary* summary = nullptr) {
  FlightDatasetWriter w(p);
  const CollectSummary s = Collect(o, render, w);
  w.Finish();
  if (summary) *summary = s;
  return ReadFlightDataset(p);
}

void ExpectSameNumbers(const FlightDataset& a, const FlightDataset& b) {
  ASSERT_EQ(a.trajectories.size(), b.trajectories.size());
  for (size_t k = 0; k < a.trajectories.size(); ++k) {
    const auto &x = a.trajectories[k], &y = b.trajectories[k];
    EXPECT_EQ(x.t, y.t);
    EXPECT_EQ(x.p_WB, y.p_WB);
    EXPECT_EQ(x.v_WB, y.v_WB);
    EXPECT_EQ(x.q_WB, y.q_WB);
    EXPECT_EQ(x.v_cmd, y.v_cmd);
  }
}

class CollectVehicleTest : public CollectTest, public ::testing::WithParamInterface<const char*> {};

TEST_P(CollectVehicleTest, ConvergesFromEveryStartAt30Hz) {
  const CollectOptions o = SmallScenario(GetParam());
  CollectSummary s;
  const FlightDataset d = CollectToFile(o, dir_ / "d.h5", FakeRender, &s);
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  ASSERT_EQ(d.trajectories.size(), 11u);
  EXPECT_EQ(s.trajectories, 11);
  EXPECT_EQ(s.converged, 11);
  EXPECT_FALSE(s.interrupted);
  EXPECT_LT(s.max_final_error_m, 0.02);
  EXPECT_EQ(s.frames, d.num_frames());
  ASSERT_TRUE(d.r_star);
  EXPECT_EQ(*d.r_star, r_star);
  EXPECT_EQ(d.seed, o.seed);
  const auto starts = GridStarts(o.scenario);
  for (size_t k = 0; k < d.trajectories.size(); ++k) {
    const auto& tr = d.trajectories[k];
    EXPECT_EQ(tr.start, starts[k]);
    EXPECT_EQ(tr.p_WB.row(0).transpose(), starts[k]);
    const int n = tr.size();
    EXPECT_LT((tr.p_WB.row(n - 1).transpose() - r_star).norm(), 0.02) << tr.label;
    for (int i = 0; i < n; ++i) EXPECT_NEAR(tr.t(i), i / 30.0, 1e-12);
    // The last 1 s (31 frames) stays within the radius.
    ASSERT_GE(n, 31);
    for (int i = n - 31; i < n; ++i) EXPECT_LT((tr.p_WB.row(i).transpose() - r_star).norm(), 0.02);
    // The images are what the camera saw at each recorded frame.
    ASSERT_EQ(tr.images.size(), static_cast<size_t>(n));
    for (int i = 0; i < n; i += 17) {
      VehicleState st;
      st.p_WB = tr.p_WB.row(i).transpose();
      EXPECT_EQ(tr.images[i].pixels, FakeRender(st).pixels);
    }
    // Without noise the commands are PBVS of the recorded position.
    for (int i = 0; i < n; ++i)
      EXPECT_EQ(tr.v_cmd.row(i).transpose(),
                PbvsCommand(tr.p_WB.row(i).transpose(), r_star, o.pbvs));
    // Unit quaternions; the quadrotor tilts while accelerating, the kinematic model never.
    for (int i = 0; i < n; ++i) EXPECT_NEAR(tr.q_WB.row(i).norm(), 1.0, 1e-9);
    const double tilt = tr.q_WB.middleCols(1, 2).cwiseAbs().maxCoeff();  // |q_x|, |q_y|
    if (o.vehicle == "quadrotor") {
      EXPECT_GT(tilt, 0.01) << tr.label;
    } else {
      EXPECT_EQ(tilt, 0.0) << tr.label;
    }
  }
  // The configuration is embedded and parses back to the same options.
  const auto config = nlohmann::json::parse(d.config_json);
  EXPECT_EQ(config.at("collect"), CollectOptionsToJson(o));
  EXPECT_EQ(CollectOptionsToJson(CollectOptionsFromJson(config.at("collect"))),
            CollectOptionsToJson(o));
}

INSTANTIATE_TEST_SUITE_P(Vehicles, CollectVehicleTest, ::testing::Values("kinematic", "quadrotor"));

TEST_F(CollectTest, DeterministicForASeedAndNoiseChangesCommands) {
  CollectOptions o = SmallScenario("quadrotor");
  o.exploration_noise = 0.2;
  o.quadrotor_options.wind_gust_std_m_s = 0.1;
  const FlightDataset a = CollectToFile(o, dir_ / "a.h5", {});
  const FlightDataset b = CollectToFile(o, dir_ / "b.h5", {});
  ExpectSameNumbers(a, b);
  // Not compared byte for byte: HDF5 may leave uninitialized padding in metadata
  // blocks (seen once in a parallel ctest run); the contents are what must agree.
  EXPECT_EQ(a.config_json, b.config_json);
  EXPECT_EQ(a.seed, b.seed);
  EXPECT_TRUE(a.trajectories[0].images.empty());  // no RenderFn: numeric-only

  CollectOptions quiet = o;
  quiet.exploration_noise = 0.0;
  const FlightDataset c = CollectToFile(quiet, dir_ / "c.h5", {});
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  // With noise the commands deviate from PBVS of the recorded position.
  double dev = 0;
  long count = 0;
  for (const auto& tr : a.trajectories)
    for (int i = 0; i < tr.size(); ++i, ++count)
      dev += (tr.v_cmd.row(i).transpose() - PbvsCommand(tr.p_WB.row(i).transpose(), r_star, o.pbvs))
                 .squaredNorm();
  EXPECT_GT(std::sqrt(dev / count), 0.03);  // sigma = 0.2 * 0.5 = 0.1 per axis, clipped
  EXPECT_NE(a.trajectories[0].v_cmd.row(0), c.trajectories[0].v_cmd.row(0));

  CollectOptions other = o;
  other.seed = 6;
  FlightDatasetWriter w(dir_ / "o.h5");
  Collect(other, {}, w);
  w.Finish();
  const FlightDataset e = ReadFlightDataset(dir_ / "o.h5");
  EXPECT_NE(e.trajectories[0].v_cmd.row(0), a.trajectories[0].v_cmd.row(0));
}

TEST_F(CollectTest, ProgressCanStopAndNothingIsLeftWithoutFinish) {
  const CollectOptions o = SmallScenario("kinematic");
  const fs::path p = dir_ / "DATA.h5";
  int calls = 0;
  {
    FlightDatasetWriter w(p);
    const CollectSummary s = Collect(o, FakeRender, w, [&](const CollectProgress& pr) {
      ++calls;
      EXPECT_EQ(pr.total, 11);
      return pr.trajectory < 2;
    });
    EXPECT_TRUE(s.interrupted);
    EXPECT_EQ(s.trajectories, 3);
    EXPECT_EQ(w.num_trajectories(), 3);
  }  // interrupted: no Finish
  EXPECT_EQ(calls, 3);
  EXPECT_FALSE(fs::exists(p));
  EXPECT_FALSE(TempLeft(p));
}

TEST_F(CollectTest, OptionsValidateAndJsonRejectsUnknownKeys) {
  CollectOptions o;
  o.vehicle = "plane";
  EXPECT_THROW(o.Validate(), Error);
  o = CollectOptions();
  o.camera_rate_hz = 0;
  EXPECT_THROW(o.Validate(), Error);
  EXPECT_THROW(CollectOptionsFromJson(nlohmann::json{{"camera_rate", 30}}), Error);
  EXPECT_THROW(CollectOptionsFromJson(nlohmann::json{{"scenario", {{"preset", "moon"}}}}), Error);
  const CollectOptions sim =
      CollectOptionsFromJson(nlohmann::json{{"scenario", {{"preset", "sim"}}},
                                            {"vehicle", "kinematic"},
                                            {"quadrotor", {{"name", "tello"}}}});
  EXPECT_EQ(GridStarts(sim.scenario).size(), 301u);
  EXPECT_EQ(sim.quadrotor.name, "tello");
  EXPECT_EQ(sim.vehicle, "kinematic");
}

// The message of the cwp::Error that CollectOptionsFromJson throws on `config`.
std::string CollectConfigError(const char* config) {
  try {
    CollectOptionsFromJson(nlohmann::json::parse(config));
  } catch (const Error& e) {
    return e.what();
  }
  return "(accepted)";
}

// json::get<int> converts a float out of int's range (1e300) with undefined
// behaviour and wraps an integer out of range: both are refused, naming the key.
TEST(CollectOptionsJson, RefusesIntegersOutOfRange) {
  EXPECT_EQ(CollectConfigError(R"({"scenario": {"num_starts": 1e300}})"),
            "collect config: collect.scenario.num_starts must be an integer, got 1e+300");
  EXPECT_EQ(
      CollectConfigError(R"({"scenario": {"num_starts": 4294967297}})"),
      "collect config: collect.scenario.num_starts must be in [1, 2147483647], got 4294967297");
  EXPECT_EQ(CollectConfigError(R"({"scenario": {"grid_points": [3, -1e20, 3]}})"),
            "collect config: collect.scenario.grid_points[1] must be an integer, got -1e+20");
  EXPECT_EQ(CollectConfigError(R"({"seed": -1})"),
            "collect config: collect.seed must be >= 0, got -1");
  EXPECT_EQ(CollectConfigError(R"({"seed": 2e19})"),
            "collect config: collect.seed must be an integer, got 2e+19");
  // Integers are integers: 12.0 is refused too (docs/inputs.md); 12 reads.
  EXPECT_EQ(CollectConfigError(R"({"seed": 12.0})"),
            "collect config: collect.seed must be an integer, got 12.0");
  const CollectOptions o = CollectOptionsFromJson(
      nlohmann::json::parse(R"({"seed": 12, "scenario": {"num_starts": 5}})"));
  EXPECT_EQ(o.seed, 12u);
  EXPECT_EQ(o.scenario.num_starts, 5);
}

TEST_F(CollectTest, ExportedTrajectoriesPassValidate) {
  const FlightDataset d = CollectToFile(SmallScenario("kinematic"), dir_ / "d.h5", {});
  const Dataset ds = ToTrajectoryDataset(d);
  EXPECT_NO_THROW(ds.Validate());
  const std::string csv = FormatCsv(ds);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "traj,t,x1,x2,x3,u1,u2,u3");
  // x -> 0 at the end of every trajectory.
  for (const auto& tr : ds.trajectories) EXPECT_LT(tr.x.row(tr.size() - 1).norm(), 0.02);
}

// Measurement (target: the 97-trajectory preset, incl. rendering, under a minute).
TEST_F(CollectTest, TimeToCollectTheRealFlightPreset) {
  CollectOptions o;  // RealFlight, quadrotor Quad450
  CollectSummary s;
  const auto t0 = std::chrono::steady_clock::now();
  CollectToFile(o, dir_ / "real.h5", {}, &s);
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "[ measure  ] RealFlight preset, quadrotor, no images: %d trajectories, %ld frames, "
      "%d converged, collect %.3f s, collect+write+read %.3f s, file %.1f kB\n",
      s.trajectories, s.frames, s.converged, s.wall_time_s, total,
      fs::file_size(dir_ / "real.h5") / 1e3);
  RecordProperty("collect_seconds", std::to_string(s.wall_time_s));
  EXPECT_EQ(s.trajectories, 97);
  EXPECT_EQ(s.converged, 97);

  // With a 64x64 fake camera (HDF5 compression cost, not the real renderer's).
  double render_s = 0;
  auto render64 = [&render_s](const VehicleState& st) {
    const auto r0 = std::chrono::steady_clock::now();
    GrayImage im(64, 64);
    for (int v = 0; v < 64; ++v)
      for (int u = 0; u < 64; ++u)
        im.at(u, v) = static_cast<std::uint8_t>(
            static_cast<int>(std::lround(128 + 60 * std::sin(u * 0.2 + st.p_WB.y() * 10) +
                                         60 * std::cos(v * 0.2 + st.p_WB.z() * 10))) &
            0xff);
    render_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - r0).count();
    return im;
  };
  FlightDatasetWriter w(dir_ / "img.h5");
  const auto t1 = std::chrono::steady_clock::now();
  const CollectSummary si = Collect(o, render64, w);
  w.Finish();
  const double with_images =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  std::printf(
      "[ measure  ] same with a 64x64 synthetic camera: %ld frames, %.3f s (of which the fake "
      "render %.3f s, so simulation + HDF5 write %.3f s), file %.1f MB\n",
      si.frames, with_images, render_s, with_images - render_s,
      fs::file_size(dir_ / "img.h5") / 1e6);
}

}  // namespace
}  // namespace cwp
