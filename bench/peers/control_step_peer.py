#!/usr/bin/env python3
"""The control step against its PyTorch twin, in the same invocation.

The control step is what a flight waits on between two camera frames: a 960x720
gray frame in, a velocity command out (area resize to 64x48, the image encoder
psi, e = psi(I) - s*, u = c(e)). The script

  1. runs `control_step_bench --export-peer=DIR`, which writes the benchmark's own
     encoder (psi as TorchScript, BatchNorm folded), policy (policy_torchscript.pt),
     target and measured frames and its results on them;
  2. builds the twin from those files in PyTorch: torch.jit.load, eval,
     torch.jit.freeze (and, timed separately, torch.jit.optimize_for_inference,
     PyTorch's own fused path through oneDNN), OpenCV's INTER_AREA resize,
     torch.inference_mode; checks that the twin's e and u equal cwp's;
  3. times the twin (median of repetitions of many steps) and runs the benchmark
     (cwp's libtorch path and its fused oneDNN chain) with the same thread count,
     and prints the ratios.

    python3 bench/peers/control_step_peer.py --bench build/bench/control_step_bench
    python3 bench/peers/control_step_peer.py --bench ... --threads 1 --json FILE
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from peer_common import twin_environment, write_bench_table  # noqa: E402

HEADER = ["threads", "path", "median [ms]", "PyTorch twin / path"]


def read_pgm(path):
    with open(path, "rb") as f:
        data = f.read()
    magic, width, height, maxval, pixels = data.split(maxsplit=4)
    if magic != b"P5" or maxval != b"255":
        sys.exit(f"control_step_peer: {path}: not an 8-bit binary PGM")
    return np.frombuffer(pixels, dtype=np.uint8).reshape(int(height), int(width))


class Twin:
    """The control step in PyTorch with cwp's exported networks."""

    def __init__(self, directory, optimize):
        import cv2
        import torch

        self.cv2, self.torch = cv2, torch
        encoder = torch.jit.load(os.path.join(directory, "encoder_torchscript.pt")).eval()
        encoder = torch.jit.freeze(encoder)
        if optimize:
            encoder = torch.jit.optimize_for_inference(encoder)
        self.encoder = encoder
        self.policy = torch.jit.freeze(
            torch.jit.load(os.path.join(directory, "policy", "policy_torchscript.pt")).eval())
        with torch.inference_mode():
            self.s_star = self.encode(read_pgm(os.path.join(directory, "target.pgm")))

    def encode(self, frame):
        small = self.cv2.resize(frame, (64, 48), interpolation=self.cv2.INTER_AREA)
        x = self.torch.from_numpy(small).view(1, 1, 48, 64)
        return self.encoder(x)[0].double()

    def step(self, frame):
        e = self.encode(frame) - self.s_star
        return e, self.policy(e)


