#!/usr/bin/env python3
"""One D-learning iteration against its PyTorch twin, in the same invocation.

An offline iteration of Algorithm 1 is the evaluation's programs (least squares
and the semidefinite program, Eigen and SDPA) and the policy improvement: Adam
steps on the perceptron policy under the learned D (src/cwp/dlearning/
d_learning.cc, ImprovePolicy). The improvement is the libtorch part and, on the
benchmark's data, nearly all of the iteration's time. The script

  1. runs `dlearning_bench --benchmark_filter=BM_DLearningIteration/27/`, which
     reports the iteration's time, the improvement's time and its shapes (states,
     state and action dimensions);
  2. runs the improvement's twin in PyTorch, in its own process with OpenBLAS at
     one thread as cwp has it, with those shapes and the default
     options: the policy u = u_max tanh(x L + r N_c(xs / r)) (homogeneous
     residual, N_c 4 layers of 64, float64), D(x, u) = x'Qx + 2 x'R u, the loss
     (shortfall to the target quantile, softmin, mean decrease, trust region and
     support penalties), 500 Adam steps on minibatches of 512 from a seeded
     permutation, the last 10% of the losses read back (as cwp does);
  3. repeats both, alternately, and prints the medians' ratio twin / cwp.

    python3 bench/peers/dlearning_peer.py --bench build/bench/dlearning_bench
"""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from peer_common import twin_environment, write_bench_table  # noqa: E402

HEADER = ["threads", "states", "Adam steps", "cwp improvement [s]", "PyTorch twin [s]",
          "twin / cwp", "cwp iteration [s]"]

# DLearningOptions' defaults (src/cwp/dlearning/d_learning.h).
HIDDEN, LAYERS, STEPS, BATCH, LEARNING_RATE = 64, 4, 500, 512, 1e-3
TRUST_WEIGHT, MEAN_WEIGHT, TARGET_QUANTILE, SOFTMIN_TEMPERATURE = 1e4, 0.05, 0.75, 0.05


def run_bench(bench, threads):
    env = dict(os.environ, CWP_MAX_THREADS=str(threads))
    done = subprocess.run([bench, "--benchmark_filter=BM_DLearningIteration/27/",
                           "--benchmark_format=json"], capture_output=True, text=True, env=env)
    if done.returncode != 0:
        sys.exit(f"dlearning_peer: {bench} failed ({done.returncode}): {done.stderr.strip()}")
    (b,) = json.loads(done.stdout)["benchmarks"]
    return b


