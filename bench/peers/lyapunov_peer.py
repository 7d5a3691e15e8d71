#!/usr/bin/env python3
"""The Lyapunov program against CVXOPT, process against process, on identical data.

For each state dimension n the script writes one data set (a stable random linear
system xdot = A x, trajectories of 20 samples at dt = 0.05 s from unit-sphere starts,
seeded), then times two processes on it:

  cwp      `cwp lyapunov --data D.csv --out DIR` (start-up, CSV parsing, the program
           by constraint generation, the certificate, writing its outputs);
  cvxopt   `python3 lyapunov_peer.py --cvxopt D.csv` (start-up, CSV parsing, the same
           program with every pair as a row, solved by cvxopt.solvers.sdp).

The program is docs/lyapunov-program.md's, in the same scaled form as
src/cwp/lyapunov/lyapunov_program.cc: maximize eta/rho + w sigma over P = P', eta,
sigma subject to x_i'P x_i - x_i+1'P x_i+1 >= eta dt_i |x_i|^2 for every
consecutive pair, P - sigma I >= 0, sigma >= 0, I - P >= 0. Both report eta
recomputed from their P (min over the pairs of the decrease rate), so the two etas
compare directly.

    python3 bench/peers/lyapunov_peer.py --cwp build/cwp            # n = 4, 8, 16, 32
    python3 bench/peers/lyapunov_peer.py --cwp build/cwp --n 4 --pairs 2000
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from peer_common import write_bench_table  # noqa: E402

W = 0.1  # LyapunovOptions::w, the default of `cwp lyapunov`
SAMPLES_PER_TRAJECTORY = 20
DT_S = 0.05


HEADER = ["n", "pairs", "cwp [s]", "CVXOPT [s]", "CVXOPT / cwp", "eta cwp [1/s]", "eta CVXOPT [1/s]",
          "eta relative difference", "objective relative difference"]


def expm(a):
    """exp(a) by scaling and squaring with a Taylor series (a small, well scaled)."""
    norm = np.linalg.norm(a, 1)
    squarings = max(0, int(np.ceil(np.log2(max(norm, 1e-16)))) + 1)
    b = a / (2.0**squarings)
    term = np.eye(a.shape[0])
    out = term.copy()
    for k in range(1, 20):
        term = term @ b / k
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


def write_stable_data(path, n, pairs, seed):
    """A stable random linear system's trajectories as a trajectory CSV."""
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((n, n)) / np.sqrt(n)
    a = g - (np.linalg.eigvals(g).real.max() + 0.5) * np.eye(n)
    step = expm(a * DT_S)
    trajectories = -(-pairs // (SAMPLES_PER_TRAJECTORY - 1))
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["traj", "t"] + [f"x{j + 1}" for j in range(n)])
        for k in range(trajectories):
            x = rng.standard_normal(n)
            x /= np.linalg.norm(x)
            for i in range(SAMPLES_PER_TRAJECTORY):
                out.writerow([f"traj{k}", repr(i * DT_S)] + [repr(v) for v in x])
                x = step @ x


def read_pairs(path):
    """(x_i, x_i+1 - x_i, dt_i) of every consecutive pair of every trajectory."""
    rows = {}
    order = []
    with open(path) as f:
        reader = csv.reader(f)
        header = next(reader)
        n = sum(1 for h in header if h.startswith("x"))
        for r in reader:
            if r[0] not in rows:
                rows[r[0]] = []
                order.append(r[0])
            rows[r[0]].append([float(v) for v in r[1 : 2 + n]])
    xs, ds, dts = [], [], []
    for label in order:
        a = np.array(rows[label])
        xs.append(a[:-1, 1:])
        ds.append(a[1:, 1:] - a[:-1, 1:])
        dts.append(a[1:, 0] - a[:-1, 0])
    return np.vstack(xs), np.vstack(ds), np.concatenate(dts)


