#include "cwp/evaluation/evaluation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/test_paths.h"

namespace cwp {
namespace {

using json = nlohmann::json;

EvaluationOptions RealFlight(const std::string& vehicle) {
  EvaluationOptions o;
  o.scenario = ScenarioOptions::RealFlight();
  o.vehicle = vehicle;
  o.seed = 7;
  return o;
}

// A small scenario for the quick tests: 8 starts in the y-z plane.
EvaluationOptions Small(const std::string& vehicle) {
  EvaluationOptions o = RealFlight(vehicle);
  o.scenario.grid_points = {1, 3, 3};
  o.scenario.num_starts = 8;
  o.random_starts = 4;
  return o;
}

ControllerFactory Constant(Eigen::Vector3d v) {
  return [v] { return [v](const Observation&) { return v; }; };
}

void ExpectPbvsConvergesEverywhere(const std::string& vehicle) {
  const EvaluationOptions o = RealFlight(vehicle);
  const auto t0 = std::chrono::steady_clock::now();
  const auto s = Evaluate(o, MakePbvsController(TargetPosition(o.scenario)), {}, "pbvs");
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "[ info ] %s: %zu runs (97 grid + 20 random) in %.3f s wall; grid rate %.3f, "
      "median final error %.4f m, median time to converge %.2f s, median path ratio "
      "%.4f\n",
      vehicle.c_str(), s.runs.size(), wall, s.grid.convergence_rate, s.grid.median_final_error_m,
      s.grid.median_time_to_converge_s, s.grid.median_path_ratio);
  ASSERT_EQ(s.runs.size(), 117u);
  EXPECT_EQ(s.grid.runs, 97);
  EXPECT_EQ(s.random.runs, 20);
  EXPECT_EQ(s.overall.runs, 117);
  EXPECT_DOUBLE_EQ(s.grid.convergence_rate, 1.0);
  EXPECT_DOUBLE_EQ(s.random.convergence_rate, 1.0);
  EXPECT_DOUBLE_EQ(s.overall.convergence_rate, 1.0);
  for (const auto& r : s.runs) {
    EXPECT_TRUE(r.converged) << r.start_set << " " << r.start_index;
    EXPECT_LT(r.final_error_m, 0.05) << r.start_set << " " << r.start_index;
    EXPECT_GE(r.time_to_converge_s, 0.0);
    EXPECT_LE(r.time_to_converge_s + o.converge_hold_s, o.time_limit_s + 1e-9);
    EXPECT_LE(r.max_command_m_s, std::sqrt(3.0) * 0.5 + 1e-12);  // PBVS saturation
    EXPECT_GE(r.path_ratio, 1.0 - 0.05 / r.straight_line_m - 1e-9);
  }
}

TEST(Evaluation, PbvsConvergesFromEveryStartKinematic) {
  ExpectPbvsConvergesEverywhere("kinematic");
}
TEST(Evaluation, PbvsConvergesFromEveryStartQuadrotor) {
  ExpectPbvsConvergesEverywhere("quadrotor");
}

TEST(Evaluation, PbvsKinematicPathIsStraightFromAxisStarts) {
  const EvaluationOptions o = RealFlight("kinematic");
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  const auto s = Evaluate(o, MakePbvsController(r_star), {}, "pbvs");
  int axis_starts = 0;
  for (const auto& r : s.runs) {
    const Eigen::Vector3d d = r.start - r_star;
    const int nonzero = (d.array().abs() > 1e-12).count();
    if (nonzero != 1 || r.start_set != "grid") continue;
    ++axis_starts;
    // Straight line towards r*, stopped inside the 5 cm ball: path = d0 - e_final.
    EXPECT_NEAR(r.path_length_m, r.straight_line_m - r.final_error_m, 1e-9);
    EXPECT_NEAR(r.path_ratio, 1.0, 0.05 / r.straight_line_m + 1e-9);
  }
  EXPECT_GE(axis_starts, 6);  // +-x, +-z and the y points on the axis
}

TEST(Evaluation, ZeroControllerNeverConverges) {
  EvaluationOptions o = Small("kinematic");
  const auto s = Evaluate(o, Constant(Eigen::Vector3d::Zero()), {}, "zero");
  EXPECT_EQ(s.overall.converged, 0);
  EXPECT_DOUBLE_EQ(s.overall.convergence_rate, 0.0);
  EXPECT_TRUE(std::isnan(s.overall.median_time_to_converge_s));
  for (const auto& r : s.runs) {
    EXPECT_FALSE(r.converged);
    EXPECT_EQ(r.time_to_converge_s, -1.0);
    EXPECT_NEAR(r.final_error_m, r.straight_line_m, 1e-12);
    EXPECT_EQ(r.steps, 900);
    EXPECT_DOUBLE_EQ(r.path_length_m, 0.0);
  }
}

TEST(Evaluation, DivergingControllerRunsToTheTimeLimitWithoutTheDivergenceCheck) {
  for (const std::string vehicle : {"kinematic", "quadrotor"}) {
    EvaluationOptions o = Small(vehicle);
    o.time_limit_s = 10.0;
    o.divergence_factor = 0.0;
    const Eigen::Vector3d r_star = TargetPosition(o.scenario);
    const ControllerFactory diverge = [r_star] {
      return [r_star](const Observation& obs) -> Eigen::Vector3d {
        return 0.5 * (obs.true_state.p_WB - r_star);
      };
    };
    const auto s = Evaluate(o, diverge, {}, "diverge");
    EXPECT_EQ(s.overall.converged, 0) << vehicle;
    for (const auto& r : s.runs) {
      EXPECT_FALSE(r.converged);
      EXPECT_EQ(r.steps, 300);
      EXPECT_NEAR(r.duration_s, 10.0, 1e-9);
      EXPECT_GT(r.final_error_m, 10.0 * r.straight_line_m) << vehicle;
      EXPECT_GT(r.path_ratio, 5.0);
    }
  }
}

// The default divergence check ends a run that left the flight area early: at
// the first step beyond max(3 |start - r*|, 1 m), unconverged and counted.
TEST(Evaluation, DivergingControllerEndsWhenItLeavesTheFlightArea) {
  EvaluationOptions o = Small("kinematic");
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  const ControllerFactory diverge = [r_star] {
    return [r_star](const Observation& obs) -> Eigen::Vector3d {
      return 0.5 * (obs.true_state.p_WB - r_star);
    };
  };
  const auto s = Evaluate(o, diverge, {}, "diverge");
  EXPECT_EQ(s.overall.diverged, s.overall.runs);
  for (const auto& r : s.runs) {
    EXPECT_TRUE(r.diverged);
    EXPECT_FALSE(r.converged);
    const double bound = std::max(3.0 * r.straight_line_m, 1.0);
    // Kinematic: |p - r*| = |start - r*| e^{0.5 t}, sampled every 1/30 s.
    EXPECT_GT(r.final_error_m, bound);
    EXPECT_LT(r.final_error_m, bound * std::exp(0.5 / 30.0) + 1e-9);
    EXPECT_LT(r.duration_s, o.time_limit_s);
  }
  // A converging controller never trips it.
  const auto ok = Evaluate(o, MakePbvsController(r_star), {}, "pbvs");
  EXPECT_EQ(ok.overall.diverged, 0);
}

TEST(Evaluation, ConvergenceNeedsTheHoldTime) {
  // Flies through r* at constant speed: inside the 5 cm ball < 2 s (grid starts >= 0.4 m).
  EvaluationOptions o = Small("kinematic");
  o.random_starts = 0;
  const auto s = Evaluate(
      o,
      [&] {
        const Eigen::Vector3d r_star = TargetPosition(o.scenario);
        return [r_star, v = Eigen::Vector3d(), first = true](const Observation& obs) mutable {
          if (first) v = -(obs.true_state.p_WB - r_star) / 4.0;  // reach r* at t = 4 s
          first = false;
          return Eigen::Vector3d(v);
        };
      },
      {}, "flythrough");
  EXPECT_EQ(s.overall.converged, 0);
  for (const auto& r : s.runs) EXPECT_GT(r.final_error_m, r.straight_line_m);

  // A controller that stops exactly at r*: converges, t_c is the entry time.
  const auto s2 = Evaluate(
      o,
      [&] {
        const Eigen::Vector3d r_star = TargetPosition(o.scenario);
        return [r_star](const Observation& obs) -> Eigen::Vector3d {
          const Eigen::Vector3d e = r_star - obs.true_state.p_WB;
          return e.norm() < 1e-9 ? Eigen::Vector3d::Zero()
                                 : Eigen::Vector3d(e.normalized() * std::min(0.25, e.norm() * 30));
        };
      },
      {}, "stop");
  EXPECT_DOUBLE_EQ(s2.overall.convergence_rate, 1.0);
  for (const auto& r : s2.runs) {
    // Enters the 5 cm ball after (d0 - 0.05) / 0.25 s, then holds 2 s.
    EXPECT_NEAR(r.time_to_converge_s, (r.straight_line_m - 0.05) / 0.25, 1.0 / 30 + 1e-9);
    EXPECT_NEAR(r.duration_s, r.time_to_converge_s + 2.0, 1.0 / 30 + 1e-9);
  }
}

TEST(Evaluation, DeterministicForASeed) {
  EvaluationOptions o = Small("quadrotor");
  o.quadrotor_options.wind_gust_std_m_s = 0.3;
  o.quadrotor_options.velocity_noise_std_m_s = 0.02;
  const auto factory = MakePbvsController(TargetPosition(o.scenario));
  const auto a = Evaluate(o, factory, {}, "pbvs");
  const auto b = Evaluate(o, factory, {}, "pbvs");
  EXPECT_EQ(EvaluationJsonString(a), EvaluationJsonString(b));
  EXPECT_EQ(EvaluationCsvString(a), EvaluationCsvString(b));
  o.threads = 3;
  const auto c = Evaluate(o, factory, {}, "pbvs");
  EXPECT_EQ(EvaluationJsonString(a), EvaluationJsonString(c));
  // Another seed changes the random starts and the wind.
  o.seed = 8;
  const auto d = Evaluate(o, factory, {}, "pbvs");
  EXPECT_NE(EvaluationCsvString(a), EvaluationCsvString(d));
  // The grid starts are the same, but the disturbances differ.
  EXPECT_EQ(a.runs[0].start, d.runs[0].start);
  EXPECT_NE(a.runs[0].final_error_m, d.runs[0].final_error_m);
}

TEST(Evaluation, FreshControllerPerRun) {
  EvaluationOptions o = Small("kinematic");
  int created = 0;
  const auto s = Evaluate(
      o,
      [&created] {
        ++created;
        return [calls = 0](const Observation& obs) mutable -> Eigen::Vector3d {
          // The state must start fresh: calls counts this run's steps only.
          EXPECT_NEAR(obs.t, calls / 30.0, 1e-12);
          ++calls;
          return Eigen::Vector3d::Zero();
        };
      },
      {}, "counter");
  EXPECT_EQ(created, 12);  // 8 grid + 4 random
  EXPECT_EQ(s.runs.size(), 12u);
}

TEST(Evaluation, JsonAndCsvContainEveryRun) {
  EvaluationOptions o = Small("kinematic");
  const auto s = Evaluate(o, MakePbvsController(TargetPosition(o.scenario)), {}, "pbvs, v1");
  const auto dir =
      std::filesystem::path(cwp::testing_util::BinaryDir()) / "test_tmp" / "evaluation";
  std::filesystem::remove_all(dir);
  WriteEvaluationJson(dir / "eval.json", s);
  WriteEvaluationCsv(dir / "eval.csv", s);

  const json j = json::parse(ReadFile(dir / "eval.json"));
  EXPECT_EQ(j["name"], "pbvs, v1");
  EXPECT_EQ(j["seed"], 7);
  EXPECT_EQ(j["options"]["seed"], 7);
  EXPECT_EQ(j["options"]["vehicle"], "kinematic");
  EXPECT_EQ(j["options"]["scenario"]["num_starts"], 8);
  EXPECT_DOUBLE_EQ(j["options"]["converge_radius_m"].get<double>(), 0.05);
  ASSERT_EQ(j["runs"].size(), 12u);
  EXPECT_EQ(j["summary"]["grid"]["runs"], 8);
  EXPECT_EQ(j["summary"]["random"]["runs"], 4);
  EXPECT_EQ(j["summary"]["overall"]["converged"], 12);
  for (size_t i = 0; i < s.runs.size(); ++i) {
    const auto& jr = j["runs"][i];
    const auto& r = s.runs[i];
    EXPECT_EQ(jr["index"], static_cast<int>(i));
    EXPECT_EQ(jr["start_set"], i < 8 ? "grid" : "random");
    EXPECT_DOUBLE_EQ(jr["final_error_m"].get<double>(), r.final_error_m);
    EXPECT_EQ(jr["converged"], r.converged);
    EXPECT_EQ(jr["steps"], r.steps);
    EXPECT_EQ(jr["trajectory"]["t"].size(), r.trajectory.size());
    EXPECT_EQ(jr["trajectory"]["p"].size(), r.trajectory.size());
    EXPECT_GT(r.trajectory.size(), 10u);
    EXPECT_DOUBLE_EQ(jr["trajectory"]["p"][0][1].get<double>(), r.start.y());
  }

  std::istringstream csv(ReadFile(dir / "eval.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line.rfind("name,index,start_set,", 0), 0u);
  const auto columns = std::count(line.begin(), line.end(), ',');
  int rows = 0;
  while (std::getline(csv, line)) {
    // The quoted name holds one comma.
    EXPECT_EQ(line.rfind("\"pbvs, v1\",", 0), 0u) << line;
    EXPECT_EQ(std::count(line.begin(), line.end(), ','), columns + 1) << line;
    ++rows;
  }
  EXPECT_EQ(rows, 12);
}

// Observation::feature: what a controller stores is recorded with each recorded
// sample (and nothing at the final state, where no command is issued).
TEST(Evaluation, ControllerFeaturesAreRecordedWithTheTrajectory) {
  EvaluationOptions o = Small("kinematic");
  o.trajectory_stride = 4;
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  const ControllerFactory pbvs = MakePbvsController(r_star);
  const ControllerFactory reporting = [pbvs, r_star] {
    VelocityController inner = pbvs();
    return [inner, r_star](const Observation& obs) {
      if (obs.feature) *obs.feature = (obs.true_state.p_WB - r_star) * 10.0;
      return inner(obs);
    };
  };
  const EvaluationSummary s = Evaluate(o, reporting, RenderFn(), "reporting");
  for (const auto& run : s.runs) {
    ASSERT_GE(run.trajectory.size(), 2u);
    for (size_t k = 0; k + 1 < run.trajectory.size(); ++k) {
      ASSERT_EQ(run.trajectory[k].feature.size(), 3);
      EXPECT_LT((run.trajectory[k].feature - 10.0 * (run.trajectory[k].p - r_star)).norm(), 1e-12);
    }
    EXPECT_EQ(run.trajectory.back().feature.size(), 0);
  }
  const json j = json::parse(EvaluationJsonString(s));
  const json& f = j["runs"][0]["trajectory"]["feature"];
  ASSERT_EQ(f.size(), j["runs"][0]["trajectory"]["t"].size());
  EXPECT_EQ(f[0].size(), 3u);
  EXPECT_TRUE(f.back().empty());
  // Controllers that record nothing leave no "feature" key.
  const json plain = json::parse(
      EvaluationJsonString(Evaluate(o, MakePbvsController(r_star), RenderFn(), "pbvs")));
  EXPECT_FALSE(plain["runs"][0]["trajectory"].contains("feature"));
}

// A distributed evaluation: each of 3 shards flies its runs (one in three, the
// held-out and extrapolation starts included), rank 0 merges the others' JSON;
// the merged files equal one process's byte for byte, features, unconverged
// runs (null time to converge) and all.
TEST(Evaluation, ShardsMergeIntoTheOneProcessEvaluation) {
  EvaluationOptions o = Small("kinematic");
  o.extrapolation_starts = 2;
  o.trajectory_stride = 3;
  o.time_limit_s = 3.0;  // some runs end unconverged
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  const ControllerFactory pbvs = MakePbvsController(r_star);
  const ControllerFactory reporting = [pbvs, r_star] {
    VelocityController inner = pbvs();
    return [inner, r_star](const Observation& obs) {
      if (obs.feature) *obs.feature = (obs.true_state.p_WB - r_star) / 3.0;
      return inner(obs);
    };
  };
  const EvaluationSummary one = Evaluate(o, reporting, RenderFn(), "sharded");
  ASSERT_GT(one.overall.runs - one.overall.converged, 0);
  CameraFactory none;
  std::vector<EvaluationSummary> shards;
  for (int r = 0; r < 3; ++r)
    shards.push_back(EvaluateWithCameras(o, reporting, none, "sharded", {}, {r, 3}));
  int flown = 0;
  for (const RunResult& run : shards[1].runs) flown += run.steps > 0;
  EXPECT_EQ(flown, (one.overall.runs + 1) / 3);  // runs 1, 4, 7, ...
  EvaluationSummary merged = shards[0];
  for (int r = 1; r < 3; ++r)
    MergeShardRuns(ShardRunsJsonString(shards[r], {r, 3}), {r, 3}, "rank", &merged);
  EXPECT_EQ(EvaluationJsonString(merged), EvaluationJsonString(one));
  EXPECT_EQ(EvaluationCsvString(merged), EvaluationCsvString(one));
  // Runs that are not the shard's, or text that is not runs: refused by name.
  EvaluationSummary other = shards[0];
  const std::string rank1 = ShardRunsJsonString(shards[1], {1, 3});
  try {
    MergeShardRuns(rank1, {2, 3}, "rank 2's runs", &other);
    ADD_FAILURE() << "rank 1's runs were taken as rank 2's";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("rank 2's runs: run 1 is not one of its runs"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(MergeShardRuns("[{\"index\": 1}]", {1, 3}, "rank 1's runs", &other), Error);
  EXPECT_THROW(MergeShardRuns("{", {1, 3}, "rank 1's runs", &other), Error);
  EXPECT_THROW(EvaluateWithCameras(o, reporting, none, "sharded", {}, {3, 3}), Error);
}

TEST(Evaluation, OptionsValidation) {
  auto expect_error = [](auto mutate, const std::string& field) {
    EvaluationOptions o;
    mutate(o);
    try {
      o.Validate();
      ADD_FAILURE() << "no error for " << field;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  EXPECT_NO_THROW(EvaluationOptions().Validate());
  expect_error([](auto& o) { o.vehicle = "plane"; }, "vehicle");
  expect_error([](auto& o) { o.control_rate_hz = 0; }, "control_rate_hz");
  expect_error([](auto& o) { o.control_rate_hz = std::nan(""); }, "control_rate_hz");
  expect_error([](auto& o) { o.time_limit_s = -1; }, "time_limit_s");
  expect_error([](auto& o) { o.time_limit_s = 0.01; }, "time_limit_s");
  expect_error([](auto& o) { o.converge_radius_m = 0; }, "converge_radius_m");
  expect_error([](auto& o) { o.converge_hold_s = -1; }, "converge_hold_s");
  expect_error([](auto& o) { o.converge_hold_s = 30; }, "converge_hold_s");
  expect_error([](auto& o) { o.random_starts = -1; }, "random_starts");
  expect_error([](auto& o) { o.trajectory_stride = -1; }, "trajectory_stride");
  expect_error([](auto& o) { o.threads = 0; }, "threads");
  expect_error([](auto& o) { o.scenario.num_starts = 0; }, "num_starts");
  expect_error(
      [](auto& o) {
        o.vehicle = "quadrotor";
        o.quadrotor_params.mass_kg = -1;
      },
      "mass");
  EvaluationOptions o;
  o.time_limit_s = 0;
  EXPECT_THROW(Evaluate(o, Constant(Eigen::Vector3d::Zero()), {}, "x"), Error);
  EXPECT_THROW(Evaluate(EvaluationOptions(), ControllerFactory(), {}, "x"), Error);
  // A non-finite command is reported, not flown.
  EXPECT_THROW(
      Evaluate(Small("kinematic"), Constant(Eigen::Vector3d(std::nan(""), 0, 0)), {}, "nan"),
      Error);
}

TEST(Evaluation, ObservationImageIsTheFrameOfTheCurrentState) {
  EvaluationOptions o = Small("kinematic");
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  // No camera: the image is empty.
  int checked = 0;
  Evaluate(
      o,
      [&] {
        return [&](const Observation& obs) {
          EXPECT_TRUE(obs.image.empty());
          ++checked;
          return PbvsCommand(obs.true_state.p_WB, r_star, {});
        };
      },
      RenderFn(), "no camera");
  EXPECT_GT(checked, 0);

  // A fake camera encoding x, y, z (cm from r*, offset 128) in three pixels.
  const RenderFn fake = [r_star](const VehicleState& s) {
    GrayImage img(4, 2, 0);
    const Eigen::Vector3d d = s.p_WB - r_star;
    img.at(0, 0) = static_cast<std::uint8_t>(std::lround(128 + 100 * d.y()));
    img.at(1, 1) = static_cast<std::uint8_t>(std::lround(128 + 100 * d.z()));
    img.at(3, 1) = static_cast<std::uint8_t>(std::lround(128 + 100 * d.x()));
    return img;
  };
  checked = 0;
  const auto s = Evaluate(
      o,
      [&] {
        return [&](const Observation& obs) {
          EXPECT_EQ(obs.image.width, 4);
          EXPECT_EQ(obs.image.height, 2);
          const Eigen::Vector3d d = obs.true_state.p_WB - r_star;
          EXPECT_EQ(obs.image.at(0, 0), std::lround(128 + 100 * d.y())) << obs.t;
          EXPECT_EQ(obs.image.at(1, 1), std::lround(128 + 100 * d.z())) << obs.t;
          EXPECT_EQ(obs.image.at(3, 1), std::lround(128 + 100 * d.x())) << obs.t;
          ++checked;
          // An image-only controller: servo on the two pixels.
          const double ey = (obs.image.at(0, 0) - 128) / 100.0;
          const double ez = (obs.image.at(1, 1) - 128) / 100.0;
          const double ex = (obs.image.at(3, 1) - 128) / 100.0;
          return Eigen::Vector3d(-0.6 * ex, -0.6 * ey, -0.6 * ez);
        };
      },
      fake, "fake camera");
  EXPECT_GT(checked, 100);
  EXPECT_DOUBLE_EQ(s.overall.convergence_rate, 1.0);
}

TEST(Evaluation, CameraFactoryGivesEachRunItsOwnSeededCamera) {
  EvaluationOptions o = Small("kinematic");
  o.threads = 2;
  const Eigen::Vector3d r_star = TargetPosition(o.scenario);
  std::mutex mu;
  std::vector<std::pair<int, std::uint64_t>> made;
  const CameraFactory factory = [&](int run, std::uint64_t seed) -> RenderFn {
    {
      std::lock_guard<std::mutex> lock(mu);
      made.emplace_back(run, seed);
    }
    // A stateful camera: refuses time going backwards and counts its frames.
    auto last_t = std::make_shared<double>(-1.0);
    auto frames = std::make_shared<int>(0);
    return [last_t, frames](const VehicleState& s) {
      if (s.t < *last_t) throw Error("camera reused across runs");
      *last_t = s.t;
      return GrayImage(2, 1, static_cast<std::uint8_t>(std::min(255, (*frames)++)));
    };
  };
  int first_frames = 0;
  const auto s = EvaluateWithCameras(
      o,
      [&] {
        return [&, k = 0](const Observation& obs) mutable {
          // Each run's camera starts at frame 0.
          EXPECT_EQ(obs.image.at(0, 0), std::min(255, k));
          if (k++ == 0) ++first_frames;
          return PbvsCommand(obs.true_state.p_WB, r_star, {});
        };
      },
      factory, "stateful camera");
  ASSERT_EQ(made.size(), s.runs.size());
  std::sort(made.begin(), made.end());
  for (size_t i = 0; i < made.size(); ++i) {
    EXPECT_EQ(made[i].first, static_cast<int>(i));
    EXPECT_EQ(made[i].second, RunSeed(o.seed, static_cast<int>(i)));
  }
  EXPECT_EQ(first_frames, static_cast<int>(s.runs.size()));
  EXPECT_DOUBLE_EQ(s.overall.convergence_rate, 1.0);
}

}  // namespace
}  // namespace cwp
