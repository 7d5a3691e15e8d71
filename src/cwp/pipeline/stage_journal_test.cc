#include "cwp/pipeline/stage_journal.h"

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

fs::path FreshDir(const std::string& name) {
  const fs::path d = testing_util::TestTempPath(name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(StageJournal, TheUnitsOfEveryProcessUnderTheKey) {
  const fs::path d = FreshDir("journal_union");
  StageJournal rank0(d, 0, "key1"), rank1(d, 1, "key1");
  rank0.Finish("bc seed 1");
  rank1.Finish("ddpg seed 1");
  rank0.Finish("iql seed 1");
  rank0.Finish("bc seed 1");  // twice: recorded once
  EXPECT_EQ(FinishedUnits(d, "key1"),
            (std::set<std::string>{"bc seed 1", "ddpg seed 1", "iql seed 1"}));
  EXPECT_TRUE(FinishedUnits(FreshDir("journal_none"), "key1").empty());
  EXPECT_TRUE(FinishedUnits(d / "missing", "key1").empty());
}

TEST(StageJournal, AnotherKeyOrADamagedJournalStartsTheStageOver) {
  const fs::path d = FreshDir("journal_refused");
  StageJournal(d, 0, "key1").Finish("bc seed 1");
  std::string why;
  EXPECT_TRUE(FinishedUnits(d, "key2", &why).empty());
  EXPECT_NE(why.find("journal-0.json: recorded for other inputs"), std::string::npos) << why;

  std::string text = ReadFile(d / "journal-0.json");
  text.replace(text.find("bc seed 1"), 9, "cq seed 1");
  WriteFileAtomic(d / "journal-0.json", text);
  why.clear();
  EXPECT_TRUE(FinishedUnits(d, "key1", &why).empty());
  EXPECT_NE(why.find("SHA-256 of the content does not match"), std::string::npos) << why;

  WriteFileAtomic(d / "journal-0.json", "{\"units\": [");
  why.clear();
  EXPECT_TRUE(FinishedUnits(d, "key1", &why).empty());
  EXPECT_NE(why.find("invalid JSON"), std::string::npos) << why;
}

TEST(StageJournal, AResumedJournalKeepsWhatItRecordedBefore) {
  const fs::path d = FreshDir("journal_resumed");
  StageJournal(d, 1, "k").Finish("a");
  StageJournal(d, 1, "k").Finish("b");
  EXPECT_EQ(FinishedUnits(d, "k"), (std::set<std::string>{"a", "b"}));
  // Under another key the old units are not carried over.
  StageJournal(d, 1, "other").Finish("c");
  EXPECT_EQ(FinishedUnits(d, "other"), (std::set<std::string>{"c"}));
}

TEST(StageJournal, RemoveJournalsLeavesTheStagesOtherFiles) {
  const fs::path d = FreshDir("journal_remove");
  StageJournal(d, 0, "k").Finish("a");
  StageJournal(d, 3, "k").Finish("b");
  WriteFileAtomic(d / "summary.json", "{}\n");
  WriteFileAtomic(d / "journal.txt", "not a journal\n");
  RemoveJournals(d);
  EXPECT_FALSE(fs::exists(d / "journal-0.json"));
  EXPECT_FALSE(fs::exists(d / "journal-3.json"));
  EXPECT_TRUE(fs::exists(d / "summary.json"));
  EXPECT_TRUE(fs::exists(d / "journal.txt"));
  EXPECT_TRUE(FinishedUnits(d, "k").empty());
}

TEST(StageJournal, UnitsFinishedOnManyThreadsAreAllRecorded) {
  const fs::path d = FreshDir("journal_threads");
  StageJournal j(d, 0, "k");
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&j, t] {
      for (int u = 0; u < 25; ++u) j.Finish(std::to_string(t) + "/" + std::to_string(u));
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(FinishedUnits(d, "k").size(), 100u);
}

}  // namespace
}  // namespace cwp
