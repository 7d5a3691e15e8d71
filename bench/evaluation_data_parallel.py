#!/usr/bin/env python3
"""The evaluation's rollouts across processes: runs/s against processes, one machine.

Collects the real-flight preset (97 PBVS flights, seeded) and trains the default
encoder for one epoch unless --encoder is given, then evaluates the MLVS image
controller on that encoder (the learned image controllers' cost per step: render
the frame, encode it, command) from the 97 grid starts and 20 held-out starts on
the quadrotor, as one process with 1 and with all threads
(`cwp evaluate --threads T`) and as 2 and 4 processes of one thread each
(`cwp evaluate --world-size N --rank R --master 127.0.0.1:PORT`). Reports the wall
time of each (process start to the last exit), runs/s, and whether rank 0's
evaluation.json equals the one-process file byte for byte.

    python3 bench/evaluation_data_parallel.py --cwp build/cwp --json FILE
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers"))
from peer_common import run_ranks, write_bench_table  # noqa: E402

HEADER = ["processes", "threads each", "runs", "wall [s]", "runs/s", "vs 1 process, 1 thread",
          "evaluation.json equals 1 process"]
RANDOM_STARTS = 20


def evaluate(cwp, encoder, out, processes, threads):
    common = [cwp, "evaluate", "--quiet", "--controller", "mlvs", "--encoder", encoder,
              "--vehicle", "quadrotor", "--random-starts", str(RANDOM_STARTS), "--threads", str(threads),
              "--out", out]
    t0 = time.monotonic()
    codes = run_ranks(common, processes)
    wall = time.monotonic() - t0
    if any(codes):
        sys.exit(f"evaluation_data_parallel: the evaluation with {processes} processes failed: {codes}")
    with open(os.path.join(out, "evaluation.json"), "rb") as f:
        text = f.read()
    runs = len(json.loads(text)["runs"])
    return {"processes": processes, "threads": threads, "runs": runs, "wall_s": wall,
            "runs_per_s": runs / wall}, text


def trained_encoder(cwp, work):
    with open(os.path.join(work, "collect.json"), "w") as f:
        json.dump({"collect": {"scenario": {"preset": "real"}, "vehicle": "quadrotor", "seed": 1}}, f)
    subprocess.check_call([cwp, "collect", "--quiet", "--config", os.path.join(work, "collect.json"),
                           "--out", os.path.join(work, "data")])
    with open(os.path.join(work, "train.json"), "w") as f:
        json.dump({"training": {"epochs": 1, "seed": 1}}, f)
    encoder = os.path.join(work, "encoder")
    subprocess.check_call([cwp, "train-encoder", "--quiet", "--data", os.path.join(work, "data", "data.h5"),
                           "--config", os.path.join(work, "train.json"), "--out", encoder])
    return encoder


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cwp", required=True)
    p.add_argument("--encoder", help="a `cwp train-encoder` directory (default: train one, one epoch)")
    p.add_argument("--json")
    a = p.parse_args()
    cores = os.cpu_count()
    with tempfile.TemporaryDirectory(prefix="cwp_eval_scaling_") as work:
        encoder = a.encoder or trained_encoder(a.cwp, work)
        cases = [(1, 1), (1, cores), (2, 1), (4, 1)]
        rows, results, reference = [], [], None
        print("| " + " | ".join(HEADER) + " |")
        print("|" + "---|" * len(HEADER))
        for k, (processes, threads) in enumerate(cases):
            r, text = evaluate(a.cwp, encoder, os.path.join(work, f"eval{k}"), processes, threads)
            reference = reference or text
            first = results[0] if results else r
            r["speedup"] = r["runs_per_s"] / first["runs_per_s"]
            r["equals_one_process"] = text == reference
            results.append(r)
            row = [processes, threads, r["runs"], round(r["wall_s"], 1), round(r["runs_per_s"], 2),
                   round(r["speedup"], 2), "yes" if r["equals_one_process"] else "no"]
            rows.append(row)
            print("| " + " | ".join(str(v) for v in row) + " |", flush=True)
    if a.json:
        write_bench_table(a.json, "The evaluation's rollouts across processes on one machine: MLVS, "
                          "97 grid + 20 held-out starts, quadrotor",
                          "python3 bench/evaluation_data_parallel.py --cwp build/cwp --json FILE",
                          {"encoder": a.encoder or "cwp collect (real-flight preset, quadrotor, seed 1), "
                           "then cwp train-encoder (default encoder, 1 epoch, seed 1)",
                           "random_starts": RANDOM_STARTS}, HEADER, rows, results)
    if not all(r["equals_one_process"] for r in results):
        sys.exit("evaluation_data_parallel: a distributed evaluation differs from one process's")


if __name__ == "__main__":
    main()
