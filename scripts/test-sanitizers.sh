#!/usr/bin/env bash
# The whole test suite built with AddressSanitizer and UndefinedBehaviorSanitizer
# (gcc; -DCWP_SANITIZE=address,undefined) in its own build folder. Any report ends the test that
# raised it with a non-zero exit (halt_on_error); ctest then fails.
#
#   bash scripts/test-sanitizers.sh [ctest arguments, e.g. -R Tello]
#
# Leak detection is off: libtorch, ViSP and HDF5 keep global allocations alive to
# the end of the process, which LeakSanitizer reports as leaks that are not ours.
# Every other ASan check is on (alloc/dealloc mismatch included). The whole suite
# passed this way: 279 tests, 64 min at -j2 on 2 cores beside other jobs (README).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
dir=${CWP_SANITIZE_BUILD:-build-sanitize}
jobs=$(nproc 2>/dev/null || echo 2)
cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=Release -DCWP_SANITIZE=address,undefined
cmake --build "$dir" -j"$jobs"
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=0:halt_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
ctest --test-dir "$dir" --output-on-failure -j"$jobs" --timeout 3000 "$@"
