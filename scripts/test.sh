#!/usr/bin/env bash
# The whole test suite from a fresh clone: installs the dependencies (Debian 12,
# apt), configures and builds (Release), and runs every test with ctest
# (unit tests, CLI tests, and a smoke run of each benchmark).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
jobs=$(nproc 2>/dev/null || echo 2)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$jobs"
ctest --test-dir build --output-on-failure -j"$jobs"
