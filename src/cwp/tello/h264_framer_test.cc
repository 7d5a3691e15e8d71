#include "cwp/tello/h264_framer.h"

#include <gtest/gtest.h>

#include <vector>

#include "cwp/core/error.h"

namespace cwp {
namespace {

std::vector<std::uint8_t> Bytes(std::size_t n, std::uint8_t v) {
  return std::vector<std::uint8_t>(n, v);
}

std::vector<std::uint8_t> UnitOf(const H264Framer& f) {
  return std::vector<std::uint8_t>(f.unit_data(), f.unit_data() + f.unit_size());
}

TEST(H264Framer, FullDatagramsContinueAndAShortOneEndsTheUnit) {
  H264Framer f(4, 64, 3);
  const auto a = Bytes(4, 1), b = Bytes(4, 2), c = Bytes(2, 3);
  EXPECT_FALSE(f.Push(a.data(), a.size()));
  EXPECT_EQ(f.pending_bytes(), 4u);
  EXPECT_FALSE(f.Push(b.data(), b.size()));
  ASSERT_TRUE(f.Push(c.data(), c.size()));
  EXPECT_EQ(UnitOf(f), (std::vector<std::uint8_t>{1, 1, 1, 1, 2, 2, 2, 2, 3, 3}));
  for (std::size_t k = 0; k < 3; ++k) EXPECT_EQ(f.unit_data()[10 + k], 0) << "padding " << k;
  EXPECT_EQ(f.pending_bytes(), 0u);
  // The next datagram starts a new unit.
  ASSERT_TRUE(f.Push(c.data(), c.size()));
  EXPECT_EQ(UnitOf(f), (std::vector<std::uint8_t>{3, 3}));
  // An empty datagram between units ends nothing.
  EXPECT_FALSE(f.Push(nullptr, 0));
  EXPECT_EQ(f.stats().datagrams, 5);
  EXPECT_EQ(f.stats().bytes, 12);
  EXPECT_EQ(f.stats().units, 2);
  EXPECT_EQ(f.stats().oversized, 0);
}

TEST(H264Framer, AnOversizedUnitIsDroppedWholeWithItsTail) {
  H264Framer f(4, 10);
  const auto full = Bytes(4, 9), end = Bytes(1, 8), next = Bytes(3, 5);
  EXPECT_FALSE(f.Push(full.data(), 4));  // 4
  EXPECT_FALSE(f.Push(full.data(), 4));  // 8
  EXPECT_FALSE(f.Push(full.data(), 4));  // 12 > 10: dropped
  EXPECT_EQ(f.stats().oversized, 1);
  EXPECT_FALSE(f.Push(full.data(), 4)) << "the rest of the dropped unit is not a unit";
  EXPECT_FALSE(f.Push(end.data(), 1)) << "its end is not a unit either";
  EXPECT_EQ(f.stats().dropped_bytes, 12 + 4 + 1);
  ASSERT_TRUE(f.Push(next.data(), 3)) << "the unit after it is whole";
  EXPECT_EQ(UnitOf(f), next);
  // A short datagram that passes the cap ends the unit it drops: nothing to discard after.
  H264Framer g(4, 6);
  EXPECT_FALSE(g.Push(full.data(), 4));
  EXPECT_FALSE(g.Push(next.data(), 3));  // 7 > 6, short
  ASSERT_TRUE(g.Push(end.data(), 1));
  EXPECT_EQ(UnitOf(g), end);
  // Exactly at the cap is kept.
  H264Framer h(4, 7);
  EXPECT_FALSE(h.Push(full.data(), 4));
  ASSERT_TRUE(h.Push(next.data(), 3));
  EXPECT_EQ(h.unit_size(), 7u);
}

TEST(H264Framer, RejectsImpossibleLimits) {
  EXPECT_THROW(H264Framer(0, 10), Error);
  EXPECT_THROW(H264Framer(11, 10), Error);
  EXPECT_THROW(H264Framer(10, (64u << 20) + 1), Error);
  EXPECT_THROW(H264Framer(10, 100, 5000), Error);
}

}  // namespace
}  // namespace cwp