def time_twin(twin, frame, steps, repetitions):
    """Median over repetitions of the mean step time [ms]."""
    with twin.torch.inference_mode():
        for _ in range(max(20, steps // 10)):
            twin.step(frame)
        means = []
        for _ in range(repetitions):
            t0 = time.perf_counter()
            for _ in range(steps):
                twin.step(frame)
            means.append((time.perf_counter() - t0) * 1e3 / steps)
    return float(np.median(means))


def run_bench(bench, threads, repetitions):
    """{benchmark name: median real time [ms]} of the two control-step benchmarks."""
    arg = 0 if threads == os.cpu_count() else threads
    done = subprocess.run(
        [bench, f"--benchmark_filter=BM_ControlStep960x720(Fused)?/{arg}/",
         f"--benchmark_repetitions={repetitions}", "--benchmark_report_aggregates_only=true",
         "--benchmark_format=json"],
        capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"control_step_peer: {bench} failed ({done.returncode}): {done.stderr.strip()}")
    out = {}
    for b in json.loads(done.stdout)["benchmarks"]:
        # One repetition reports the run itself, several their median.
        if b.get("aggregate_name") == "median" or (repetitions == 1 and b["run_type"] == "iteration"):
            assert b["time_unit"] == "ms", b
            out["fused" if "Fused" in b["run_name"] else "libtorch"] = b["real_time"]
    return out


def check_equal(twin, directory):
    """The twin's e and u on the measured frame against cwp's (fused and libtorch)."""
    expected = json.load(open(os.path.join(directory, "expected.json")))
    with twin.torch.inference_mode():
        e, u = twin.step(read_pgm(os.path.join(directory, "frame.pgm")))
    e, u = e.numpy(), u.numpy()
    scale = 1.0 + np.abs(expected["e"]).max()
    return {
        "e_max_abs_difference": float(np.abs(e - expected["e"]).max()),
        "u_max_abs_difference": float(np.abs(u - expected["u"]).max()),
        "e_libtorch_max_abs_difference": float(np.abs(e - expected["e_libtorch"]).max()),
        "e_scale": float(scale),
    }


def compare(bench, threads, steps, repetitions, work):
    import torch

    torch.set_num_threads(threads)
    exported = subprocess.run([bench, f"--export-peer={work}"], capture_output=True, text=True)
    if exported.returncode != 0:
        sys.exit(f"control_step_peer: {bench} --export-peer failed: {exported.stderr.strip()}")
    frame = read_pgm(os.path.join(work, "frame.pgm"))
    frozen = Twin(work, optimize=False)
    optimized = Twin(work, optimize=True)
    agreement = check_equal(frozen, work)
    twin_ms = {"frozen": time_twin(frozen, frame, steps, repetitions),
               "optimize_for_inference": time_twin(optimized, frame, steps, repetitions)}
    peer = min(twin_ms.values())
    ours = run_bench(bench, threads, repetitions)
    return {
        "threads": threads,
        "twin_ms": twin_ms,
        "twin_best_ms": peer,
        "cwp_libtorch_ms": ours["libtorch"],
        "cwp_fused_ms": ours["fused"],
        "speedup_fused": peer / ours["fused"],
        "speedup_libtorch": peer / ours["libtorch"],
        "agreement": agreement,
        "torch_version": torch.__version__,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bench", required=True, help="the control_step_bench program")
    p.add_argument("--threads", type=int, nargs="*", default=[1, os.cpu_count()])
    p.add_argument("--steps", type=int, default=400, help="steps per timed repetition of the twin")
    p.add_argument("--repetitions", type=int, default=7)
    p.add_argument("--json", help="also write the rows to this file (format cwp-bench-table)")
    a = p.parse_args()
    # OpenBLAS at one thread as cwp has it: set before torch loads it.
    os.environ.update({k: v for k, v in twin_environment(1).items() if k == "OPENBLAS_NUM_THREADS"})
    results, rows = [], []
    print("| " + " | ".join(HEADER) + " |")
    print("|" + "---|" * len(HEADER))
    for threads in a.threads:
        with tempfile.TemporaryDirectory(prefix="cwp_control_step_peer_") as work:
            r = compare(a.bench, threads, a.steps, a.repetitions, work)
        results.append(r)
        for path, ms in [("PyTorch twin (frozen)", r["twin_ms"]["frozen"]),
                         ("PyTorch twin (optimize_for_inference)", r["twin_ms"]["optimize_for_inference"]),
                         ("cwp, libtorch op by op", r["cwp_libtorch_ms"]),
                         ("cwp, fused oneDNN chain", r["cwp_fused_ms"])]:
            row = [threads, path, round(ms, 3), round(r["twin_best_ms"] / ms, 2)]
            rows.append(row)
            print(f"| {row[0]} | {row[1]} | {row[2]:.3f} | {row[3]:.2f}x |", flush=True)
    print("agreement with cwp:", json.dumps([r["agreement"] for r in results]))
    if a.json:
        write_bench_table(a.json, "The control step (960x720 frame to velocity), cwp against its PyTorch twin",
                          "python3 bench/peers/control_step_peer.py --bench build/bench/control_step_bench --json FILE",
                          {"threads": a.threads, "steps": a.steps, "repetitions": a.repetitions,
                       "encoder": "EncoderOptions{} (64x48, width 0.375), seed 1",
                       "policy": "bench/latent_policy.h (32 -> 3)"}, HEADER, rows, results)


if __name__ == "__main__":
    main()