def twin_improvement(states, n, m, threads, seed=11):
    """Seconds of STEPS Adam steps of the improvement loss in PyTorch."""
    import torch

    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    f64 = torch.float64
    x = torch.randn(states, n, dtype=f64)
    x_scale = x.pow(2).mean(0).sqrt()
    u_max = torch.ones(m, dtype=f64)
    layers = []
    width = n
    for _ in range(LAYERS - 1):
        layers += [torch.nn.Linear(width, HIDDEN), torch.nn.ReLU()]
        width = HIDDEN
    layers.append(torch.nn.Linear(width, m))
    net = torch.nn.Sequential(*layers).double()
    linear = (0.1 * torch.randn(n, m, dtype=f64)).requires_grad_(True)
    a = torch.randn(n, n, dtype=f64)
    Q = -(a @ a.t()) - torch.eye(n, dtype=f64)
    R = 0.3 * torch.randn(n, m, dtype=f64)

    def policy(xb):
        xs = xb / x_scale
        r = xs.norm(2, 1, keepdim=True)
        return u_max * torch.tanh(xb @ linear + r * net(xs / r.clamp_min(1e-12)))

    def d(xb, u):
        return ((xb @ Q) * xb).sum(1) + 2.0 * ((xb @ R) * u).sum(1)

    with torch.no_grad():
        u_ref = policy(x)
        u_c0 = u_ref + 0.05 * torch.randn_like(u_ref)
        den = (x * x).sum(1).clamp_min(1e-300)
        xs_norm = (x / x_scale).norm(2, 1)
        radius = (xs_norm / xs_norm.median()).clamp_max(1.0).unsqueeze(1)
        q_ref = -d(x, u_ref) / den
        q_scale = max(q_ref.abs().median().item(), 1e-12)
        q_target = torch.quantile(q_ref, TARGET_QUANTILE).item() / q_scale
    trust_region = support = 0.05
    opt = torch.optim.Adam(list(net.parameters()) + [linear], lr=LEARNING_RATE)
    rng = np.random.default_rng(seed)
    order, pos = rng.permutation(states), 0
    tail = max(1, STEPS // 10)
    t0 = time.perf_counter()
    total = 0.0
    for step in range(STEPS):
        if pos >= states:
            order, pos = rng.permutation(states), 0
        idx = torch.from_numpy(order[pos:pos + BATCH])
        pos += BATCH
        xb = x.index_select(0, idx)
        u = policy(xb)
        q = -d(xb, u) / den.index_select(0, idx) / q_scale
        shortfall = torch.relu(q_target - q)
        softmin = SOFTMIN_TEMPERATURE * (torch.logsumexp(-q / SOFTMIN_TEMPERATURE, 0)
                                         - np.log(q.shape[0]))
        loss = (shortfall * shortfall).mean() + softmin - MEAN_WEIGHT * q.mean()
        rb = radius.index_select(0, idx)
        tr = torch.relu((u - u_ref.index_select(0, idx)).abs() / u_max - trust_region * rb)
        sp = torch.relu((u - u_c0.index_select(0, idx)).abs() / u_max - support * rb)
        loss = loss + TRUST_WEIGHT * (tr * tr).mean() + TRUST_WEIGHT * (sp * sp).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step >= STEPS - tail:
            total += loss.item()
    return time.perf_counter() - t0


def compare(bench, threads, repetitions):
    """Medians over `repetitions` of cwp's iteration and the twin, run alternately
    (the machine's load drifts; alternating gives both the same drift)."""
    cwp_improvement, cwp_iteration, twin = [], [], []
    for _ in range(repetitions):
        b = run_bench(bench, threads)
        states, n, m = int(b["improvement_states"]), int(b["state_dim"]), int(b["action_dim"])
        cwp_improvement.append(b["improvement_s"])
        cwp_iteration.append(b["iteration_s"])
        done = subprocess.run([sys.executable, os.path.abspath(__file__), "--twin",
                               f"{states},{n},{m},{threads}"], capture_output=True, text=True,
                              env=twin_environment(threads))
        if done.returncode != 0:
            sys.exit(f"dlearning_peer: the twin failed ({done.returncode}): {done.stderr.strip()}")
        twin.append(float(done.stdout))
    ours, peer = float(np.median(cwp_improvement)), float(np.median(twin))
    return {"threads": threads, "states": states, "state_dim": n, "action_dim": m,
            "steps": STEPS, "batch": BATCH, "repetitions": repetitions,
            "cwp_improvement_s": ours, "cwp_iteration_s": float(np.median(cwp_iteration)),
            "twin_improvement_s": peer, "speedup_improvement": peer / ours,
            "cwp_improvement_runs_s": cwp_improvement, "twin_improvement_runs_s": twin}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bench", help="the dlearning_bench program")
    p.add_argument("--twin", metavar="STATES,N,M,THREADS", help=argparse.SUPPRESS)  # the twin process
    p.add_argument("--threads", type=int, nargs="*", default=[1, os.cpu_count()])
    p.add_argument("--repetitions", type=int, default=3, help="runs of each side (medians)")
    p.add_argument("--json", help="also write the rows to this file (format cwp-bench-table)")
    a = p.parse_args()
    if a.twin:
        print(twin_improvement(*[int(v) for v in a.twin.split(",")]))
        return
    if not a.bench:
        p.error("--bench is required")
    import torch

    results, rows = [], []
    print("| " + " | ".join(HEADER) + " |")
    print("|" + "---|" * len(HEADER))
    for threads in a.threads:
        r = compare(a.bench, threads, a.repetitions)
        results.append(r)
        row = [threads, r["states"], STEPS, round(r["cwp_improvement_s"], 3),
               round(r["twin_improvement_s"], 3), round(r["speedup_improvement"], 2),
               round(r["cwp_iteration_s"], 3)]
        rows.append(row)
        print(f"| {row[0]} | {row[1]} | {row[2]} | {row[3]:.3f} | {row[4]:.3f} | {row[5]:.2f}x | "
              f"{row[6]:.3f} |", flush=True)
    if a.json:
        write_bench_table(a.json, "One D-learning iteration's policy improvement, cwp against its PyTorch twin",
                          "python3 bench/peers/dlearning_peer.py --bench build/bench/dlearning_bench --json FILE",
                          {"threads": a.threads, "repetitions": a.repetitions, "hidden": HIDDEN, "layers": LAYERS, "steps": STEPS,
                       "batch": BATCH, "torch_version": torch.__version__,
                       "data": "BM_DLearningIteration/27: the multicopter, 27 grid starts, seed 11"}, HEADER, rows, results)


if __name__ == "__main__":
    main()
