#include "cwp/report/progress.h"

#include <gtest/gtest.h>

#include <csignal>
#include <string>

namespace cwp {
namespace {

TEST(Progress, LineHasCountsDetailElapsedAndEta) {
  EXPECT_EQ(Progress::Line("evaluate mlvs", 5, 20, 10.0, "runs"),
            "[evaluate mlvs] 5/20  runs  elapsed 10s  ETA 30s");
  // The caller's estimate wins; nothing done yet: the ETA is unknown.
  EXPECT_EQ(Progress::Line("x", 1, 4, 2.0, "", 125.0), "[x] 1/4  elapsed 2s  ETA 2m05s");
  EXPECT_EQ(Progress::Line("x", 0, 4, 2.0, ""), "[x] 0/4  elapsed 2s  ETA ?");
  EXPECT_EQ(Progress::Line("x", 4, 4, 7200.0, ""), "[x] 4/4  elapsed 2h00m  ETA 0s");
}

TEST(Progress, OffATerminalPrintsWholeLinesAtTheIntervalAndTheLast) {
  // ctest's stderr is not a terminal: plain lines, no carriage return.
  testing::internal::CaptureStderr();
  {
    Progress p("job", /*quiet=*/false, /*interval_s=*/3600.0);
    for (int k = 1; k <= 100; ++k) p.Update(k, 100, "units");
  }
  const std::string out = testing::internal::GetCapturedStderr();
  EXPECT_EQ(out.find('\r'), std::string::npos);
  // The first update and the last; the 98 in between fall within the hour.
  EXPECT_EQ(out.rfind("[job] 1/100  units", 0), 0u) << out;
  EXPECT_NE(out.find("\n[job] 100/100  units  elapsed"), std::string::npos) << out;
  size_t lines = 0;
  for (char ch : out) lines += ch == '\n';
  EXPECT_EQ(lines, 2u) << out;
}

TEST(Progress, QuietPrintsNothing) {
  testing::internal::CaptureStderr();
  {
    Progress p("job", /*quiet=*/true);
    p.Update(1, 1);
  }
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "");
}

volatile std::sig_atomic_t g_outer = 0;
extern "C" void OuterHandler(int) { g_outer = g_outer + 1; }

TEST(StopSignals, SigintSetsTheFlagWhileAliveAndThePreviousHandlerReturns) {
  std::signal(SIGINT, OuterHandler);
  {
    const StopSignals stop;
    EXPECT_FALSE(stop.requested());
    std::raise(SIGINT);
    EXPECT_TRUE(stop.requested());
    EXPECT_EQ(g_outer, 0);
  }
  std::raise(SIGINT);
  EXPECT_EQ(g_outer, 1);
  std::signal(SIGINT, SIG_DFL);
}

}  // namespace
}  // namespace cwp
