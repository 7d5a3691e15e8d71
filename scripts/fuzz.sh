#!/usr/bin/env bash
# Builds the libFuzzer targets of every parser (fuzz/CMakeLists.txt: Debian's
# clang, AddressSanitizer + UndefinedBehaviorSanitizer) and runs them.
#
# Usage: bash scripts/fuzz.sh [--smoke] [--runs N | --seconds S] [--no-build] [--json FILE] [TARGET...]
#   --smoke       a fixed seed and a fixed number of executions per target (a few
#                 seconds each) on a fresh copy of the seed corpus (the
#                 ctest FuzzSmoke)
#   --runs N      N executions per target (libFuzzer -runs=N)
#   --seconds S   S seconds per target (-max_total_time=S; the default: 60)
#   --no-build    run the targets already built (e.g. several runs in parallel)
#   --json FILE   also record the results in FILE (a cwp-bench-table, what
#                 `cwp tables` prints; scripts/fuzz_table.py): a target already
#                 there is replaced, the others kept; written after the runs,
#                 also when one crashed
#   TARGET        a name of fuzz/<name>_fuzz.cc (default: every target)
# Environment:
#   CWP_FUZZ_BUILD_DIR  build directory (default: build-fuzz in the repository)
#   CWP_FUZZ_JOBS       parallel compile jobs (default: 2)
#
# Each target grows its corpus in BUILD/runs/TARGET/corpus (seeded from
# fuzz/corpus/TARGET, which is only read) and logs to BUILD/runs/TARGET/log.
# Prints per target: executions, exec/s, wall time, peak RSS, crashes. Exits 1
# when any target crashed (a crash, a sanitizer report, a leak, a timeout or an
# out-of-memory), keeping the input as BUILD/runs/TARGET/crash-* (or leak-*,
# timeout-*, oom-*); reproduce it with BUILD/TARGET_fuzz THAT_FILE. Exits 2 on
# a usage or setup error.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${CWP_FUZZ_BUILD_DIR:-$root/build-fuzz}
jobs=${CWP_FUZZ_JOBS:-2}
smoke=0
build_step=1
runs=""
seconds=""
json=""
timeout_s=25  # libFuzzer's -timeout: an input running longer is a hang
targets=()
die() { echo "fuzz.sh: error: $*" >&2; exit 2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --smoke) smoke=1 ;;
    --no-build) build_step=0 ;;
    --runs) [ $# -ge 2 ] || die "--runs needs a number"; runs=$2; shift ;;
    --seconds) [ $# -ge 2 ] || die "--seconds needs a number"; seconds=$2; shift ;;
    --json) [ $# -ge 2 ] || die "--json needs a file"; json=$2; shift ;;
    -h|--help) sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) die "unknown option '$1' (see --help)" ;;
    *) targets+=("$1") ;;
  esac
  shift
done
[ -z "$runs" ] || [ -z "$seconds" ] || die "give --runs or --seconds, not both"
[ -z "$runs" ] || [[ "$runs" =~ ^[0-9]+$ ]] || die "--runs '$runs' is not a whole number"
[ -z "$seconds" ] || [[ "$seconds" =~ ^[0-9]+$ ]] || die "--seconds '$seconds' is not a whole number"
if [ $smoke -eq 1 ] && [ -z "$runs" ] && [ -z "$seconds" ]; then seconds=3; fi
if [ -z "$runs" ] && [ -z "$seconds" ]; then seconds=60; fi

command -v clang >/dev/null && command -v clang++ >/dev/null ||
  die "clang/clang++ not found: apt-get install clang (scripts/install-deps.sh installs it)"
runtime="$(clang++ -print-runtime-dir)/libclang_rt.fuzzer-x86_64.a"
[ -f "$runtime" ] || die "libFuzzer's runtime $runtime is missing:" \
  "apt-get install libclang-rt-$(clang++ -dumpversion | cut -d. -f1)-dev (scripts/install-deps.sh installs it)"

