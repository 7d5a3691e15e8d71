#pragma once
// How many threads a cwp process keeps busy. Every compute pool (libtorch's
// intra-op pool, SDPA's, the evaluation's flights in parallel, the run's
// baseline workers) asks BudgetedThreads, so that the machine is not
// oversubscribed when several processes share it: the test suite gives each
// test one core (CWP_MAX_THREADS=1, scripts/test.sh), and a user sharing a
// machine sets the variable the same way (like OMP_NUM_THREADS).
namespace cwp {

/// The machine's cores, or CWP_MAX_THREADS when that is set and smaller.
/// Throws cwp::Error naming the variable when it is set but not an integer in
/// [1, 4096].
int ThreadBudget();

/// `requested` threads within the budget: 0 (or less) means the whole budget, a
/// larger request is held to it.
int BudgetedThreads(int requested);

}  // namespace cwp
