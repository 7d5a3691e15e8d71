#!/usr/bin/env python3
"""Records fuzz.sh's results in a cwp-bench-table file (what `cwp tables` prints,
so that the README's fuzzing table is generated, not typed).

    python3 scripts/fuzz_table.py FILE RESULTS_TSV LIMIT TIMEOUT_S

RESULTS_TSV has one line per target run: target, executions, exec/s, wall time
[s], peak RSS [MB], crashes, tab-separated (a number left empty, as libFuzzer
prints no final stats after a crash, is null). LIMIT says how each was bounded
("1e7 executions", "60 s", "smoke"); TIMEOUT_S is libFuzzer's -timeout. A target already in FILE is replaced and the
others are kept, so that a campaign can run its targets in several invocations
(one at a time, or the slow ones in another mode); each row's result records its
commit, date, limit and niceness beside the machine.
"""
import datetime
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "bench", "peers"))
from peer_common import machine, write_bench_table  # noqa: E402

HEADER = ["target", "executions", "exec/s", "wall time [s]", "peak RSS [MB]", "crashes", "limit"]


def git_commit():
    r = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else "unknown"


def clang_version():
    r = subprocess.run(["clang++", "-dumpversion"], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else "unknown"


def number(text, what, target):
    if text == "":  # a target that crashed before libFuzzer's final stats
        return None
    try:
        return float(text) if "." in text else int(text)
    except ValueError:
        where = f"{target}: " if target else ""
        sys.exit(f"fuzz_table.py: error: {where}{what} '{text}' is not a number")


def main():
    if len(sys.argv) != 5:
        sys.exit("usage: fuzz_table.py FILE RESULTS_TSV LIMIT TIMEOUT_S")
    path, tsv, limit, timeout_s = sys.argv[1:]
    rows, results = {}, {}
    if os.path.exists(path):
        old = json.load(open(path))
        if old.get("format") != "cwp-bench-table" or old.get("header") != HEADER:
            sys.exit(f"fuzz_table.py: error: {path} is not a table fuzz.sh wrote (another format or header)")
        rows = {r[0]: r for r in old["rows"]}
        results = {r["target"]: r for r in old["results"]}
    now = datetime.datetime.now(datetime.timezone.utc).replace(tzinfo=None)
    stamp = {"commit": git_commit(), "date_utc": now.isoformat(timespec="seconds") + "Z",
             "clang": clang_version(), "niceness": os.nice(0), "machine": machine()}
    for line in open(tsv):
        f = line.rstrip("\n").split("\t")
        if len(f) != 6:
            sys.exit(f"fuzz_table.py: error: {tsv}: '{line.strip()}' has {len(f)} fields, not 6")
        t = f[0]
        values = [number(v, what, t) for v, what in zip(f[1:], HEADER[1:6])]
        rows[t] = [t] + values + [limit]
        results[t] = {"target": t, "limit": limit, **stamp}
    order = sorted(rows)
    write_bench_table(path, "The libFuzzer targets (ASan + UBSan): one run each from the seed corpus",
                      "bash scripts/fuzz.sh --runs N --json FILE [TARGET...]",
                      {"sanitizers": "address,undefined",
                       "timeout_s": number(timeout_s, "TIMEOUT_S", "")},
                      HEADER, [rows[t] for t in order], [results[t] for t in order])


if __name__ == "__main__":
    main()
