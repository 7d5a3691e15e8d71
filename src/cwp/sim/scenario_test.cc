#include "cwp/sim/scenario.h"

#include <gtest/gtest.h>

#include <set>

#include "cwp/core/error.h"

namespace cwp {
namespace {

TEST(Scenario, PresetsHaveThePapersTrajectoryCounts) {
  const auto real = ScenarioOptions::RealFlight();
  const auto sim = ScenarioOptions::Simulation();
  EXPECT_EQ(GridStarts(real).size(), 97u);
  EXPECT_EQ(GridStarts(sim).size(), 301u);
  const Eigen::Vector3d r_star = TargetPosition(real);
  for (const auto& p : GridStarts(real)) {
    const Eigen::Vector3d d = p - r_star;
    EXPECT_GT(d.norm(), 1e-9);                // r* is never a start
    EXPECT_LE(std::abs(d.y()), 0.8 + 1e-12);  // inside the 1.6 m wide box
    EXPECT_LE(std::abs(d.z()), 0.4 + 1e-12);  // and 0.8 m high
  }
  // The extreme corners are in the grid (equally spaced, box edges included).
  bool corner = false;
  for (const auto& p : GridStarts(real))
    corner |= (p - r_star - Eigen::Vector3d(0.3, 0.8, 0.4)).norm() < 1e-12;
  EXPECT_TRUE(corner);
}

TEST(Scenario, RandomStartsAreSeededAndInTheBox) {
  const auto s = ScenarioOptions::RealFlight();
  const auto a = RandomStarts(s, 20, 3), b = RandomStarts(s, 20, 3), c = RandomStarts(s, 20, 4);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  for (const auto& p : a) {
    const Eigen::Vector3d d = p - TargetPosition(s);
    EXPECT_LE(std::abs(d.x()), 0.3);
    EXPECT_LE(std::abs(d.y()), 0.8);
    EXPECT_LE(std::abs(d.z()), 0.4);
  }
}

TEST(Scenario, PbvsIsProportionalAndSaturated) {
  PbvsOptions o;
  const Eigen::Vector3d r_star(1.5, 0, 1.5);
  const Eigen::Vector3d v = PbvsCommand(r_star + Eigen::Vector3d(0.1, -2.0, 0.0), r_star, o);
  EXPECT_NEAR(v.x(), -0.06, 1e-12);
  EXPECT_NEAR(v.y(), 0.5, 1e-12);  // saturated
  EXPECT_NEAR(v.z(), 0.0, 1e-12);
}

TEST(Scenario, ValidateRejectsBadSettings) {
  auto s = ScenarioOptions::RealFlight();
  s.num_starts = 99;  // the 99-point grid would include r* itself
  EXPECT_THROW(GridStarts(s), Error);
  s = ScenarioOptions::RealFlight();
  s.box_size_m.x() = 4.0;  // reaches the wall
  EXPECT_THROW(s.Validate(), Error);
}

// 65537 x 65536 points overflow int; the grid is refused, naming the product,
// before any point is allocated.
TEST(Scenario, HugeGridIsRefusedBeforeAllocating) {
  auto s = ScenarioOptions::RealFlight();
  s.grid_points = {65537, 65536, 1};
  s.num_starts = 10;
  try {
    GridStarts(s);
    FAIL() << "accepted a 65537 x 65536 grid";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(),
                 "scenario grid_points: 65537 x 65536 x 1 = 4295032832 exceeds the limit of "
                 "1000000");
  }
  s.grid_points = {100, 100, 100};  // exactly the cap
  s.num_starts = 5;
  EXPECT_NO_THROW(s.Validate());
}

}  // namespace
}  // namespace cwp
