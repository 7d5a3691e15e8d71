#include "cwp/core/options_table.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

namespace cwp {
namespace {

using ::testing::HasSubstr;
using json = nlohmann::json;

struct Inner {
  double gain = 0.6;
  Eigen::Vector3d box{0.6, 1.6, 0.8};
};
struct Outer {
  std::string preset = "small";
  int count = 3;
  std::uint64_t seed = 1;
  bool verbose = false;
  std::string mode = "white";
  Eigen::Vector3i grid{3, 11, 3};
  Inner inner;
};

const OptionsTable<Inner>& InnerTable() {
  static const OptionsTable<Inner> t = [] {
    OptionsTable<Inner> t("inner");
    t.Field("gain", &Inner::gain, "proportional gain [1/s]", JsonRange::OpenClosed(0, 10));
    t.Vector3("box", &Inner::box, "box size [m]", JsonRange::OpenClosed(0, 100));
    return t;
  }();
  return t;
}

const OptionsTable<Outer>& OuterTable() {
  static const OptionsTable<Outer> t = [] {
    OptionsTable<Outer> t("outer");
    t.Preset(
        "preset", &Outer::preset,
        [](const std::string& name, Outer* o) {
          if (name != "big") return name == "small";
          *o = Outer();
          o->preset = "big";
          o->count = 100;
          return true;
        },
        {"small", "big"}, false, "starting point");
    t.Field("count", &Outer::count, "how many", JsonRange::Closed(1, 1000));
    t.Field("seed", &Outer::seed, "seed");
    t.Field("verbose", &Outer::verbose, "print more");
    t.Choice("mode", &Outer::mode, {"white", "held"}, "noise kind");
    t.Vector3i("grid", &Outer::grid, "points per axis", 1, 50);
    t.Sub("inner", &Outer::inner, InnerTable(), "the inner loop");
    return t;
  }();
  return t;
}

std::string ErrorOf(const json& j) {
  try {
    OuterTable().Read(j, "c.json", "");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(OptionsTable, AbsentKeysKeepTheDefaultsAndPresentOnesOverride) {
  const Outer d = OuterTable().Read(json::object(), "c.json", "");
  EXPECT_EQ(d.count, 3);
  EXPECT_EQ(d.inner.gain, 0.6);
  const Outer o = OuterTable().Read(
      json::parse(R"({"count": 7, "seed": 18446744073709551615, "verbose": true, "mode": "held",
                      "grid": [1, 2, 3], "inner": {"gain": 2.5, "box": [1, 2, 3]}})"),
      "c.json", "");
  EXPECT_EQ(o.count, 7);
  EXPECT_EQ(o.seed, 18446744073709551615ULL);
  EXPECT_TRUE(o.verbose);
  EXPECT_EQ(o.mode, "held");
  EXPECT_EQ(o.grid, Eigen::Vector3i(1, 2, 3));
  EXPECT_EQ(o.inner.gain, 2.5);
  EXPECT_EQ(o.inner.box, Eigen::Vector3d(1, 2, 3));
}

TEST(OptionsTable, APresetIsAppliedBeforeTheFieldsWhateverTheKeyOrder) {
  const Outer o = OuterTable().Read(json::parse(R"({"count": 5, "preset": "big"})"), "c.json", "");
  EXPECT_EQ(o.preset, "big");
  EXPECT_EQ(o.count, 5);  // the field overrides the preset's 100
  EXPECT_EQ(OuterTable().Read(json::parse(R"({"preset": "big"})"), "c.json", "").count, 100);
  EXPECT_THAT(ErrorOf(json::parse(R"({"preset": "huge"})")), HasSubstr("preset"));
}

TEST(OptionsTable, BadValuesAreRefusedNamingFileAndKeyPath) {
  EXPECT_THAT(ErrorOf(json::parse(R"({"count": 2.5})")), HasSubstr("c.json: count"));
  EXPECT_THAT(ErrorOf(json::parse(R"({"count": 0})")), HasSubstr("c.json: count"));
  EXPECT_THAT(ErrorOf(json::parse(R"({"verbose": 1})")), HasSubstr("c.json: verbose"));
  EXPECT_THAT(ErrorOf(json::parse(R"({"mode": "pink"})")), HasSubstr("c.json: mode"));
  EXPECT_THAT(ErrorOf(json::parse(R"({"inner": {"gain": 0}})")),
              HasSubstr("c.json: inner.gain must be in (0, 10]"));
  EXPECT_THAT(ErrorOf(json::parse(R"({"inner": {"box": [1, 2]}})")), HasSubstr("inner.box"));
  EXPECT_THAT(ErrorOf(json::parse(R"({"grid": [1, 2, 99]})")), HasSubstr("grid"));
  EXPECT_THAT(ErrorOf(json::parse(R"({"inner": {"gian": 1}})")), HasSubstr("inner.gian"));
  EXPECT_THAT(ErrorOf(json::parse(R"({"cuont": 1})")), HasSubstr("cuont"));
}

TEST(OptionsTable, WriteThenReadIsTheIdentityAndCheckFindsOutOfRangeFields) {
  Outer o;
  o.count = 9;
  o.mode = "held";
  o.inner.gain = 1.25;
  const json j = OuterTable().Write(o);
  EXPECT_EQ(j["inner"]["box"], json::parse("[0.6, 1.6, 0.8]"));
  const Outer back = OuterTable().Read(j, "w.json", "");
  EXPECT_EQ(OuterTable().Write(back), j);
  EXPECT_NO_THROW(OuterTable().Check(o));
  o.inner.gain = -1;
  try {
    OuterTable().Check(o);
    FAIL() << "accepted gain -1";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("inner gain must be in (0, 10], got -1"));
  }
}

TEST(OptionsTable, MarkdownListsEveryFieldWithDottedKeysAndDefaults) {
  const std::string md = OuterTable().Markdown();
  EXPECT_THAT(md, HasSubstr("| `count` | integer | [1, 1000] | 3 | how many |"));
  EXPECT_THAT(md, HasSubstr("| `inner.gain` | number | (0, 10] | 0.6 | proportional gain [1/s] |"));
  EXPECT_THAT(md, HasSubstr("| `mode` | string | 'white', 'held' | \"white\" | noise kind |"));
  EXPECT_THAT(md, HasSubstr("| `inner.box` | 3 numbers | (0, 100] | [0.6, 1.6, 0.8] |"));
}

// A JSON layout that differs from the struct's: "limits" holds a field of the
// struct itself and one of its member, named by accessors.
struct Split {
  double time_limit_s = 30;
  Inner inner;
};
const OptionsTable<Split>& SplitLimitsTable() {
  static const OptionsTable<Split> t = [] {
    OptionsTable<Split> t("limits");
    t.Field("time_limit_s", &Split::time_limit_s, "flight time [s]", JsonRange::OpenClosed(0, 60));
    t.Field(
        "gain", [](auto& s) -> auto& { return s.inner.gain; }, "gain [1/s]",
        JsonRange::OpenClosed(0, 10));
    return t;
  }();
  return t;
}

TEST(OptionsTable, AccessorsReadAndWriteFieldsOfMemberStructsUnderAnotherLayout) {
  OptionsTable<Split> t("split");
  t.Sub(
      "limits", [](auto& s) -> auto& { return s; }, SplitLimitsTable(), "limits");
  t.Vector3(
      "box", [](auto& s) -> auto& { return s.inner.box; }, "box [m]",
      JsonRange::OpenClosed(0, 100));
  const Split s = t.Read(json::parse(R"({"limits": {"time_limit_s": 12, "gain": 2.5},
                                          "box": [1, 2, 3]})"),
                         "f.json", "");
  EXPECT_EQ(s.time_limit_s, 12);
  EXPECT_EQ(s.inner.gain, 2.5);
  EXPECT_EQ(s.inner.box, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(t.Write(s), json::parse(R"({"limits": {"time_limit_s": 12.0, "gain": 2.5},
                                        "box": [1.0, 2.0, 3.0]})"));
  try {
    t.Read(json::parse(R"({"limits": {"gain": 20}})"), "f.json", "");
    FAIL() << "gain 20 was accepted";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("f.json: limits.gain"));
  }
  Split bad;
  bad.inner.gain = -1;
  EXPECT_THROW(t.Check(bad), Error);
  EXPECT_THAT(t.Markdown(), HasSubstr("| `limits.gain` | number | (0, 10] | 0.6 | gain [1/s] |"));
}

enum class Solver { kDense, kSdpa };
struct Kinds {
  double ridge = -1.0;  // < 0: "cross-validated"
  int stride = 0;       // 0: "auto"
  Solver solver = Solver::kDense;
  std::vector<std::string> names{"a", "b"};
  json extra = json::object();
};

const OptionsTable<Kinds>& KindsTable() {
  static const OptionsTable<Kinds> t = [] {
    OptionsTable<Kinds> t("kinds");
    t.FieldOrWord("ridge", &Kinds::ridge, "cross-validated", -1.0, "ridge | or chosen",
                  JsonRange::ClosedOpen(0, 1e9));
    t.FieldOrWord("stride", &Kinds::stride, "auto", 0, "stride", JsonRange::Closed(1, 100));
    t.Enum("solver", &Kinds::solver, {{"dense", Solver::kDense}, {"sdpa", Solver::kSdpa}},
           "solver");
    t.Strings("names", &Kinds::names, "names", {"a", "b", "c"});
    t.Object("extra", &Kinds::extra, "read elsewhere");
    return t;
  }();
  return t;
}

std::string KindsError(const char* text) {
  try {
    KindsTable().Read(json::parse(text), "k.json", "");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(OptionsTable, WordsEnumsListsAndObjectsReadWriteAndRefuseByName) {
  const Kinds d = KindsTable().Read(json::object(), "k.json", "");
  EXPECT_EQ(KindsTable().Write(d),
            json::parse(R"({"ridge": "cross-validated", "stride": "auto", "solver": "dense",
                            "names": ["a", "b"], "extra": {}})"));
  const Kinds k =
      KindsTable().Read(json::parse(R"({"ridge": 0.5, "stride": 7, "solver": "sdpa", "names": ["c"],
                      "extra": {"x": 1}})"),
                        "k.json", "");
  EXPECT_EQ(k.ridge, 0.5);
  EXPECT_EQ(k.stride, 7);
  EXPECT_EQ(k.solver, Solver::kSdpa);
  EXPECT_EQ(k.names, std::vector<std::string>{"c"});
  EXPECT_EQ(k.extra, json::parse(R"({"x": 1})"));
  // Write then read is the identity, words included.
  const Kinds w = KindsTable().Read(KindsTable().Write(d), "k.json", "");
  EXPECT_EQ(w.ridge, -1.0);
  EXPECT_EQ(w.stride, 0);
  EXPECT_THAT(KindsError(R"({"stride": "automatic"})"),
              HasSubstr("k.json: stride must be a number in [1, 100] or \"auto\""));
  EXPECT_THAT(KindsError(R"({"stride": 0})"), HasSubstr("k.json: stride must be in [1, 100]"));
  EXPECT_THAT(KindsError(R"({"ridge": -2})"), HasSubstr("k.json: ridge must be in [0, 1e+09)"));
  EXPECT_THAT(KindsError(R"({"solver": "cvx"})"), HasSubstr("k.json: solver"));
  EXPECT_THAT(KindsError(R"({"names": ["a", "d"]})"),
              HasSubstr("k.json: names[1]: 'd' is not one of 'a', 'b', 'c'"));
  EXPECT_THAT(KindsError(R"({"names": "a"})"), HasSubstr("k.json: names must be an array"));
  EXPECT_THAT(KindsError(R"({"extra": 3})"), HasSubstr("k.json: extra must be an object"));
  // Check: below the range is the word; inside it the range holds.
  Kinds c;
  c.ridge = -0.5;
  EXPECT_NO_THROW(KindsTable().Check(c));
  c.stride = 101;
  EXPECT_THROW(KindsTable().Check(c), Error);
  c = Kinds();
  c.names = {"z"};
  EXPECT_THROW(KindsTable().Check(c), Error);
  // The documentation: the word beside the range, pipes escaped inside a cell.
  const std::string md = KindsTable().Markdown();
  EXPECT_THAT(md, HasSubstr("| `stride` | integer or 'auto' | [1, 100] or 'auto' | \"auto\" |"));
  EXPECT_THAT(md, HasSubstr("| ridge \\| or chosen |"));
}

}  // namespace
}  // namespace cwp
