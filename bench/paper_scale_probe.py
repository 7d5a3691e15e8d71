#!/usr/bin/env python3
"""The paper-scale configuration's first two stages, measured: time and memory.

configs/run_paper.json has never run to completion on the 2-core machine; this
probe measures what bounds it there. It runs the config's own collection section
(301 trajectories of up to 60 s on the quadrotor, 128x72 learning frames) and
its encoder section for --epochs epochs (the config trains 30), each as its own
`cwp` process under /usr/bin/time, and reports wall time, peak resident memory,
the data set's size and frame count, and the encoder's time per epoch. Without
--full-resolution the 720x405 frames the config also stores are not rendered or
stored (they would be ~300 KB each; no stage reads them): the learning frames are
then rendered at 128x72 directly rather than area-resized from 720x405, the same
sizes for every later stage.

    python3 bench/paper_scale_probe.py --cwp build/cwp --json FILE [--epochs 1]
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

HEADER = ["stage", "what", "wall [s]", "peak resident [MB]", "output"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def timed(cmd):
    """Runs cmd under /usr/bin/time -v: (wall seconds, peak resident MB)."""
    t0 = time.monotonic()
    done = subprocess.run(["/usr/bin/time", "-v"] + cmd, capture_output=True, text=True)
    wall = time.monotonic() - t0
    if done.returncode != 0:
        sys.exit(f"paper_scale_probe: {' '.join(cmd)} failed ({done.returncode}): {done.stderr[-2000:]}")
    peak_kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", done.stderr).group(1))
    return wall, peak_kb / 1024.0


def frame_counts(h5):
    """(trajectories, frames) of a flight data set, through the module cwp (python/)."""
    import cwp  # noqa: E402  (the build's module, on sys.path above)

    data = cwp.read_flight_dataset(h5, images=False)
    return len(data.trajectories), data.num_frames


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cwp", required=True)
    p.add_argument("--epochs", type=int, default=1)
    p.add_argument("--full-resolution", action="store_true", help="also render and store 720x405 frames")
    p.add_argument("--json")
    a = p.parse_args()
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(a.cwp)), "python"))
    with open(os.path.join(ROOT, "configs", "run_paper.json")) as f:
        paper = json.load(f)
    collect = paper["collect"]
    collect["camera"]["store_full_resolution"] = a.full_resolution
    encoder = dict(paper["encoder"])
    epochs_configured = encoder["training"]["epochs"]
    encoder["training"] = dict(encoder["training"], epochs=a.epochs)
    with tempfile.TemporaryDirectory(prefix="cwp_paper_probe_") as work:
        with open(os.path.join(work, "collect.json"), "w") as f:
            json.dump(collect, f)
        with open(os.path.join(work, "encoder.json"), "w") as f:
            json.dump(encoder, f)
        collect_s, collect_mb = timed([a.cwp, "collect", "--quiet", "--config", os.path.join(work, "collect.json"),
                                       "--out", os.path.join(work, "data")])
        h5 = os.path.join(work, "data", "data.h5")
        size_mb = os.path.getsize(h5) / 2**20
        counts = frame_counts(h5)
        enc_s, enc_mb = timed([a.cwp, "train-encoder", "--quiet", "--data", h5, "--config",
                               os.path.join(work, "encoder.json"), "--out", os.path.join(work, "encoder")])
        report = json.load(open(os.path.join(work, "encoder", "encoder_report.json")))
    epoch_s = sum(e["wall_s"] for e in report["history"]) / len(report["history"])
    results = {"collect_s": collect_s, "collect_peak_mb": collect_mb, "data_mb": size_mb,
               "trajectories": counts[0], "frames": counts[1],
               "train_images": report["train_images"], "val_images": report["val_images"],
               "encoder_s": enc_s, "encoder_peak_mb": enc_mb, "epoch_s": epoch_s, "epochs_run": a.epochs,
               "epochs_configured": epochs_configured,
               "encoder_configured_estimate_s": epoch_s * epochs_configured,
               "full_resolution": a.full_resolution}
    rows = [["collect", f"{counts[0]} trajectories, {counts[1]} frames at 128x72"
             + (" + 720x405" if a.full_resolution else ""),
             round(collect_s, 1), round(collect_mb), f"{size_mb:.0f} MB data.h5"],
            ["encoder", f"{a.epochs} of {epochs_configured} epochs, {report['train_images']} training frames",
             round(enc_s, 1), round(enc_mb), f"{epoch_s:.0f} s per epoch"],
            ["encoder (estimate)", f"{epochs_configured} epochs at the measured epoch time",
             round(epoch_s * epochs_configured), "", f"{epoch_s * epochs_configured / 3600:.1f} h"]]
    print("| " + " | ".join(HEADER) + " |")
    print("|" + "---|" * len(HEADER))
    for row in rows:
        print("| " + " | ".join(str(v) for v in row) + " |")
    if a.json:
        write_bench_table(a.json, "The paper-scale configuration's collection and encoder, measured",
                          "python3 bench/paper_scale_probe.py --cwp build/cwp --json FILE",
                          {"config": "configs/run_paper.json", "epochs": a.epochs,
                           "full_resolution": a.full_resolution}, HEADER, rows, [results])


if __name__ == "__main__":
    main()
