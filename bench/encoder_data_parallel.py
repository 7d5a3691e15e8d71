#!/usr/bin/env python3
"""Data-parallel encoder training: samples/s against processes, on one machine.

Collects the real-flight preset (97 PBVS flights, seeded) unless --data is given,
then trains the default encoder for one epoch (4,387 training frames) as one
process with 1 and with all threads, and as 2 and 4 processes of one thread each
(`cwp train-encoder --world-size N --rank R --master 127.0.0.1:PORT`), with
BatchNorm over the whole batch and over each shard. Reports the epoch's wall time
(training and rank 0's held-out loss), samples/s, the epoch's training loss and
the held-out Spearman correlation of the result.

    python3 bench/encoder_data_parallel.py --cwp build/cwp --json FILE
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers"))
from peer_common import run_ranks, write_bench_table  # noqa: E402

HEADER = ["processes", "threads each", "BatchNorm", "epoch [s]", "samples/s", "vs 1 process, 1 thread",
          "training loss", "loss vs 1 process (relative)", "held-out Spearman"]


def train(cwp, data, config, out, processes, threads, shard):
    common = [cwp, "train-encoder", "--quiet", "--data", data, "--config", config, "--out", out,
              "--threads", str(threads)]
    codes = run_ranks(common, processes, ["--shard-batchnorm"] if shard else [])
    if any(codes):
        sys.exit(f"encoder_data_parallel: training with {processes} processes failed: {codes}")
    report = json.load(open(os.path.join(out, "encoder_report.json")))
    epoch = report["history"][0]
    return {"processes": processes, "threads": threads,
            "batchnorm": report.get("data_parallel_batchnorm", "whole batch"),
            "epoch_s": epoch["wall_s"], "samples_per_s": report["train_images"] / epoch["wall_s"],
            "train_loss": epoch["train_loss"],
            "spearman": report["quality_held_out"]["spearman_latent_vs_position_distance"]}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cwp", required=True)
    p.add_argument("--data", help="a collected data.h5 (default: collect the real-flight preset)")
    p.add_argument("--json")
    a = p.parse_args()
    cores = os.cpu_count()
    with tempfile.TemporaryDirectory(prefix="cwp_dp_scaling_") as work:
        data = a.data
        if not data:
            with open(os.path.join(work, "collect.json"), "w") as f:
                json.dump({"collect": {"scenario": {"preset": "real"}, "vehicle": "quadrotor", "seed": 1}}, f)
            subprocess.check_call([a.cwp, "collect", "--quiet", "--config", os.path.join(work, "collect.json"),
                                   "--out", os.path.join(work, "data")])
            data = os.path.join(work, "data", "data.h5")
        config = os.path.join(work, "train.json")
        with open(config, "w") as f:
            json.dump({"training": {"epochs": 1, "seed": 1}}, f)
        cases = [(1, 1, False), (1, cores, False), (2, 1, False), (2, 1, True), (4, 1, False), (4, 1, True)]
        rows, results = [], []
        print("| " + " | ".join(HEADER) + " |")
        print("|" + "---|" * len(HEADER))
        for k, (processes, threads, shard) in enumerate(cases):
            r = train(a.cwp, data, config, os.path.join(work, f"out{k}"), processes, threads, shard)
            first = results[0] if results else r
            r["speedup"] = r["samples_per_s"] / first["samples_per_s"]
            r["loss_relative_difference"] = (r["train_loss"] - first["train_loss"]) / first["train_loss"]
            results.append(r)
            row = [processes, threads, r["batchnorm"], round(r["epoch_s"], 1), round(r["samples_per_s"], 1),
                   round(r["speedup"], 2), round(r["train_loss"], 6),
                   float(f"{r['loss_relative_difference']:.2g}"), round(r["spearman"], 4)]
            rows.append(row)
            print("| " + " | ".join(str(v) for v in row) + " |", flush=True)
    if a.json:
        write_bench_table(a.json, "Data-parallel encoder training on one machine: one epoch of the default encoder",
                          "python3 bench/encoder_data_parallel.py --cwp build/cwp --json FILE",
                          {"data": a.data or "cwp collect, real-flight preset, quadrotor, seed 1",
                                  "training": {"epochs": 1, "seed": 1}}, HEADER, rows, results)


if __name__ == "__main__":
    main()
