#!/usr/bin/env bash
# The whole test suite from a fresh clone: installs the dependencies (Debian 12,
# apt), checks the formatting (scripts/check-format.sh), configures and builds
# (Release; warnings are errors, CWP_WERROR), and runs every test with ctest (unit tests,
# CLI tests, the install test, and a smoke run of each benchmark).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/check-format.sh
jobs=$(nproc 2>/dev/null || echo 2)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$jobs"
# More tests at once than cores: each compute-bound test holds one of the
# cores ctest-resources.json lists (one slot per core) and one thread
# (CWP_MAX_THREADS=1); the real-time flight tests, mostly waiting, hold none and
# run beside them (CMakeLists.txt, "Test scheduling").
ctest --test-dir build --output-on-failure -j"$((jobs + 4))" \
  --resource-spec-file "$PWD/build/ctest-resources.json"
