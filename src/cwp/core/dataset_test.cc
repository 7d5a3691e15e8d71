#include "cwp/core/dataset.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "cwp/core/error.h"
#include "cwp/core/file_util.h"
#include "cwp/core/test_temp.h"

namespace cwp {
namespace {

using ::testing::HasSubstr;

// Expects ParseCsv to throw a cwp::Error whose one-line message contains every
// fragment (the location "name:line:column" and what is wrong).
void ExpectRejected(const std::string& text, const std::vector<std::string>& fragments) {
  try {
    ParseCsv(text, "bad.csv");
    FAIL() << "accepted:\n" << text;
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "message is not one line: " << msg;
    for (const auto& f : fragments) EXPECT_THAT(msg, HasSubstr(f));
  }
}

TEST(DatasetCsv, ParsesHeaderDimensionsAndTrajectories) {
  const std::string text =
      "traj,t,x1,x2,u1\n"
      "a,0,1,2,0.5\n"
      "a,0.1,0.9,1.8,0.4\n"
      "b,0,-1,0,0\n"
      "b,0.5,-0.5,0,1e-3\n"
      "b,1.0,-0.25,0,0\n";
  const Dataset d = ParseCsv(text, "ok.csv");
  EXPECT_EQ(d.n, 2);
  EXPECT_EQ(d.m, 1);
  EXPECT_FALSE(d.has_xdot);
  ASSERT_EQ(d.trajectories.size(), 2u);
  EXPECT_EQ(d.trajectories[0].label, "a");
  EXPECT_EQ(d.trajectories[1].size(), 3);
  EXPECT_DOUBLE_EQ(d.trajectories[1].x(1, 0), -0.5);
  EXPECT_DOUBLE_EQ(d.trajectories[1].u(1, 0), 1e-3);
  EXPECT_EQ(d.num_samples(), 5);
  EXPECT_EQ(d.num_pairs(), 3);
  EXPECT_NO_THROW(d.Validate());
}

TEST(DatasetCsv, OptionalDerivativeColumnsAndNoActions) {
  const Dataset d = ParseCsv("traj,t,x1,dx1\n0,0,1,-1\n0,1,0.5,-0.5\n", "d.csv");
  EXPECT_EQ(d.n, 1);
  EXPECT_EQ(d.m, 0);
  EXPECT_TRUE(d.has_xdot);
  EXPECT_DOUBLE_EQ(d.trajectories[0].xdot(1, 0), -0.5);
}

TEST(DatasetCsv, RoundTripsExactly) {
  Dataset d;
  d.n = 2;
  d.m = 1;
  Trajectory tr;
  tr.label = "run7";
  tr.t = Eigen::VectorXd::LinSpaced(4, 0.0, 0.3);
  tr.x = Eigen::MatrixXd::Random(4, 2) * 1e3;
  tr.u = Eigen::MatrixXd::Random(4, 1) / 3.0;
  d.trajectories.push_back(tr);
  const Dataset back = ParseCsv(FormatCsv(d), "mem");
  ASSERT_EQ(back.trajectories.size(), 1u);
  EXPECT_EQ(back.trajectories[0].x, tr.x);  // %.17g round-trips doubles bit for bit
  EXPECT_EQ(back.trajectories[0].u, tr.u);
  EXPECT_EQ(back.trajectories[0].t, tr.t);
}

TEST(DatasetCsv, RejectsEmptyFile) { ExpectRejected("", {"bad.csv:1:1", "empty file"}); }

TEST(DatasetCsv, RejectsHeaderOnly) {
  ExpectRejected("traj,t,x1,u1\n", {"bad.csv:2:1", "no data rows"});
}

TEST(DatasetCsv, RejectsBadHeaders) {
  ExpectRejected("time,t,x1\n0,0,1\n", {"bad.csv:1:1", "header must start"});
  ExpectRejected("traj,time,x1\n0,0,1\n", {"bad.csv:1:2", "'t'"});
  ExpectRejected("traj,t,x2\n0,0,1\n", {"bad.csv:1:3", "x2", "expected x1"});
  ExpectRejected("traj,t,x1,u1,x2\n0,0,1,2,3\n", {"bad.csv:1:5", "out of order"});
  ExpectRejected("traj,t,x1,y1\n0,0,1,2\n", {"bad.csv:1:4", "unknown header column 'y1'"});
  ExpectRejected("traj,t,u1\n0,0,1\n", {"bad.csv:1:3"});
  ExpectRejected("traj,t,x1,x2,dx1,u1\n0,0,1,2,3,4\n", {"dx columns", "n=2"});
}

TEST(DatasetCsv, RejectsNonNumericCell) {
  ExpectRejected("traj,t,x1,u1\na,0,1,2\na,0.1,abc,2\n",
                 {"bad.csv:3:3", "column x1", "'abc' is not a number"});
  ExpectRejected("traj,t,x1,u1\na,0,1,2\na,0.1,1.5x,2\n", {"bad.csv:3:3", "not a number"});
  ExpectRejected("traj,t,x1,u1\na,0,1,\na,0.1,1,2\n", {"bad.csv:2:4", "empty cell", "u1"});
}

TEST(DatasetCsv, RejectsNanAndInf) {
  ExpectRejected("traj,t,x1,u1\na,0,nan,2\na,1,1,2\n", {"bad.csv:2:3", "not finite"});
  ExpectRejected("traj,t,x1,u1\na,0,1,2\na,1,1,-inf\n", {"bad.csv:3:4", "not finite"});
  ExpectRejected("traj,t,x1,u1\na,0,1,2\na,1,1,1e999\n", {"bad.csv:3:4", "not finite"});
}

TEST(DatasetCsv, RejectsWrongCellCount) {
  ExpectRejected("traj,t,x1,u1\na,0,1,2\na,1,1\n",
                 {"bad.csv:3:4", "row has 3 cells, header has 4"});
  ExpectRejected("traj,t,x1,u1\na,0,1,2,9\n", {"bad.csv:2:5", "row has 5 cells"});
}

TEST(DatasetCsv, RejectsTimeNotIncreasing) {
  ExpectRejected("traj,t,x1\na,0,1\na,0.2,1\na,0.2,1\n", {"bad.csv:4:2", "does not increase"});
  ExpectRejected("traj,t,x1\na,0,1\na,-1,1\n", {"bad.csv:3:2", "does not increase"});
}

TEST(DatasetCsv, RejectsSingleSampleTrajectory) {
  ExpectRejected("traj,t,x1\na,0,1\na,1,1\nb,0,2\n", {"bad.csv:4:1", "'b'", "only one sample"});
}

TEST(DatasetCsv, RejectsNonContiguousTrajectory) {
  ExpectRejected("traj,t,x1\na,0,1\na,1,1\nb,0,2\nb,1,2\na,2,1\n",
                 {"bad.csv:6:1", "'a'", "contiguous"});
}

TEST(DatasetCsv, ReadCsvNamesMissingFile) {
  try {
    ReadCsv("/nonexistent/dir/x.csv");
    FAIL();
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("/nonexistent/dir/x.csv: no such file"));
  }
}

TEST(FileUtil, AtomicWriteLeavesNoTemporaries) {
  const auto dir = cwp::testing_util::TestTempPath("atomic_test");
  std::filesystem::remove_all(dir);
  WriteFileAtomic(dir / "sub" / "a.txt", "hello");
  WriteFileAtomic(dir / "sub" / "a.txt", "world");
  EXPECT_EQ(ReadFile(dir / "sub" / "a.txt"), "world");
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir / "sub")) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1);
  std::filesystem::remove_all(dir);
}

TEST(DatasetValidate, RejectsShapeMismatch) {
  Dataset d;
  d.n = 2;
  d.m = 1;
  Trajectory tr;
  tr.label = "x";
  tr.t = Eigen::VectorXd::LinSpaced(3, 0, 1);
  tr.x = Eigen::MatrixXd::Zero(3, 3);
  tr.u = Eigen::MatrixXd::Zero(3, 1);
  d.trajectories.push_back(tr);
  EXPECT_THROW(d.Validate(), Error);
}

}  // namespace
}  // namespace cwp
