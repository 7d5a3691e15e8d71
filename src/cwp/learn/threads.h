#pragma once
// Thread configuration for the training layers (torch-free header).
//
// Measured on the 2-core CI machine: libtorch starts with get_num_threads() == 1,
// and OpenBLAS (which libtorch and SDPA both link) runs its own pool that fights
// libtorch's. ConfigureThreads sets libtorch's intra-op pool to `num_threads`
// (0: hardware concurrency) and holds OpenBLAS to one thread. Call it once at
// program start, before any training.
namespace cwp {

/// Returns the number of libtorch threads set.
int ConfigureThreads(int num_threads = 0);

}  // namespace cwp