all=()
for f in "$root"/fuzz/*_fuzz.cc; do n=$(basename "$f" _fuzz.cc); all+=("$n"); done
if [ ${#targets[@]} -eq 0 ]; then targets=("${all[@]}"); fi
for t in "${targets[@]}"; do
  [ -f "$root/fuzz/${t}_fuzz.cc" ] || die "unknown target '$t' (targets: ${all[*]})"
done

if [ $build_step -eq 1 ]; then
  echo "fuzz.sh: building ${#targets[@]} target(s) in $build"
  # Configured every time (a second or two): a target added since the last
  # configure is then known to the generated build files.
  mkdir -p "$build"
  CC=clang CXX=clang++ cmake -S "$root/fuzz" -B "$build" >"$build/configure.log" 2>&1 ||
    { tail -20 "$build/configure.log" >&2; die "configuring the fuzz project failed (log: $build/configure.log)"; }
  cmake --build "$build" -j "$jobs" --target "${targets[@]/%/_fuzz}" >"$build/build.log" 2>&1 ||
    { tail -40 "$build/build.log" >&2; die "building the fuzz targets failed (log: $build/build.log)"; }
else
  for t in "${targets[@]}"; do
    [ -x "$build/${t}_fuzz" ] || die "$build/${t}_fuzz is not built (run without --no-build)"
  done
fi

# Leaks inside libhdf5 itself are suppressed (fuzz/lsan.supp says why).
export LSAN_OPTIONS="suppressions=$root/fuzz/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"

failed=()
results=$(mktemp)
trap 'rm -f "$results"' EXIT
printf '%-18s %12s %10s %8s %9s %8s\n' target executions exec/s wall_s peak_rss crashes
for t in "${targets[@]}"; do
  work="$build/runs/$t"
  if [ $smoke -eq 1 ]; then rm -rf "$work"; fi
  mkdir -p "$work/corpus"
  limit=(-max_total_time="$seconds")
  [ -z "$runs" ] || limit=(-runs="$runs")
  if [ $smoke -eq 1 ] && [ -z "$runs" ]; then
    # The suite's smoke run is deterministic: a fixed seed and a fixed number of
    # executions per target (a few seconds each here), so it never depends on the
    # machine's speed (a time limit would reach further on a faster machine, e.g.
    # into libhdf5's known hang, docs/fuzzing.md).
    case "$t" in
      flight_dataset) n=60 ;;
      h264_datagram) n=400 ;;
      *) n=20000 ;;
    esac
    limit=(-runs="$n" -seed=1)
  fi
  artifacts() { find "$work" -maxdepth 1 \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' \
    -o -name 'oom-*' \) | sort; }
  before=$(artifacts)
  start=$(date +%s%N)
  rc=0
  # Scratch files of a target (flight_dataset writes its input to a file) stay in
  # its work directory, also when a crash skips their removal.
  mkdir -p "$work/tmp"
  (cd "$work" && TMPDIR="$work/tmp" "$build/${t}_fuzz" "${limit[@]}" -timeout="$timeout_s" -print_final_stats=1 \
    -artifact_prefix="$work/" corpus "$root/fuzz/corpus/$t") >"$work/log" 2>&1 || rc=$?
  wall_ms=$((($(date +%s%N) - start) / 1000000))
  stat() { sed -n "s/^stat::$1: *//p" "$work/log" | tail -1; }
  crashes=$(comm -13 <(echo "$before") <(artifacts) | grep -c . || true)
  # A failure that left no input (e.g. a crash while loading the corpus) still counts.
  if [ $rc -ne 0 ] && [ "$crashes" -eq 0 ]; then crashes=1; fi
  printf '%-18s %12s %10s %4d.%01d %7sMB %8s\n' "$t" "$(stat number_of_executed_units)" \
    "$(stat average_exec_per_sec)" $((wall_ms / 1000)) $((wall_ms % 1000 / 100)) \
    "$(stat peak_rss_mb)" "$crashes"
  printf '%s\t%s\t%s\t%d.%01d\t%s\t%s\n' "$t" "$(stat number_of_executed_units)" \
    "$(stat average_exec_per_sec)" $((wall_ms / 1000)) $((wall_ms % 1000 / 100)) \
    "$(stat peak_rss_mb)" "$crashes" >>"$results"
  if [ $rc -ne 0 ]; then
    failed+=("$t")
    grep -m1 -E 'ERROR: |runtime error|SUMMARY' "$work/log" >&2 || true
    comm -13 <(echo "$before") <(artifacts) | sed 's/^/  kept: /' >&2
    echo "  log: $work/log" >&2
  fi
done
if [ -n "$json" ]; then
  if [ -n "$runs" ]; then limit="$runs executions"; elif [ $smoke -eq 1 ]; then limit="smoke (fixed seed)"
  else limit="$seconds s"; fi
  python3 "$root/scripts/fuzz_table.py" "$json" "$results" "$limit" "$timeout_s" ||
    die "writing $json failed"
  echo "fuzz.sh: results in $json"
fi
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz.sh: ${#failed[@]} target(s) crashed: ${failed[*]}" >&2
  exit 1
fi
echo "fuzz.sh: ${#targets[@]} target(s), 0 crashes"
