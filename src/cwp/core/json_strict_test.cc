#include "cwp/core/json_strict.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "cwp/core/error.h"
#include "cwp/core/input_limits.h"

namespace cwp {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using ::testing::HasSubstr;

// The message of the cwp::Error that `f` throws; checks it is one line.
template <typename F>
std::string ErrorOf(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "message is not one line: " << msg;
    return msg;
  }
  ADD_FAILURE() << "no cwp::Error thrown";
  return "";
}

TEST(JsonStrict, ParsesValidJson) {
  const json j = ParseJsonStrict(R"({"a": 1, "b": {"c": [1, 2, {"d": true}]}})", "x.json");
  EXPECT_EQ(j["a"], 1);
  EXPECT_EQ(j["b"]["c"][2]["d"], true);
}

TEST(JsonStrict, RefusesDuplicateKeysNamingThePath) {
  EXPECT_EQ(ErrorOf([] { ParseJsonStrict(R"({"a": 1, "a": 2})", "config.json"); }),
            "config.json: duplicate key 'a'");
  EXPECT_EQ(ErrorOf([] {
              ParseJsonStrict(R"({"tello": {"safety": {"max_speed_m_s": 0.5,
                                  "max_speed_m_s": 5}}})",
                              "config.json");
            }),
            "config.json: duplicate key 'tello.safety.max_speed_m_s'");
  EXPECT_EQ(ErrorOf([] { ParseJsonStrict(R"({"a": [{"x": 1}, {"x": 1, "x": 2}]})", "f.json"); }),
            "f.json: duplicate key 'a[1].x'");
  // The same key in sibling objects is not a duplicate.
  EXPECT_NO_THROW(ParseJsonStrict(R"({"a": {"x": 1}, "b": {"x": 1}})", "f.json"));
}

TEST(JsonStrict, RefusesSyntaxErrorsAndDeepNesting) {
  EXPECT_THAT(ErrorOf([] { ParseJsonStrict("{\"a\": }", "bad.json"); }),
              HasSubstr("bad.json: invalid JSON: parse error at line 1"));
  EXPECT_THAT(ErrorOf([] { ParseJsonStrict("[1e400]", "big.json"); }),
              HasSubstr("big.json: invalid JSON"));
  const std::string deep = std::string(100, '[') + std::string(100, ']');
  EXPECT_THAT(ErrorOf([&] { ParseJsonStrict(deep, "deep.json"); }),
              HasSubstr("deep.json: nested deeper than 64 levels"));
}

TEST(JsonStrict, IntegerFieldsTakeOnlyIntegersThatFit) {
  const json j = ParseJsonStrict(
      R"({"a": 64.7, "b": 4294967297, "c": true, "d": "3", "e": 3.0, "f": 7, "g": -2})", "c.json");
  const JsonObject o(j, "c.json", "training");
  EXPECT_EQ(ErrorOf([&] { o.Int("a", 0); }), "c.json: training.a must be an integer, got 64.7");
  EXPECT_EQ(ErrorOf([&] { o.Int("b", 0); }),
            "c.json: training.b must be in [-2147483648, 2147483647], got 4294967297");
  EXPECT_EQ(ErrorOf([&] { o.Int("c", 0); }), "c.json: training.c must be an integer, got true");
  EXPECT_EQ(ErrorOf([&] { o.Int("d", 0); }), "c.json: training.d must be an integer, got \"3\"");
  EXPECT_EQ(ErrorOf([&] { o.Int("e", 0); }), "c.json: training.e must be an integer, got 3.0");
  EXPECT_EQ(ErrorOf([&] { o.Int("f", 0, 1, 5); }), "c.json: training.f must be in [1, 5], got 7");
  EXPECT_EQ(ErrorOf([&] { o.Int("g", 0, 0, 5); }), "c.json: training.g must be in [0, 5], got -2");
  EXPECT_EQ(ErrorOf([&] { o.Unsigned("g", 0); }), "c.json: training.g must be >= 0, got -2");
  EXPECT_EQ(o.Int("f", 0, 1, 10), 7);
  EXPECT_EQ(o.Int("absent", 42), 42);
  EXPECT_EQ(ErrorOf([&] { JsonAs<int>(j["b"], "x"); }),
            "x must be in [-2147483648, 2147483647], got 4294967297");
  EXPECT_EQ(JsonAs<std::int64_t>(j["b"], "x"), 4294967297);
}

