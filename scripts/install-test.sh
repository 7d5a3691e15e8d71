#!/usr/bin/env bash
# Installs a built cwp into a temporary prefix and builds a project outside the
# tree against it, twice: with CMake (find_package(cwp), cwp::cwp) and with
# pkg-config (cwp.pc). Runs both programs (cmake/install_test/certify.cc: a
# Lyapunov certificate of a known linear system), the installed `cwp --version`,
# a command of the installed command module, and the installed Python module on
# the same system. The ctest InstallTree.
#
#   bash scripts/install-test.sh BUILD_DIR [PYTHON]
#
# Exit 0 when everything builds and both programs certify; 1 otherwise.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:?usage: install-test.sh BUILD_DIR [PYTHON]}
python=${2:-python3}  # the interpreter the build's Python module is for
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
# The installed program finds its command module (LIBDIR/cwp): a module command
# reaches the command itself, which names the missing policy.
if "$prefix/bin/cwp" act --policy "$work/none" </dev/null 2>"$work/act.err"; then
  echo "install-test.sh: installed cwp act accepted a missing policy" >&2; exit 1
fi
grep -q "policy.json" "$work/act.err" ||
  { echo "install-test.sh: installed cwp did not reach its command module:" >&2; cat "$work/act.err" >&2; exit 1; }
# The installed Python package imports and certifies the same system.
pydir=$(sed -n 's/^CWP_PYTHON_INSTALL_DIR:STRING=//p' "$build/CMakeCache.txt")
if [ -n "$pydir" ]; then
  PYTHONPATH="$prefix/$pydir" "$python" -c '
import math, numpy as np, cwp
d = cwp.sample_linear_trajectories(np.array([[-1.0, 2.0], [-2.0, -1.0]]), 20, 50, 0.05, seed=1)
v = cwp.solve_lyapunov(d)
assert v["certified"] and abs(v["eta"] - (1 - math.exp(-0.1)) / 0.05) < 1e-3, v["report"]
print("install-test.sh: installed Python module cwp", cwp.__version__, "certifies eta %.4f" % v["eta"])
'
fi
echo "install-test.sh: find_package(cwp) and pkg-config builds certify; cwp --version is 'cwp $version'"
