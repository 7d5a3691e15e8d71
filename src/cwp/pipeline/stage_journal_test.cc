#include "cwp/pipeline/stage_journal.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "cwp/core/file_util.h"
#include "cwp/core/test_temp.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;

fs::path FreshDir(const std::string& name) {
  const fs::path d = testing_util::TestTempPath(name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// A unit's directory under `stage` holding one file.
fs::path Unit(const fs::path& stage, const std::string& name, const std::string& contents = "x") {
  const fs::path d = stage / name;
  WriteFileAtomic(d / "policy.json", contents);
  return d;
}

std::string Joined(const std::vector<std::string>& lines) {
  std::string all;
  for (const auto& l : lines) all += l + "\n";
  return all;
}

TEST(StageJournal, TheUnitsOfEveryProcessUnderTheKey) {
  const fs::path d = FreshDir("journal_union");
  StageJournal rank0(d, 0, "key1"), rank1(d, 1, "key1");
  rank0.Finish("bc seed 1", Unit(d, "bc"));
  rank1.Finish("ddpg seed 1", Unit(d, "ddpg"));
  rank0.Finish("iql seed 1", Unit(d, "iql"));
  rank0.Finish("bc seed 1", d / "bc");  // twice: recorded once
  // A unit's directory may lie outside the journal's (D-learning's other seeds).
  rank1.Finish("dlearning seed 2", Unit(d.parent_path() / "journal_union_seeds", "seed2"));
  EXPECT_EQ(FinishedUnits(d, "key1"),
            (std::set<std::string>{"bc seed 1", "ddpg seed 1", "iql seed 1", "dlearning seed 2"}));
  EXPECT_TRUE(FinishedUnits(FreshDir("journal_none"), "key1").empty());
  EXPECT_TRUE(FinishedUnits(d / "missing", "key1").empty());
}

TEST(StageJournal, AUnitWhoseFilesChangedOrWentMissingIsRunAgain) {
  const fs::path d = FreshDir("journal_unit_files");
  StageJournal j(d, 0, "k");
  j.Finish("a", Unit(d, "a"));
  j.Finish("b", Unit(d, "b"));
  j.Finish("c", Unit(d, "c"));
  WriteFileAtomic(d / "a" / "policy.json", "changed");
  fs::remove_all(d / "b");
  std::vector<std::string> notes;
  EXPECT_EQ(FinishedUnits(d, "k", &notes), (std::set<std::string>{"c"}));
  EXPECT_THAT(Joined(notes),
              HasSubstr("unit 'a' is run again: policy.json: SHA-256 does not match"));
  EXPECT_THAT(Joined(notes), HasSubstr("unit 'b' is run again: "));
  EXPECT_THAT(Joined(notes), HasSubstr("policy.json: missing (listed in"));
}

TEST(StageJournal, AnotherKeyOrADamagedJournalStartsTheStageOver) {
  const fs::path d = FreshDir("journal_refused");
  StageJournal(d, 0, "key1").Finish("bc seed 1", Unit(d, "bc"));
  std::vector<std::string> notes;
  EXPECT_TRUE(FinishedUnits(d, "key2", &notes).empty());
  EXPECT_THAT(Joined(notes), HasSubstr("journal-0.json: recorded for other inputs (stage key "
                                       "key1, expected key2"));

  std::string text = ReadFile(d / "journal-0.json");
  text.replace(text.find("bc seed 1"), 9, "cq seed 1");
  WriteFileAtomic(d / "journal-0.json", text);
  notes.clear();
  EXPECT_TRUE(FinishedUnits(d, "key1", &notes).empty());
  EXPECT_THAT(Joined(notes), HasSubstr("SHA-256 of the content does not match"));

  WriteFileAtomic(d / "journal-0.json", "{\"units\": [");
  notes.clear();
  EXPECT_TRUE(FinishedUnits(d, "key1", &notes).empty());
  EXPECT_THAT(Joined(notes), HasSubstr("invalid JSON"));
}

TEST(StageJournal, AResumedJournalKeepsWhatItRecordedBefore) {
  const fs::path d = FreshDir("journal_resumed");
  StageJournal(d, 1, "k").Finish("a", Unit(d, "a"));
  StageJournal(d, 1, "k").Finish("b", Unit(d, "b"));
  EXPECT_EQ(FinishedUnits(d, "k"), (std::set<std::string>{"a", "b"}));
  // Under another key the old units are not carried over.
  StageJournal(d, 1, "other").Finish("c", Unit(d, "c"));
  EXPECT_EQ(FinishedUnits(d, "other"), (std::set<std::string>{"c"}));
}

TEST(StageJournal, RemoveJournalsLeavesTheStagesOtherFiles) {
  const fs::path d = FreshDir("journal_remove");
  StageJournal(d, 0, "k").Finish("a", Unit(d, "a"));
  StageJournal(d, 3, "k").Finish("b", Unit(d, "b"));
  WriteFileAtomic(d / "summary.json", "{}\n");
  WriteFileAtomic(d / "journal.txt", "not a journal\n");
  RemoveJournals(d);
  EXPECT_FALSE(fs::exists(d / "journal-0.json"));
  EXPECT_FALSE(fs::exists(d / "journal-3.json"));
  EXPECT_TRUE(fs::exists(d / "summary.json"));
  EXPECT_TRUE(fs::exists(d / "journal.txt"));
  EXPECT_TRUE(fs::exists(d / "a" / "policy.json"));
  EXPECT_TRUE(FinishedUnits(d, "k").empty());
}

TEST(StageJournal, UnitsFinishedOnManyThreadsAreAllRecorded) {
  const fs::path d = FreshDir("journal_threads");
  for (int t = 0; t < 4; ++t) Unit(d, std::to_string(t));
  StageJournal j(d, 0, "k");
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&j, &d, t] {
      for (int u = 0; u < 10; ++u)
        j.Finish(std::to_string(t) + "/" + std::to_string(u), d / std::to_string(t));
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(FinishedUnits(d, "k").size(), 40u);
}

TEST(FileManifest, ListsEveryFileButTemporariesAndVerifies) {
  const fs::path d = FreshDir("file_manifest");
  WriteFileAtomic(d / "a.json", "1");
  WriteFileAtomic(d / "sub" / "b.csv", "2");
  WriteFileAtomic(d / "sub" / "b.csv.tmp.abc123", "torn");
  const nlohmann::json m = FileManifest(d, {d / "a.json", d / "sub", d / "absent"});
  EXPECT_EQ(m.size(), 2u);
  EXPECT_TRUE(m.contains("a.json") && m.contains("sub/b.csv"));
  EXPECT_NO_THROW(VerifyFileManifest(d, m, d / "stamp.json"));
  WriteFileAtomic(d / "sub" / "b.csv", "3");
  try {
    VerifyFileManifest(d, m, d / "stamp.json");
    FAIL() << "a changed file verified";
  } catch (const std::exception& e) {
    EXPECT_THAT(e.what(), HasSubstr("sub/b.csv: SHA-256 does not match"));
  }
}

}  // namespace
}  // namespace cwp
