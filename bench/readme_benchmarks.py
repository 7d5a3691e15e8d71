#!/usr/bin/env python3
"""The README's benchmark tables, measured: every Google Benchmark binary in
bench/, run once in one invocation, each written as a cwp-bench-table that
`cwp tables` (scripts/readme_tables.sh) turns into the README's table. Also
the start-up times of four commands (mean of --startup-runs runs each).

    python3 bench/readme_benchmarks.py --build build --out docs/results/bench [--only NAME...]

A row is one benchmark: what it measures (the descriptions below, keyed by the
benchmark's name), its time per iteration, and its counters (certified,
frames/s, samples, ...) as the benchmark reports them. Each file records the
machine and the command. Long benchmarks run one iteration (`Iterations(1)` in
their sources): one sample each, on a machine that may drift within a session.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers"))
from peer_common import write_bench_table  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HEADER = ["benchmark", "what", "time", "figures"]

THREADS = {"0": "all cores", "1": "1 thread"}


def describe_lyapunov(name, args):
    n = re.search(r"_n(\d+)", name).group(1)
    unknowns = {"4": "12 unknowns", "32": "530 unknowns"}.get(n, "")
    if name.startswith("BM_PolicyEvaluation"):
        form = "rate form (bisection)" if "Rate" in name else "norm form D <= -eta |x|^2"
        return f"joint policy evaluation, n = {n}, {int(args[0]):,} pairs, {form}"
    solver = "SDPA" if "Sdpa" in name else "the built-in dense interior-point solver"
    return f"Lyapunov program, n = {n} ({unknowns}), {int(args[0]):,} samples, {solver}"


def describe_encoder(name, args):
    w, h, pct = args[0], args[1], int(args[2])
    width = "full width (the paper's ResNet-18)" if pct == 1000 else f"width {pct / 1000:g}"
    if pct == 375:
        width += " (the default)"
    if name.startswith("BM_TrainStep64"):
        return f"training step, batch 64 (B^2 pairs, Adam), {w}x{h}, {width}"
    return f"image to latent, batch 1, {w}x{h}, {width}, {THREADS.get(args[3], args[3])}"


DESCRIPTIONS = {
    "BM_DLearningIteration": lambda n, a: "one offline D-learning iteration on the quadcopter position "
    f"system (joint evaluation, rate form, policy improvement), {a[0]} trajectories",
    "BM_PendulumExample": lambda n, a: "pendulum example end to end (online, 5 iterations, 50 held-out "
    "evaluations)",
    "BM_Render_Learning64x48": lambda n, a: "render only, 64x48",
    "BM_Render_PaperSim720x405": lambda n, a: "render only, 720x405 (the paper's camera)",
    "BM_Render_Tello960x720": lambda n, a: "render only, 960x720 (the Tello's camera)",
    "BM_SimFrame_Learning64x48": lambda n, a: "camera frame with dynamics (render + 1/30 s of the 400 Hz "
    "quadrotor), 64x48, one core",
    "BM_SimFrame_PaperSim720x405": lambda n, a: "the same at 720x405",
    "BM_CollectRealPreset": lambda n, a: "collect the real-flight preset: 97 PBVS flights, quadrotor, "
    "64x48 frames, HDF5",
    "BM_Resize960x720To64x48": lambda n, a: "area resize 960x720 -> 64x48",
    "BM_ControlStep960x720Fused": lambda n, a: "control step: 960x720 frame -> resize -> encoder -> latent "
    f"policy, fused oneDNN chain (what flights run), {THREADS.get(a[0], a[0])}",
    "BM_ControlStep960x720": lambda n, a: "control step: 960x720 frame -> resize -> encoder -> latent "
    f"policy, libtorch op by op, {THREADS.get(a[0], a[0])}",
    "BM_DecodeTello960x720": lambda n, a: "H.264 decode of one 960x720 frame (libavcodec)",
    "BM_EmulatorFrame960x720": lambda n, a: f"emulator frame: render at {a[0]}% of 960x720, libx264 at "
    "960x720",
    "BM_FrameToCommand960x720": lambda n, a: "frame to command: one frame's datagrams -> decode -> 64x48 "
    "-> encoder -> policy",
}

BINARIES = [
    ("lyapunov", "The Lyapunov program and the joint policy evaluation (`lyapunov_bench`)"),
    ("dlearning", "D-learning (`dlearning_bench`)"),
    ("render", "Rendering (`render_bench`)"),
    ("sim", "Simulator (`sim_bench`)"),
    ("encoder", "Image encoder, libtorch 1.13 CPU (`encoder_bench`)"),
    ("control_step", "The control step (`control_step_bench`)"),
    ("tello", "Tello link (`tello_bench`)"),
]


def describe(binary, name, args):
    if binary == "lyapunov":
        return describe_lyapunov(name, args)
    if binary == "encoder":
        return describe_encoder(name, args)
    for key in sorted(DESCRIPTIONS, key=len, reverse=True):
        if name == key:
            return DESCRIPTIONS[key](name, args)
    return name


def format_time(value, unit):
    scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[unit]
    seconds = value * scale
    for u, s in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9)):
        if seconds >= s or u == "ns":
            return f"{seconds / s:.3g} {u}"


def format_counter(key, value):
    if key == "certified":
        return "certified" if value else "not certified"
    if abs(value) >= 1000:
        return f"{key} {value:,.0f}"
    return f"{key} {value:.3g}"


SKIP_KEYS = {"name", "family_index", "per_family_instance_index", "run_name", "run_type", "repetitions",
             "repetition_index", "threads", "iterations", "real_time", "cpu_time", "time_unit", "label",
             "aggregate_name", "aggregate_unit"}


def run_binary(build, binary, title, out_dir):
    path = os.path.join(build, "bench", f"{binary}_bench")
    if not os.access(path, os.X_OK):
        sys.exit(f"readme_benchmarks: error: {path} is not an executable (build the benchmarks first)")
    with tempfile.NamedTemporaryFile(suffix=".json") as tmp:
        t0 = time.monotonic()
        done = subprocess.run([path, f"--benchmark_out={tmp.name}", "--benchmark_out_format=json"],
                              capture_output=True, text=True)
        wall = time.monotonic() - t0
        if done.returncode != 0:
            sys.exit(f"readme_benchmarks: error: {path} failed ({done.returncode}): {done.stderr[-1500:]}")
        result = json.load(open(tmp.name))
    rows = []
    for b in result["benchmarks"]:
        if b.get("error_occurred"):
            sys.exit(f"readme_benchmarks: error: {path}: {b['name']}: {b.get('error_message', 'failed')}")
        parts = b["run_name"].split("/")
        name, args = parts[0], [p for p in parts[1:] if ":" not in p and p != "real_time"]
        figures = [format_counter(k, v) for k, v in b.items() if k not in SKIP_KEYS and isinstance(v, (int, float))]
        if b.get("label"):
            figures.append(b["label"])
        rows.append(["/".join([name] + args), describe(binary, name, args), format_time(b["real_time"], b["time_unit"]),
                     "; ".join(figures)])
    write_bench_table(os.path.join(out_dir, f"{binary}.json"), title, f"python3 bench/readme_benchmarks.py "
                      f"--build build --out docs/results/bench --only {binary}", {"binary": f"{binary}_bench"},
                      HEADER, rows, [{"context": result["context"], "wall_s": wall}])
    print(f"readme_benchmarks: {binary}_bench: {len(rows)} benchmarks in {wall:.0f} s", flush=True)


def startup(build, runs, out_dir):
    """Start-up: mean wall time of `runs` launches of four commands (the last fails on purpose)."""
    cwp = os.path.join(build, "cwp")
    with tempfile.TemporaryDirectory(prefix="cwp_startup_") as work:
        csv = os.path.join(work, "stable.csv")
        with open(csv, "w") as f:  # 7 trajectories of x' = -x in 2 dimensions, 5 samples each
            f.write("traj,t,x1,x2\n")
            for k in range(7):
                x = [1.0 + 0.1 * k, -0.5 + 0.2 * k]
                for i in range(5):
                    f.write(f"{k},{0.1 * i:.1f},{x[0]:.9g},{x[1]:.9g}\n")
                    x = [v * 0.9 for v in x]
        commands = [("`cwp --version`", [cwp, "--version"], 0),
                    ("`cwp tables metrics.json` (the default's)",
                     [cwp, "tables", os.path.join(ROOT, "docs", "results", "default", "metrics.json")], 0),
                    ("`cwp lyapunov` on a 7-trajectory CSV (SDP solve included)",
                     [cwp, "lyapunov", "--data", csv, "--out", os.path.join(work, "lyap")], 0),
                    ("`cwp act --policy /nonexistent` (loads the command module, then fails)",
                     [cwp, "act", "--policy", "/nonexistent"], None)]
        rows = []
        for what, cmd, want in commands:
            total = 0.0
            for _ in range(runs):
                t0 = time.monotonic()
                rc = subprocess.run(cmd, capture_output=True).returncode
                total += time.monotonic() - t0
                if want is not None and rc != want:
                    sys.exit(f"readme_benchmarks: error: {' '.join(cmd)} exited {rc}")
            rows.append([what, f"{runs} runs", format_time(total / runs, "s"), "mean wall time"])
    header = ["command", "runs", "wall time", "figure"]
    write_bench_table(os.path.join(out_dir, "startup.json"), "Start-up of a command",
                      "python3 bench/readme_benchmarks.py --build build --out docs/results/bench --only startup",
                      {"runs": runs}, header, rows, [{}])
    print(f"readme_benchmarks: start-up: {len(rows)} commands x {runs} runs", flush=True)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--build", required=True, help="the build directory (bench/*_bench, cwp)")
    p.add_argument("--out", required=True, help="where the tables go (docs/results/bench)")
    p.add_argument("--only", nargs="*", help="these only (lyapunov, dlearning, ..., startup)")
    p.add_argument("--startup-runs", type=int, default=20)
    a = p.parse_args()
    known = [b for b, _ in BINARIES] + ["startup"]
    for name in a.only or []:
        if name not in known:
            sys.exit(f"readme_benchmarks: error: --only {name}: not one of {', '.join(known)}")
    os.makedirs(a.out, exist_ok=True)
    for binary, title in BINARIES:
        if not a.only or binary in a.only:
            run_binary(a.build, binary, title, a.out)
    if not a.only or "startup" in a.only:
        startup(a.build, a.startup_runs, a.out)


if __name__ == "__main__":
    main()
