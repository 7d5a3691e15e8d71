#!/usr/bin/env python3
"""The paper-scale configuration run to completion, across interruptions.

configs/run_paper.json (301 trajectories, 30 encoder epochs at 128x72, 100,000
baseline steps, 100 random starts) takes many hours on the 2-core machine, longer
than one working session. This script runs `cwp run` on it in a persistent
directory and, when it is stopped (a session's end, a kill), runs it again: `cwp
run` keeps every finished stage and the encoder resumes from its last epoch, so the
outputs equal an uninterrupted run's (docs/artefacts.md). Each invocation is one
*segment*, `cwp run --until STAGE` for the next stage not done, run at `nice` (so
that other work on the machine keeps its cores), so that a segment's peak memory
is one stage's; the segments are recorded in OUT/segments.json with their stage,
the binary's commit (a COMMIT file beside a copied binary), wall time, peak
resident memory (sampled every minute, so a segment stopped with its driver keeps
what was seen; the exact peak when it ends) and exit status, and each one's log
is OUT/segments/N.log (the stages it ran are read from it).

Linux's autogroup scheduling (kernel.sched_autogroup_enabled, on here) shares the
cores between sessions first and applies nice only within one: a driver started
in a session of its own (setsid, so that it outlives the shell that started it)
would take half the machine from the other work whatever its segments' nice.
So a driver that leads its session also sets its session's group to --nice.

    python3 bench/paper_scale_run.py --cwp build/cwp --out DIR [--nice 19]
    python3 bench/paper_scale_run.py --out DIR --status
    python3 bench/paper_scale_run.py --out DIR --json FILE [--metrics FILE]

--json (once the run is complete) writes the time and memory table: every
stage's own seconds (from its stamp in OUT/run/stages; the encoder's as the sum
of its epochs, which spans segments), the peak resident memory of the segments
that ran it (and which binaries they were), the data set's size; --metrics copies the run's metrics.json (the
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
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers"))
from peer_common import write_bench_table  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "configs", "run_paper.json")
STAGES = ["collect", "encoder", "latent", "dlearning", "baselines", "evaluate", "report"]
HEADER = ["stage", "wall [s]", "peak resident [MB]", "segments (binary)", "what"]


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


def peak_mb_of(pid):
    """The peak resident memory so far of process `pid` [MB] (VmHWM), or None."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def reconcile(out, segments):
    """Records the segments whose driver was stopped with them (a session's end
    kills both): their log and start file exist, their record does not. Their
    wall time runs to the log's last write; their peak memory is the last one
    sampled, if any."""
    known = {s["segment"] for s in segments}
    logs = os.path.join(out, "segments")
    numbers = sorted(int(m.group(1)) for m in (re.match(r"(\d+)\.log$", f) for f in os.listdir(logs)) if m) \
        if os.path.isdir(logs) else []
    for n in numbers:
        if n in known:
            continue
        start_file = os.path.join(logs, f"{n}.start")
        start = float(open(start_file).read().split()[0]) if os.path.exists(start_file) else None
        end = os.path.getmtime(os.path.join(logs, f"{n}.log"))
        segments.append({"segment": n, "exit": None, "interrupted": True,
                         "start_utc": datetime.datetime.utcfromtimestamp(start).isoformat(timespec="seconds") + "Z"
                         if start else None,
                         "wall_s": end - start if start else None, "peak_mb": None, "stages_after": []})
    segments.sort(key=lambda s: s["segment"])
    return segments


def binary_commit(cwp):
    """The commit the binary was built at: a COMMIT file beside it (a copied
    binary), else None."""
    path = os.path.join(os.path.dirname(os.path.abspath(cwp)), "COMMIT")
    return open(path).read().strip() if os.path.exists(path) else None


def stages_in_log(out, n):
    """The stages segment n started, from its log's "[run] STAGE ..." lines."""
    log = os.path.join(out, "segments", f"{n}.log")
    if not os.path.exists(log):
        return []
    text = open(log, errors="replace").read()
    return [s for s in STAGES if re.search(r"\[run\] " + s + r" +\.\.\.", text)]


