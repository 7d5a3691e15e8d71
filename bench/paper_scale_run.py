#!/usr/bin/env python3
"""The paper-scale configuration run to completion, across interruptions.

configs/run_paper.json (301 trajectories, 30 encoder epochs at 128x72, 100,000
baseline steps, 100 random starts) takes many hours on the 2-core machine, longer
than one working session. This script runs `cwp run` on it in a persistent
directory and, when it is stopped (a session's end, a kill), runs it again: `cwp
run` keeps every finished stage and the encoder resumes from its last epoch, so the
outputs equal an uninterrupted run's (docs/artefacts.md). Each invocation is one
*segment*, run under /usr/bin/time -v (and `nice`, so that other work on the
machine keeps its cores); the segments are appended to OUT/segments.json with
their wall time, peak resident memory and exit status, and each one's log is
OUT/segments/N.log.

    python3 bench/paper_scale_run.py --cwp build/cwp --out DIR [--nice 19]
    python3 bench/paper_scale_run.py --out DIR --status
    python3 bench/paper_scale_run.py --out DIR --json FILE [--metrics FILE]

--json (once the run is complete) writes the time and memory table: every
stage's own seconds (from its stamp in OUT/run/stages; the encoder's as the sum
of its epochs, which spans segments), the data set's size and the largest peak
resident memory of any segment; --metrics copies the run's metrics.json (the
results table's source, `cwp tables`). Stage seconds are measured while other
work may have shared the machine: the segments' record says when.
"""
import argparse
import datetime
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers"))
from peer_common import write_bench_table  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "configs", "run_paper.json")
STAGES = ["collect", "encoder", "latent", "dlearning", "baselines", "evaluate", "report"]
HEADER = ["stage", "wall [s]", "what"]


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def read_segments(out):
    path = os.path.join(out, "segments.json")
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return json.load(f)["segments"]


def write_segments(out, segments):
    path = os.path.join(out, "segments.json")
    with open(path + ".tmp", "w") as f:
        json.dump({"format": "cwp-paper-segments", "config": "configs/run_paper.json", "segments": segments},
                  f, indent=1)
    os.replace(path + ".tmp", path)


def done_stages(run):
    return [s for s in STAGES if os.path.exists(os.path.join(run, "stages", s + ".json"))]


def commit():
    r = subprocess.run(["git", "-C", ROOT, "rev-parse", "HEAD"], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else "unknown"


def run_segment(a, out, run):
    """One `cwp run` invocation, its log streamed to OUT/segments/N.log."""
    segments = read_segments(out)
    n = len(segments) + 1
    os.makedirs(os.path.join(out, "segments"), exist_ok=True)
    log = os.path.join(out, "segments", f"{n}.log")
    timing = log + ".time"
    cmd = ["nice", "-n", str(a.nice), "/usr/bin/time", "-v", "-o", timing, os.path.abspath(a.cwp), "run",
           "--config", CONFIG, "--out", run]
    record = {"segment": n, "start_utc": datetime.datetime.utcnow().isoformat(timespec="seconds") + "Z",
              "commit": commit(), "config_sha256": sha256(CONFIG), "nice": a.nice,
              "stages_before": done_stages(run) if os.path.isdir(run) else []}
    print(f"paper_scale_run: segment {n}: {' '.join(cmd)} (log {log})", flush=True)
    t0 = time.monotonic()
    with open(log, "w") as f:
        rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT).returncode
    record["wall_s"] = time.monotonic() - t0
    record["exit"] = rc
    peak = None
    if os.path.exists(timing):
        m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", open(timing).read())
        peak = int(m.group(1)) / 1024.0 if m else None
    record["peak_mb"] = peak
    record["stages_after"] = done_stages(run)
    segments.append(record)
    write_segments(out, segments)
    return rc


def status(out, run):
    segments = read_segments(out)
    done = done_stages(run) if os.path.isdir(run) else []
    print(f"paper_scale_run: {len(segments)} segment(s), {sum(s['wall_s'] for s in segments) / 3600:.2f} h "
          f"in all; stages done: {', '.join(done) or 'none'}")
    report = os.path.join(run, "encoder", "checkpoint.json")
    if "encoder" not in done and os.path.exists(report):
        c = json.load(open(report))
        print(f"paper_scale_run: encoder checkpoint at epoch {c.get('epoch')}")
    for s in segments:
        print(f"  segment {s['segment']}: {s['start_utc']} {s['wall_s']:.0f} s, exit {s['exit']}, "
              f"peak {s['peak_mb'] or 0:.0f} MB, stages after: {', '.join(s['stages_after'])}")


def stage_rows(run):
    rows, total = [], 0.0
    for s in STAGES:
        stamp = json.load(open(os.path.join(run, "stages", s + ".json")))
        secs = stamp["seconds"]
        what = ""
        if s == "encoder":
            rep = json.load(open(os.path.join(run, "encoder", "encoder_report.json")))
            secs = sum(e["wall_s"] for e in rep["history"])
            what = f"{len(rep['history'])} epochs, {rep['train_images']} training frames (sum of the epochs)"
        elif s == "collect":
            what = f"{os.path.getsize(os.path.join(run, 'data.h5')) / 2**20:.0f} MB data.h5"
        total += secs
        rows.append([s, round(secs, 1), what])
    return rows, total


def report(a, out, run):
    missing = [s for s in STAGES if s not in done_stages(run)]
    if missing:
        sys.exit(f"paper_scale_run: error: {run}: the run is not complete (missing stages: {', '.join(missing)})")
    segments = read_segments(out)
    rows, total = stage_rows(run)
    peak = max(s["peak_mb"] or 0 for s in segments)
    rows.append(["all stages", round(total, 1), f"{total / 3600:.1f} h of stage time; peak resident "
                 f"{peak:.0f} MB; {len(segments)} segment(s)"])
    print("| " + " | ".join(HEADER) + " |")
    print("|" + "---|" * len(HEADER))
    for row in rows:
        print("| " + " | ".join(str(v) for v in row) + " |")
    results = {"segments": segments, "stage_seconds_total": total, "peak_mb": peak}
    write_bench_table(a.json, "The paper-scale configuration run to completion: time and memory",
                      "python3 bench/paper_scale_run.py --cwp build/cwp --out DIR",
                      {"config": "configs/run_paper.json", "config_sha256": sha256(CONFIG)}, HEADER, rows,
                      [results])
    if a.metrics:
        shutil.copyfile(os.path.join(run, "metrics.json"), a.metrics)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cwp", help="the cwp executable (to run a segment)")
    p.add_argument("--out", required=True, help="the persistent directory (the run is OUT/run)")
    p.add_argument("--nice", type=int, default=19)
    p.add_argument("--status", action="store_true", help="print the segments and stages done")
    p.add_argument("--json", help="write the time and memory table of the complete run")
    p.add_argument("--metrics", help="with --json: copy the run's metrics.json here")
    a = p.parse_args()
    out = os.path.abspath(a.out)
    run = os.path.join(out, "run")
    if a.status:
        status(out, run)
        return
    if a.json:
        report(a, out, run)
        return
    if not a.cwp or not os.access(a.cwp, os.X_OK):
        sys.exit("paper_scale_run: error: --cwp must name the cwp executable")
    os.makedirs(out, exist_ok=True)
    rc = run_segment(a, out, run)
    status(out, run)
    sys.exit(rc)


if __name__ == "__main__":
    main()
