#include "cwp/core/thread_budget.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <stdlib.h>

#include <algorithm>
#include <string>
#include <thread>

#include "cwp/core/error.h"

namespace cwp {
namespace {

// Restores CWP_MAX_THREADS (the suite sets it for every test) on scope exit.
class BudgetVariable {
 public:
  BudgetVariable() {
    if (const char* v = std::getenv("CWP_MAX_THREADS")) saved_ = v, had_ = true;
  }
  ~BudgetVariable() {
    if (had_)
      setenv("CWP_MAX_THREADS", saved_.c_str(), 1);
    else
      unsetenv("CWP_MAX_THREADS");
  }

 private:
  std::string saved_;
  bool had_ = false;
};

TEST(ThreadBudget, IsTheCoresOrTheVariableWhicheverIsSmaller) {
  BudgetVariable keep;
  const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  unsetenv("CWP_MAX_THREADS");
  EXPECT_EQ(ThreadBudget(), cores);
  EXPECT_EQ(BudgetedThreads(0), cores);
  EXPECT_EQ(BudgetedThreads(cores + 5), cores);
  setenv("CWP_MAX_THREADS", "1", 1);
  EXPECT_EQ(ThreadBudget(), 1);
  EXPECT_EQ(BudgetedThreads(0), 1);
  EXPECT_EQ(BudgetedThreads(3), 1);
  setenv("CWP_MAX_THREADS", "4096", 1);
  EXPECT_EQ(ThreadBudget(), cores);
}

TEST(ThreadBudget, ABadVariableIsRefusedNamingIt) {
  BudgetVariable keep;
  for (const char* bad : {"0", "-2", "two", "3x", "5000"}) {
    setenv("CWP_MAX_THREADS", bad, 1);
    try {
      ThreadBudget();
      ADD_FAILURE() << bad << " was accepted";
    } catch (const Error& e) {
      EXPECT_THAT(e.what(), ::testing::HasSubstr("CWP_MAX_THREADS must be an integer in [1, "
                                                 "4096], got '" +
                                                 std::string(bad) + "'"));
    }
  }
}

}  // namespace
}  // namespace cwp
