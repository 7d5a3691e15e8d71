#include "cwp/learn/threads.h"

#include <ATen/Parallel.h>
#include <dlfcn.h>

#include <thread>

namespace cwp {

int ConfigureThreads(int num_threads) {
  if (num_threads <= 0) num_threads = static_cast<int>(std::thread::hardware_concurrency());
  if (num_threads <= 0) num_threads = 1;
  // OpenBLAS is loaded as a shared library by libtorch; look the setter up at run
  // time so that a BLAS without it (reference BLAS) still works.
  using SetThreads = void (*)(int);
  if (auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
    set(1);
  at::set_num_threads(num_threads);
  return at::get_num_threads();
}

}  // namespace cwp
