#include "cwp/learn/threads.h"

#include <ATen/Parallel.h>
#include <dlfcn.h>

#include <thread>

#include "cwp/core/thread_budget.h"
namespace cwp {

int ConfigureThreads(int num_threads) {
  num_threads = BudgetedThreads(num_threads);  // 0: the whole budget (core/thread_budget.h)
  // OpenBLAS is loaded as a shared library by libtorch; look the setter up at run
  // time so that a BLAS without it (reference BLAS) still works.
  using SetThreads = void (*)(int);
  if (auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
    set(1);
  at::set_num_threads(num_threads);
  return at::get_num_threads();
}

}  // namespace cwp
