#include "cwp/core/thread_budget.h"

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <string>
#include <thread>

#include "cwp/core/error.h"

namespace cwp {

int ThreadBudget() {
  const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  const char* text = std::getenv("CWP_MAX_THREADS");
  if (text == nullptr || *text == '\0') return cores;
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(text, &end, 10);
  CWP_THROW_IF(errno != 0 || *end != '\0' || v < 1 || v > 4096,
               "CWP_MAX_THREADS must be an integer in [1, 4096], got '", text, "'");
  return std::min(cores, static_cast<int>(v));
}

int BudgetedThreads(int requested) {
  const int budget = ThreadBudget();
  return requested <= 0 ? budget : std::min(requested, budget);
}

}  // namespace cwp
