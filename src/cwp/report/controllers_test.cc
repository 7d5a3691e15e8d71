#include "cwp/report/controllers.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <set>

#include "cwp/core/error.h"

namespace cwp {
namespace {

TEST(Controllers, EveryRowIsCompleteAndFliesAsAnEvaluateController) {
  std::set<std::string> names;
  for (const auto& c : Controllers()) {
    EXPECT_TRUE(names.insert(c.name).second) << c.name << " twice";
    EXPECT_FALSE(c.report_label.empty()) << c.name;
    EXPECT_FALSE(c.table_label.empty()) << c.name;
    EXPECT_TRUE(IsEvaluateController(c.flies_as)) << c.name << " flies as " << c.flies_as;
    if (c.rl) {
      EXPECT_TRUE(c.learned) << c.name;
    }
  }
  EXPECT_EQ(ControllerNames([](const ControllerInfo& c) { return c.rl; }),
            (std::vector<std::string>{"bc", "ddpg", "ddpg_online", "td3bc", "iql", "cql"}));
  EXPECT_EQ(ControllerNamed("pbvs").flies_as, "pbvs");
  EXPECT_EQ(ControllerNamed("clone").flies_as, "dlearning");
}

TEST(Controllers, AnUnknownNameIsRefusedListingTheKnownOnes) {
  try {
    ControllerNamed("lqr");
    FAIL() << "accepted 'lqr'";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(),
                ::testing::HasSubstr("unknown controller 'lqr' (one of dlearning, clone"));
  }
  EXPECT_FALSE(IsController("lqr"));
  EXPECT_FALSE(IsEvaluateController("clone"));
}

}  // namespace
}  // namespace cwp