TEST(JsonStrict, NumberFieldsCheckTheirRange) {
  const json j = ParseJsonStrict(R"({"max_speed_m_s": 1e308, "s": "fast", "ok": 2})", "cfg.json");
  const JsonObject o(j, "cfg.json", "tello.safety");
  EXPECT_EQ(ErrorOf([&] { o.Num("max_speed_m_s", 0.5, JsonRange::OpenClosed(0, 5)); }),
            "cfg.json: tello.safety.max_speed_m_s must be in (0, 5], got 1e+308");
  EXPECT_EQ(ErrorOf([&] { o.Num("s", 0.5); }),
            "cfg.json: tello.safety.s must be a number, got \"fast\"");
  EXPECT_EQ(o.Num("ok", 0.5, JsonRange::OpenClosed(0, 5)), 2.0);
  EXPECT_EQ(ErrorOf([&] { JsonNumber(json(std::nan("")), "n"); }), "n must be finite, got null");
  EXPECT_EQ(JsonRange::ClosedOpen(0, 100).ToString(), "[0, 100)");
  EXPECT_EQ(JsonRange{}.ToString(), "(-inf, inf)");
}

TEST(JsonStrict, ObjectsRefuseUnknownKeysAndWrongTypes) {
  const json j = ParseJsonStrict(R"({"a": {"x": 1, "typo": 2}, "b": [1, 2], "c": 1})", "f.json");
  const JsonObject top(j, "f.json", "");
  const JsonObject a = top.Sub("a");
  EXPECT_EQ(a.Int("x", 0), 1);
  EXPECT_EQ(ErrorOf([&] { a.Finish(); }), "f.json: unknown key 'a.typo'");
  EXPECT_EQ(ErrorOf([&] { top.Sub("b"); }), "f.json: b must be a JSON object, got [1,2]");
  EXPECT_EQ(ErrorOf([&] { top.Vec3("b", Eigen::Vector3d::Zero()); }),
            "f.json: b must be an array of three numbers, got [1,2]");
  EXPECT_EQ(ErrorOf([&] { top.Bool("c", false); }), "f.json: c must be true or false, got 1");
  EXPECT_EQ(ErrorOf([&] {
              top.Choice("c", "x", {"x", "y"});
            }),
            "f.json: c must be a string, got 1");
  EXPECT_EQ(top.Sub("absent").object(), json::object());
}

TEST(JsonStrict, ReadJsonFileRefusesLargeFilesBeforeReading) {
  const fs::path p =
      fs::temp_directory_path() / ("cwp_json_strict_test_" + std::to_string(::getpid()) + ".json");
  {
    std::ofstream out(p);
    out << "{\"a\": \"" << std::string(2000, 'x') << "\"}";
  }
  EXPECT_THAT(ErrorOf([&] { ReadJsonFile(p, 1000); }),
              HasSubstr("bytes is larger than the 1000-byte limit of a JSON file"));
  EXPECT_EQ(ReadJsonFile(p)["a"].get<std::string>().size(), 2000u);
  fs::remove(p);
  EXPECT_THAT(ErrorOf([&] { ReadJsonFile(p); }), HasSubstr(p.string() + ": cannot read"));
}

TEST(InputLimits, CheckedProductRefusesOverflowAndCaps) {
  EXPECT_EQ(CheckedProduct({3, 11, 3}, "grid"), 99);
  EXPECT_EQ(ErrorOf([] {
              CheckedProduct({65537, 65536, 1}, "scenario.grid_points", 1000000);
            }),
            "scenario.grid_points: 65537 x 65536 x 1 = 4295032832 exceeds the limit of 1000000");
  EXPECT_EQ(ErrorOf([] {
              CheckedProduct({1000000000, 1000000000, 1000000000}, "frames");
            }),
            "frames: 1000000000 x 1000000000 x 1000000000 overflows a 64-bit size");
  EXPECT_EQ(ErrorOf([] { CheckedProduct({-1, 2}, "dims"); }), "dims: negative size -1");
}

}  // namespace
}  // namespace cwp