def solve_cvxopt(path):
    """The program on every pair with cvxopt.solvers.sdp; returns a result dict."""
    from cvxopt import matrix, solvers

    x, d, dt = read_pairs(path)
    n = x.shape[1]
    norm2 = (x * x).sum(axis=1)
    floor = 1e-6 * np.sqrt(norm2.max())  # min_state_norm_relative's default
    keep = norm2 > floor * floor
    x, d, dt, norm2 = x[keep], d[keep], dt[keep], norm2[keep]
    rates = np.linalg.norm(d, axis=1) / (dt * np.sqrt(norm2))
    rho = np.sort(rates)[len(rates) // 2]  # the upper median, as the C++ code takes it
    rms = np.sqrt(norm2.mean())
    x, d = x / rms, d / rms
    s = 1.0 / (rho * dt * (x * x).sum(axis=1))
    # Row r: value_r(P) = -s_r (2 x'P d + d'P d) >= eta/rho, with P = sum p_jk E_jk.
    jj, kk = np.triu_indices(n)
    off = jj != kk
    coef = np.where(
        off,
        2.0 * (x[:, jj] * d[:, kk] + x[:, kk] * d[:, jj]) + 2.0 * d[:, jj] * d[:, kk],
        2.0 * x[:, jj] * d[:, jj] + d[:, jj] ** 2,
    )
    m = len(jj)
    rows = x.shape[0]
    gl = np.zeros((rows + 1, m + 2))
    gl[:rows, :m] = s[:, None] * coef  # -value_r(P) + eta' <= 0
    gl[:rows, m] = 1.0
    gl[rows, m + 1] = -1.0  # sigma >= 0
    hl = np.zeros(rows + 1)
    # The two matrix inequalities, column-major vec of n x n blocks:
    # P - sigma I >= 0 (h = 0, G z = -(P - sigma I)) and I - P >= 0 (h = I, G z = P).
    basis = np.zeros((n * n, m))
    for c, (j, k) in enumerate(zip(jj, kk)):
        basis[j + k * n, c] = 1.0
        basis[k + j * n, c] = 1.0
    eye = np.eye(n).reshape(-1, order="F")
    g1 = np.zeros((n * n, m + 2))
    g1[:, :m] = -basis
    g1[:, m + 1] = eye
    g2 = np.zeros((n * n, m + 2))
    g2[:, :m] = basis
    c = np.zeros(m + 2)
    c[m] = -1.0  # maximize eta' + w sigma
    c[m + 1] = -W
    solvers.options["show_progress"] = False
    # Tighter than CVXOPT's defaults (1e-7, 1e-6, 1e-7), to match the accuracy of
    # cwp's solve (gap and feasibility 1e-7 on the scaled program, eta recomputed).
    solvers.options["abstol"] = 1e-9
    solvers.options["reltol"] = 1e-9
    solvers.options["feastol"] = 1e-9
    t0 = time.perf_counter()
    sol = solvers.sdp(
        matrix(c),
        Gl=matrix(gl),
        hl=matrix(hl),
        Gs=[matrix(g1), matrix(g2)],
        hs=[matrix(np.zeros((n, n))), matrix(np.eye(n))],
    )
    solve_s = time.perf_counter() - t0
    z = np.array(sol["x"]).ravel()
    p = np.zeros((n, n))
    p[jj, kk] = z[:m]
    p[kk, jj] = z[:m]
    values = -s * (2.0 * ((x @ p) * d).sum(axis=1) + ((d @ p) * d).sum(axis=1))
    eigenvalues = np.linalg.eigvalsh(p)
    return {
        "status": sol["status"],
        "eta": float(values.min() * rho),
        "eta_solver": float(z[m] * rho),
        "rho": float(rho),
        "lambda_min_P": float(eigenvalues.min()),
        "lambda_max_P": float(eigenvalues.max()),
        "pairs": int(rows),
        "solve_s": solve_s,
    }


def timed(cmd):
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        sys.exit(f"lyapunov_peer: {' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip()}")
    return wall, done.stdout


def compare(cwp, n, pairs, seed, work):
    data = os.path.join(work, f"stable_n{n}.csv")
    write_stable_data(data, n, pairs, seed)
    out = os.path.join(work, f"cwp_n{n}")
    cwp_s, _ = timed([cwp, "lyapunov", "--data", data, "--out", out])
    ours = json.load(open(os.path.join(out, "lyapunov.json")))
    peer_s, text = timed([sys.executable, os.path.abspath(__file__), "--cvxopt", data])
    peer = json.loads(text)
    # The program's objective eta/rho + w lambda_min(P), from each one's P and eta.
    k1 = float(np.linalg.eigvalsh(np.array(ours["P"])).min())
    ours_objective = ours["eta"] / ours["rho"] + W * k1
    peer_objective = peer["eta"] / peer["rho"] + W * peer["lambda_min_P"]
    return {
        "n": n,
        "pairs": peer["pairs"],
        "cwp_s": cwp_s,
        "cvxopt_s": peer_s,
        "speedup": peer_s / cwp_s,
        "eta_cwp": ours["eta"],
        "eta_cvxopt": peer["eta"],
        "eta_relative_difference": abs(ours["eta"] - peer["eta"]) / abs(peer["eta"]),
        "objective_cwp": ours_objective,
        "objective_cvxopt": peer_objective,
        "objective_relative_difference": abs(ours_objective - peer_objective) / abs(peer_objective),
        "certified_cwp": ours["certified"],
        "cvxopt_status": peer["status"],
    }


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cwp", help="the cwp program (build/cwp)")
    p.add_argument("--n", type=int, nargs="*", default=[4, 8, 16, 32])
    p.add_argument("--pairs", type=int, default=30000, help="decrease constraints per data set")
    p.add_argument("--seed", type=int, default=1234)
    p.add_argument("--json", help="also write the rows to this file")
    p.add_argument("--cvxopt", metavar="CSV", help=argparse.SUPPRESS)  # the peer process
    a = p.parse_args()
    if a.cvxopt:
        print(json.dumps(solve_cvxopt(a.cvxopt)))
        return
    if not a.cwp:
        p.error("--cwp is required")
    rows = []
    with tempfile.TemporaryDirectory(prefix="cwp_lyapunov_peer_") as work:
        print("| " + " | ".join(HEADER) + " |")
        print("|" + "---|" * len(HEADER))
        for n in a.n:
            r = compare(a.cwp, n, a.pairs, a.seed + n, work)
            rows.append(r)
            print(
                f"| {r['n']} | {r['pairs']} | {r['cwp_s']:.2f} | {r['cvxopt_s']:.2f} | "
                f"{r['speedup']:.2f}x | {r['eta_cwp']:.6g} | {r['eta_cvxopt']:.6g} | "
                f"{r['eta_relative_difference']:.1e} | {r['objective_relative_difference']:.1e} |",
                flush=True,
            )
    if a.json:
        write_bench_table(a.json, "The Lyapunov program, cwp against CVXOPT, process against process",
                          "python3 bench/peers/lyapunov_peer.py --cwp build/cwp --json FILE",
                          {"seed": a.seed, "w": W, "pairs": a.pairs, "n": a.n}, HEADER, [
                [r["n"], r["pairs"], r["cwp_s"], r["cvxopt_s"], r["speedup"], r["eta_cwp"],
                 r["eta_cvxopt"], r["eta_relative_difference"], r["objective_relative_difference"]]
                for r in rows
            ], rows)


if __name__ == "__main__":
    main()
