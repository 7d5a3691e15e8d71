#include "cwp/flight/tello_commands.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "cwp/core/error.h"
#include "cwp/core/test_temp.h"
#include "cwp/flightdata/flight_dataset.h"

namespace cwp {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// A flight recorded without frames cannot be replayed through an image
// controller: the data is refused, naming the file, before the controller is
// loaded and before anything is written.
TEST(Replay, AFlightWithoutFramesIsRefusedBeforeAnyOutput) {
  const fs::path dir = testing_util::TestTempPath("replay_no_frames");
  fs::remove_all(dir);
  FlightDataset d;
  FlightTrajectory tr;
  tr.label = "flight0";
  for (int i = 0; i < 5; ++i)
    tr.AddFrame(0.1 * i, Eigen::Vector3d(0, 1, 0), Eigen::Vector3d::Zero(),
                Eigen::Vector4d(1, 0, 0, 0), Eigen::Vector3d::Zero());
  d.trajectories.push_back(tr);
  WriteFlightDataset(dir / "flight.h5", d);
  ReplayCommand c;
  c.data = dir / "flight.h5";
  c.policy = dir / "no_policy";
  c.encoder = dir / "no_encoder";
  c.out = dir / "out";
  c.quiet = true;
  try {
    RunReplayCommand(c);
    FAIL() << "replayed a flight without frames";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("flight.h5"));
    EXPECT_THAT(e.what(), HasSubstr("no images"));
  }
  EXPECT_FALSE(fs::exists(c.out));
}

}  // namespace
}  // namespace cwp
