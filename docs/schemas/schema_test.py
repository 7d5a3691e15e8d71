#!/usr/bin/env python3
"""The ctest JsonOutputsMatchSchemas: cwp's JSON outputs against docs/schemas/.

Usage: schema_test.py --cwp BUILD/cwp --schemas docs/schemas --results docs/results [--keep]

1. Every committed result file under --results validates.
2. A few fast commands (about 1 s each: log, lyapunov, learn, compare, evaluate,
   example, collect + train-encoder, train-ddpg) write into a temporary directory,
   and everything they wrote validates; each of the formats they write must be
   among the files (a command that silently stopped writing one fails here).
3. Deliberately broken copies (a required field of the wrong type, a missing
   required field, no format) fail validate.py with a line naming the file and
   the JSON path.
Prints what failed and exits 1; 0 when all passed.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import validate  # noqa: E402  (docs/schemas/validate.py)

# The formats the commands below write. The offline RL baseline's report is
# cwp-ddpg-report (`train-ddpg`) or, since the command became `train-rl` (alias
# train-ddpg), cwp-rl-report: either one.
EXPECTED = {"cwp-log", "cwp-lyapunov", "cwp-policy-evaluation", "cwp-learn-report", "cwp-policy-2",
            "cwp-dfunction-2", "cwp-compare", "cwp-evaluation", "cwp-example-report", "cwp-encoder",
            "cwp-encoder-checkpoint", "cwp-encoder-report"}
RL_REPORTS = {"cwp-ddpg-report", "cwp-rl-report"}

# Tiny inputs of the simulator commands (as in src/cwp/app/cli_test.cc).
COLLECT_CONFIG = {
    "collect": {"scenario": {"preset": "real", "grid_points": [1, 2, 2], "num_starts": 3},
                "vehicle": "kinematic", "max_duration_s": 2.0, "seed": 2},
    "camera": {"preset": "tello", "width": 32, "height": 24}}
TRAIN_CONFIG = {
    "encoder": {"input_width": 32, "input_height": 24, "width_multiplier": 0.25},
    "training": {"epochs": 1, "batch_size": 32, "frame_stride": 2, "validation_fraction": 0.25, "seed": 4}}


def commands(cwp, inp, out):
    """(name, argv) of the commands, in order (later ones read earlier outputs).

    One libtorch thread each: ctest runs tests side by side, and an oversubscribed
    libtorch is ten times slower (train-encoder: 2 s on one thread, 27 s on two
    cores shared with a build).
    """
    log = os.path.join(out, "log", "log.csv")
    return [
        ("log", [cwp, "log", "linear", "--quiet", "--grid", "8", "--horizon", "4", "--noise", "0.05",
                 "--hold", "0.2", "--out", os.path.join(out, "log")]),
        ("lyapunov", [cwp, "lyapunov", "--quiet", "--data", log, "--out", os.path.join(out, "lyapunov")]),
        ("learn", [cwp, "learn", "--quiet", "--data", log, "--out", os.path.join(out, "learn"), "--iterations", "2",
                   "--policy-steps", "50", "--bc-steps", "100", "--hidden", "16", "--threads", "1"]),
        ("compare", [cwp, "compare", "linear", "--quiet", "--policy", os.path.join(out, "learn"), "--starts", "4",
                     "--out", os.path.join(out, "compare")]),
        ("example", [cwp, "example", "linear", "--quiet", "--out", os.path.join(out, "example"), "--iterations", "1",
                     "--grid", "8", "--eval-starts", "4", "--hidden", "16", "--policy-steps", "50", "--threads", "1"]),
        ("train-ddpg", [cwp, "train-ddpg", "--quiet", "--data", log, "--out", os.path.join(out, "rl"), "--steps", "50",
                        "--batch", "32", "--hidden", "16", "--threads", "1"]),
        ("evaluate", [cwp, "evaluate", "--vehicle", "kinematic", "--no-grid", "--random-starts", "2", "--threads", "1",
                      "--out", os.path.join(out, "evaluate_pbvs")]),
        ("collect", [cwp, "collect", "--quiet", "--config", os.path.join(inp, "collect.json"),
                     "--out", inp]),
        ("train-encoder", [cwp, "train-encoder", "--quiet", "--data", os.path.join(inp, "data.h5"), "--config",
                           os.path.join(inp, "train.json"), "--threads", "1", "--out", os.path.join(out, "encoder")]),
        ("evaluate mlvs", [cwp, "evaluate", "--controller", "mlvs", "--encoder", os.path.join(out, "encoder"),
                           "--vehicle", "kinematic", "--no-grid", "--random-starts", "1", "--threads", "1",
                           "--out", os.path.join(out, "evaluate_mlvs")]),
    ]


def run_commands(cwp, inp, out, failures):
    os.makedirs(os.path.join(out, "log"))
    for name, cfg in (("collect.json", COLLECT_CONFIG), ("train.json", TRAIN_CONFIG)):
        with open(os.path.join(inp, name), "w") as f:
            json.dump(cfg, f)
    for name, argv in commands(cwp, inp, out):
        t0 = time.monotonic()
        r = subprocess.run(argv, capture_output=True, text=True, timeout=120)
        print("  cwp %-14s %.1f s" % (name, time.monotonic() - t0))
        # `cwp lyapunov` exits 3 when the data are not certified (its outputs are written).
        if r.returncode != 0 and not (name == "lyapunov" and r.returncode == 3):
            failures.append("cwp %s exited %d: %s" % (name, r.returncode, r.stderr.strip()[-2000:]))
            return False
    return True


def validate_tree(schemas, root, failures):
    """Validates every JSON file under root; returns the formats of the valid ones."""
    files, errors = validate.expand([root], [])
    failures += errors
    formats = set()
    for f in files:
        fmt, errs = validate.validate_file(schemas, f)
        failures += errs
        if fmt and not errs:
            formats.add(fmt)
    return files, formats


def negative(schema_dir, out, neg, failures):
    """Broken copies must fail validate.py, each with a line naming the file and the path."""
    def broken(src, name, change):
        with open(os.path.join(out, src)) as f:
            doc = json.load(f)
        change(doc)
        path = os.path.join(neg, name)
        with open(path, "w") as f:
            json.dump(doc, f)
        return path

    cases = [
        # a required field of the wrong type
        (broken("compare/compare.json", "starts_not_integer.json", lambda d: d.__setitem__("starts", "4")),
         "$.starts"),
        # a required field of the wrong type, nested
        (broken("learn/report.json", "eta_not_number.json", lambda d: d["evaluation"].__setitem__("eta", "fast")),
         "$.evaluation.eta"),
        # a missing required field
        (broken("learn/dfunction.json", "no_P.json", lambda d: d.pop("P")), "$: 'P' is a required property"),
        # no format: no schema to pick
        (broken("lyapunov/lyapunov.json", "no_format.json", lambda d: d.pop("format", None)), "$.format"),
    ]
    r = subprocess.run([sys.executable, os.path.join(HERE, "validate.py"), schema_dir, neg],
                       capture_output=True, text=True)
    if r.returncode != 1:
        failures.append("validate.py on the broken copies exited %d, expected 1" % r.returncode)
    lines = r.stdout.splitlines()
    for path, where in cases:
        if not any(line.startswith(path + ": ") and where in line for line in lines):
            failures.append("validate.py did not report %s at %s; it printed:\n%s" % (path, where, r.stdout))


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cwp", required=True, help="the cwp binary")
    ap.add_argument("--schemas", default=HERE, help="the schema directory (docs/schemas)")
    ap.add_argument("--results", required=True, help="the committed results (docs/results)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary directory")
    args = ap.parse_args(argv)
    schemas = validate.Schemas(args.schemas)
    failures = []

    print("committed results: %s" % args.results)
    files, formats = validate_tree(schemas, args.results, failures)
    print("  %d files (%s)" % (len(files), ", ".join(sorted(formats))))

    tmp = tempfile.mkdtemp(prefix="cwp_schema_test_")
    inp, out, neg = (os.path.join(tmp, d) for d in ("in", "out", "neg"))
    for d in (inp, out, neg):
        os.makedirs(d)
    try:
        print("fresh outputs: %s" % out)
        if run_commands(args.cwp, inp, out, failures):
            files, formats = validate_tree(schemas, out, failures)
            print("  %d files (%s)" % (len(files), ", ".join(sorted(formats))))
            missing = sorted(EXPECTED - formats) + ([] if formats & RL_REPORTS else ["cwp-rl-report"])
            if missing:
                failures.append("no valid file of format(s) %s among the outputs" % ", ".join(missing))
            print("broken copies: %s" % neg)
            negative(args.schemas, out, neg, failures)
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)

    for line in failures:
        print("FAIL " + line)
    print("%s: %d failure(s)" % ("JsonOutputsMatchSchemas", len(failures)))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