def wait_sampling(child, record, out, segments, t0):
    """Waits for `child`, sampling its peak memory into `record` every minute;
    returns (exit code, the child's own peak resident memory [MB], whether the
    driver was asked to stop). SIGINT and SIGTERM to the driver are passed on to
    the child (cwp run ends the encoder's step and keeps its checkpoint) and the
    child is waited for, so the record ends with its real exit and peak."""
    stop = []

    def forward(signum, _frame):
        stop.append(signum)
        child.send_signal(signum)

    old = {sig: signal.signal(sig, forward) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        code, peak = wait_child(child, record, out, segments, t0)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    return code, peak, bool(stop)


def wait_child(child, record, out, segments, t0):
    last = time.monotonic()
    while True:
        pid, status, usage = os.wait4(child.pid, os.WNOHANG)
        if pid:
            child.returncode = os.waitstatus_to_exitcode(status)
            return child.returncode, usage.ru_maxrss / 1024.0
        if time.monotonic() - last >= 60:
            last = time.monotonic()
            record["peak_mb"] = peak_mb_of(child.pid) or record["peak_mb"]
            record["wall_s"] = last - t0
            write_segments(out, segments)
        time.sleep(1)


def run_segment(a, out, run, stage):
    """One `cwp run --until STAGE` invocation at `nice` (so each segment runs one
    stage, or part of the encoder's, and its peak memory is that stage's), its
    log streamed to OUT/segments/N.log. The record is written when the segment
    starts and every minute after, so a driver stopped with it leaves its start,
    time so far and peak memory."""
    os.makedirs(os.path.join(out, "segments"), exist_ok=True)
    segments = reconcile(out, read_segments(out))
    n = max([s["segment"] for s in segments], default=0) + 1
    log = os.path.join(out, "segments", f"{n}.log")
    cmd = [os.path.abspath(a.cwp), "run", "--config", CONFIG, "--out", run, "--until", stage]
    start = time.time()
    with open(os.path.join(out, "segments", f"{n}.start"), "w") as f:
        f.write(f"{start}\n")
    record = {"segment": n, "start_utc": datetime.datetime.utcfromtimestamp(start).isoformat(timespec="seconds")
              + "Z", "stage": stage, "commit": commit(), "binary_commit": binary_commit(a.cwp),
              "cwp_sha256": sha256(os.path.abspath(a.cwp)),
              "config_sha256": sha256(CONFIG), "nice": a.nice, "exit": None,
              "interrupted": True, "wall_s": 0.0, "peak_mb": None,
              "stages_before": done_stages(run) if os.path.isdir(run) else [], "stages_after": []}
    segments.append(record)
    write_segments(out, segments)
    print(f"paper_scale_run: segment {n}: nice -n {a.nice} {' '.join(cmd)} (log {log})", flush=True)
    t0 = time.monotonic()
    with open(log, "w") as f:
        child = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, preexec_fn=lambda: os.nice(a.nice))
        rc, peak, stopped = wait_sampling(child, record, out, segments, t0)
    record["wall_s"] = time.monotonic() - t0
    record["peak_mb"] = peak
    record["exit"] = rc
    record["interrupted"] = rc < 0 or stopped or "training interrupted" in open(log, errors="replace").read()
    record["stages_after"] = done_stages(run)
    write_segments(out, segments)
    return 130 if stopped and rc == 0 else rc


def status(out, run):
    segments = reconcile(out, read_segments(out))
    done = done_stages(run) if os.path.isdir(run) else []
    print(f"paper_scale_run: {len(segments)} segment(s), {sum(s['wall_s'] or 0 for s in segments) / 3600:.2f} h "
          f"in all; stages done: {', '.join(done) or 'none'}")
    report = os.path.join(run, "encoder", "checkpoint.json")
    if "encoder" not in done and os.path.exists(report):
        c = json.load(open(report))
        print(f"paper_scale_run: encoder checkpoint at epoch {c.get('epoch')}")
    for s in segments:
        print(f"  segment {s['segment']}: {s['start_utc']} {s['wall_s'] or 0:.0f} s, exit {s['exit']}, "
              f"peak {s['peak_mb'] or 0:.0f} MB, ran: {', '.join(stages_in_log(out, s['segment']))}")
    if segments and segments[-1]["exit"] is None:
        last = last_progress(out, segments[-1]["segment"])
        if last:
            print(f"  segment {segments[-1]['segment']}, its log {last[1]:.0f} s ago: {last[0]}")


