#!/usr/bin/env bash
# Installs a built cwp into a temporary prefix and builds a project outside the
# tree against it, twice: with CMake (find_package(cwp), cwp::cwp) and with
# pkg-config (cwp.pc). Runs both programs (cmake/install_test/certify.cc: a
# Lyapunov certificate of a known linear system) and the installed `cwp
# --version`. The ctest InstallTree.
#
#   bash scripts/install-test.sh BUILD_DIR
#
# Exit 0 when everything builds and both programs certify; 1 otherwise.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:?usage: install-test.sh BUILD_DIR}
[ -f "$build/CMakeCache.txt" ] || { echo "install-test.sh: $build is not a configured build" >&2; exit 1; }
work=$(mktemp -d "${TMPDIR:-/tmp}/cwp-install-test.XXXXXX")
trap 'rm -rf "$work"' EXIT
prefix=$work/prefix
cmake --install "$build" --prefix "$prefix" >"$work/install.log"
version=$(sed -n 's/^CMAKE_PROJECT_VERSION:STATIC=//p' "$build/CMakeCache.txt")
got=$("$prefix/bin/cwp" --version)
[ "$got" = "cwp $version" ] || { echo "install-test.sh: installed cwp --version printed '$got', expected 'cwp $version'" >&2; exit 1; }
# The consumer sees the installed tree only: a copy of its sources outside the repository.
cp -r "$root/cmake/install_test" "$work/consumer"
cmake -S "$work/consumer" -B "$work/consumer/build" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$prefix" >"$work/configure.log" 2>&1 ||
  { cat "$work/configure.log" >&2; exit 1; }
cmake --build "$work/consumer/build" >"$work/build.log" 2>&1 || { cat "$work/build.log" >&2; exit 1; }
"$work/consumer/build/certify"
flags=$(PKG_CONFIG_PATH="$prefix/lib/pkgconfig" pkg-config --cflags --libs cwp)
# shellcheck disable=SC2086  # the flags are words
g++ -std=c++20 -O1 "$work/consumer/certify.cc" -o "$work/certify_pc" $flags
"$work/certify_pc"
echo "install-test.sh: find_package(cwp) and pkg-config builds certify; cwp --version is 'cwp $version'"
