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
ctest --test-dir build --output-on-failure -j"$jobs"
