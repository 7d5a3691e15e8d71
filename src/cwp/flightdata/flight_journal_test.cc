#include "cwp/flightdata/flight_journal.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "cwp/core/error.h"
#include "cwp/flightdata/flight_dataset.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;

class FlightJournalTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("cwp_flight_journal_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

GrayImage Image(int w, int h, int seed) {
  GrayImage im(w, h);
  std::mt19937 rng(seed);
  for (auto& p : im.pixels) p = static_cast<std::uint8_t>(rng());
  return im;
}

// Writes `frames` frames of one trajectory with images and 2 extra channels.
void WriteFrames(FlightDatasetWriter& w, int first, int frames) {
  for (int i = first; i < first + frames; ++i)
    w.AddFrame(0.05 * i, Eigen::Vector3d(i, 0, 1), Eigen::Vector3d(0, 1, 0),
               Eigen::Vector4d(1, 0, 0, 0), Eigen::Vector3d(0, 0, 0.1 * i), Image(8, 6, i), {},
               {static_cast<double>(i), i % 2 ? std::nan("") : 1.0});
}

// A writer that dies (no Finish, no destructor: _exit) in the middle of its
// second trajectory: the journal gives back every frame it was given.
TEST_F(FlightJournalTest, CrashedWriterRecoversEveryFrame) {
  const fs::path p = dir_ / "flight.h5";
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    auto* w = new FlightDatasetWriter(p, /*journal=*/true);
    w->SetMetadata("{\"k\": 1}", 7, Eigen::Vector3d(1.5, 0, 1.5));
    w->SetExtraColumns({"a", "b"});
    w->BeginTrajectory("one", Eigen::Vector3d(0, 0, 1));
    WriteFrames(*w, 0, 40);
    w->EndTrajectory();
    w->BeginTrajectory("two", Eigen::Vector3d(1, 0, 1));
    WriteFrames(*w, 40, 25);
    ::_exit(0);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_FALSE(fs::exists(p));
  const FlightJournalContents c = ReadFlightJournal(FlightJournalPath(p));
  EXPECT_EQ(c.torn_bytes, 0);
  EXPECT_FALSE(c.ended);
  EXPECT_EQ(RecoverFlightJournal(p), 65);
  EXPECT_FALSE(fs::exists(FlightJournalPath(p)));
  const FlightDataset d = ReadFlightDataset(p);
  ASSERT_EQ(d.trajectories.size(), 2u);
  EXPECT_EQ(d.trajectories[0].size(), 40);
  EXPECT_EQ(d.trajectories[1].size(), 25);
  EXPECT_EQ(d.trajectories[1].label, "two");
  EXPECT_EQ(d.seed, 7u);
  ASSERT_TRUE(d.r_star.has_value());
  EXPECT_EQ(d.extra_columns, (std::vector<std::string>{"a", "b"}));
  const FlightTrajectory& t = d.trajectories[1];
  EXPECT_EQ(t.t(24), 0.05 * 64);
  EXPECT_EQ(t.v_cmd(24, 2), 0.1 * 64);
  EXPECT_EQ(t.extra(24, 0), 64.0);
  EXPECT_TRUE(std::isnan(t.extra(23, 1)));
  EXPECT_EQ(t.images[24].pixels, Image(8, 6, 64).pixels);
  const auto events = nlohmann::json::parse(d.events_json);
  EXPECT_TRUE(events["recovered_from_journal"].get<bool>());
  EXPECT_THAT(events["end_reason"].get<std::string>(), HasSubstr("interrupted"));
}

// A write torn by the kill (a partial last record) loses that record only; a
// flipped byte inside a record stops the reading there.
TEST_F(FlightJournalTest, TornOrDamagedTailIsDropped) {
  const fs::path p = dir_ / "flight.h5";
  {
    FlightDatasetWriter w(p, /*journal=*/true);
    w.SetExtraColumns({"a", "b"});
    w.BeginTrajectory("one", Eigen::Vector3d(0, 0, 1));
    WriteFrames(w, 0, 10);
  }  // destroyed without Finish: the journal, holding frames, stays
  const fs::path j = FlightJournalPath(p);
  ASSERT_TRUE(fs::exists(j));
  EXPECT_EQ(ReadFlightJournal(j).data.num_frames(), 10);
  const auto size = fs::file_size(j);
  fs::resize_file(j, size - 5);
  const FlightJournalContents torn = ReadFlightJournal(j);
  EXPECT_EQ(torn.data.num_frames(), 9);
  EXPECT_GT(torn.torn_bytes, 0);
  {
    std::fstream f(j, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(size / 2));
    f.put('\x5a');
  }
  EXPECT_LT(ReadFlightJournal(j).data.num_frames(), 9);
  fs::remove(j);
  EXPECT_THROW(RecoverFlightJournal(p), Error);
}

// A finished recording removes its journal; one without frames leaves none.
TEST_F(FlightJournalTest, FinishedOrEmptyRecordingLeavesNoJournal) {
  const fs::path p = dir_ / "flight.h5";
  {
    FlightDatasetWriter w(p, /*journal=*/true);
    w.SetExtraColumns({"a", "b"});
    w.BeginTrajectory("one", Eigen::Vector3d(0, 0, 1));
    WriteFrames(w, 0, 3);
    w.EndTrajectory();
    w.SetEvents("{\"landed\": true}");
    w.Finish();
  }
  EXPECT_TRUE(fs::exists(p));
  EXPECT_FALSE(fs::exists(FlightJournalPath(p)));
  { FlightDatasetWriter w(dir_ / "empty.h5", /*journal=*/true); }
  EXPECT_FALSE(fs::exists(FlightJournalPath(dir_ / "empty.h5")));
}

}  // namespace
}  // namespace cwp