def last_progress(out, n):
    """The last progress line ("[...] ...") of segment n's log and the seconds
    since the log was written (a running stage writes at least every minute), or
    None. The encoder's line carries its own estimate of the time left."""
    log = os.path.join(out, "segments", f"{n}.log")
    if not os.path.exists(log):
        return None
    with open(log, "rb") as f:
        offset = max(0, os.path.getsize(log) - 4096)
        f.seek(offset)
        lines = f.read().decode(errors="replace").splitlines()
    if offset > 0:
        lines = lines[1:]  # the first may be the end of a line read from its middle
    lines = [l for l in lines if l.startswith("[")]
    return (lines[-1].strip(), time.time() - os.path.getmtime(log)) if lines else None


def segment_stages(out, s):
    """The stages segment `s` ran: its record's stage (one per segment), else
    (records of an older driver) the stages its log shows starting."""
    return [s["stage"]] if s.get("stage") else stages_in_log(out, s["segment"])


def stage_peaks(out, segments, stage):
    """The peak resident memory [MB] of the segments that ran `stage`, and those
    segments as "N (binary commit)", "sampled" where the peak is the last of the
    minutely samples (a segment stopped with its driver: no exit recorded), not
    the exact one the driver reads when the segment ends;
    None when no segment's peak is known."""
    ran = [s for s in segments if stage in segment_stages(out, s)]
    peaks = [s["peak_mb"] for s in ran if s.get("peak_mb")]
    names = ", ".join(f"{s['segment']} ({(s.get('binary_commit') or '?')[:7]}"
                      f"{'' if s.get('exit') is not None else ', sampled'})" for s in ran)
    return (round(max(peaks)) if peaks else None), names


def stage_rows(out, run, segments):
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
        peak, names = stage_peaks(out, segments, s)
        rows.append([s, round(secs, 1), peak, names, what])
    return rows, total


def report(a, out, run):
    missing = [s for s in STAGES if s not in done_stages(run)]
    if missing:
        sys.exit(f"paper_scale_run: error: {run}: the run is not complete (missing stages: {', '.join(missing)})")
    segments = reconcile(out, read_segments(out))
    rows, total = stage_rows(out, run, segments)
    peak = max([s["peak_mb"] or 0 for s in segments], default=0)
    rows.append(["all stages", round(total, 1), round(peak), f"{len(segments)}",
                 f"{total / 3600:.1f} h of stage time"])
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


def nice_own_session(nice):
    """Sets this session's autogroup to `nice` when the driver leads its session
    (under setsid), so that nice also holds against other sessions' work; a
    driver in the shell's session leaves the shell's group alone. Returns what
    it did, for the log."""
    path = "/proc/self/autogroup"
    if os.getsid(0) != os.getpid() or not os.path.exists(path):
        return None
    try:
        with open(path, "w") as f:
            f.write(str(nice))
    except OSError as e:
        return f"could not set {path} to nice {nice}: {e}"
    return f"session group at nice {nice} ({open(path).read().strip()})"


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
    if a.metrics and not a.json:
        sys.exit("paper_scale_run: error: --metrics goes with --json")
    if a.json:
        report(a, out, run)
        return
    if not a.cwp or not os.access(a.cwp, os.X_OK):
        sys.exit("paper_scale_run: error: --cwp must name the cwp executable")
    os.makedirs(out, exist_ok=True)
    did = nice_own_session(a.nice)
    if did:
        print(f"paper_scale_run: {did}", flush=True)
    rc = 0
    while rc == 0:
        missing = [s for s in STAGES if s not in (done_stages(run) if os.path.isdir(run) else [])]
        if not missing:
            break
        rc = run_segment(a, out, run, missing[0])
        if rc == 0 and missing[0] not in done_stages(run):
            sys.exit(f"paper_scale_run: error: cwp run --until {missing[0]} ended without stamping it")
    status(out, run)
    sys.exit(rc)


if __name__ == "__main__":
    main()
