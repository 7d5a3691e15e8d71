"""bench/paper_scale_run.py against a stand-in for `cwp run` (a script that stamps
the stage it is asked for), so that the driver's bookkeeping — one stage per
segment, a failed segment followed by a rerun, each stage's peak and binary —
is checked without the hours of the real run."""
import json
import os
import subprocess
import sys
import textwrap
import time

HERE = os.path.dirname(os.path.abspath(__file__))
DRIVER = os.path.join(HERE, "paper_scale_run.py")
STAGES = ["collect", "encoder", "latent", "dlearning", "baselines", "evaluate", "report"]

# `cwp run --config C --out RUN --until STAGE`: prints the line `cwp run` prints
# when a stage starts, writes the files the driver's report reads, stamps STAGE;
# with FAKE_FAIL_AT=STAGE it fails there instead (no stamp).
FAKE_CWP = textwrap.dedent("""\
    #!/usr/bin/env python3
    import json, os, sys
    args = sys.argv[1:]
    assert args[0] == "run", args
    run, stage = args[args.index("--out") + 1], args[args.index("--until") + 1]
    os.makedirs(os.path.join(run, "stages"), exist_ok=True)
    print(f"[run] {stage:<9} ...", flush=True)
    if os.environ.get("FAKE_FAIL_AT") == stage:
        sys.exit(3)
    if os.environ.get("FAKE_WAIT_AT") == stage:  # as the encoder: a signal ends it, exit 1
        import signal, time
        def interrupted(*_):
            print("cwp: error: training interrupted; 3 epoch(s) checkpointed", flush=True)
            sys.exit(1)
        signal.signal(signal.SIGTERM, interrupted)
        open(os.path.join(run, "waiting"), "w").close()
        time.sleep(60)
        sys.exit(4)
    if stage == "collect":
        open(os.path.join(run, "data.h5"), "wb").write(b"x" * (3 << 20))
    if stage == "encoder":
        os.makedirs(os.path.join(run, "encoder"), exist_ok=True)
        json.dump({"history": [{"wall_s": 2.0}, {"wall_s": 3.0}], "train_images": 40},
                  open(os.path.join(run, "encoder", "encoder_report.json"), "w"))
    if stage == "report":
        json.dump({"format": "cwp-run-metrics"}, open(os.path.join(run, "metrics.json"), "w"))
    json.dump({"seconds": 1.5}, open(os.path.join(run, "stages", stage + ".json"), "w"))
    """)


def fake_cwp(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    exe = bin_dir / "cwp"
    exe.write_text(FAKE_CWP)
    exe.chmod(0o755)
    (bin_dir / "COMMIT").write_text("abc1234def\n")
    return str(exe)


def driver(*args, env=None):
    return subprocess.run([sys.executable, DRIVER, *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})})


def test_one_stage_per_segment_a_failure_then_a_rerun_and_the_table(tmp_path):
    exe, out = fake_cwp(tmp_path), str(tmp_path / "paper")
    failed = driver("--cwp", exe, "--out", out, env={"FAKE_FAIL_AT": "latent"})
    assert failed.returncode == 3, failed.stderr
    incomplete = driver("--out", out, "--json", str(tmp_path / "early.json"))
    assert incomplete.returncode != 0
    assert "the run is not complete (missing stages: latent, dlearning" in incomplete.stderr
    assert not (tmp_path / "early.json").exists()

    done = driver("--cwp", exe, "--out", out)
    assert done.returncode == 0, done.stderr
    segments = json.load(open(os.path.join(out, "segments.json")))["segments"]
    assert [s["stage"] for s in segments] == ["collect", "encoder", "latent"] + STAGES[2:]
    assert [s["exit"] for s in segments] == [0, 0, 3, 0, 0, 0, 0, 0]
    assert all(s["binary_commit"] == "abc1234def" and s["peak_mb"] > 0 for s in segments)
    assert "segment 3: " in done.stdout and "ran: latent" in done.stdout

    table, metrics = tmp_path / "run.json", tmp_path / "metrics.json"
    rep = driver("--out", out, "--json", str(table), "--metrics", str(metrics))
    assert rep.returncode == 0, rep.stderr
    t = json.load(open(table))
    rows = {r[0]: r for r in t["rows"]}
    assert list(rows) == STAGES + ["all stages"]
    # The encoder's seconds are its epochs' sum; latent ran in segments 3 (failed) and 4.
    assert rows["encoder"][1] == 5.0 and "2 epochs, 40 training frames" in rows["encoder"][4]
    assert rows["latent"][3] == "3 (abc1234), 4 (abc1234)"
    assert rows["collect"][2] > 0 and "3 MB data.h5" in rows["collect"][4]
    assert rows["all stages"][1] == 5.0 + 6 * 1.5 and rows["all stages"][3] == "8"
    assert json.load(open(metrics)) == {"format": "cwp-run-metrics"}

    # A segment stopped with its driver (log and start file, no record): reconciled
    # from its log, its peak marked as not exact.
    seg = os.path.join(out, "segments")
    open(os.path.join(seg, "9.log"), "w").write("[run] report    ...\n")
    open(os.path.join(seg, "9.start"), "w").write("1766000000.0\n")
    st = driver("--out", out, "--status")
    assert "segment 9: " in st.stdout and "exit None" in st.stdout and "ran: report" in st.stdout
    assert "segment 9, its log " in st.stdout and "s ago: [run] report    ..." in st.stdout
    assert driver("--out", out, "--json", str(table)).returncode == 0
    rows = {r[0]: r for r in json.load(open(table))["rows"]}
    assert rows["report"][3] == "8 (abc1234), 9 (?, sampled)"


def test_a_signal_to_the_driver_reaches_the_segment_and_is_recorded(tmp_path):
    exe, out = fake_cwp(tmp_path), str(tmp_path / "paper")
    p = subprocess.Popen([sys.executable, DRIVER, "--cwp", exe, "--out", out],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "FAKE_WAIT_AT": "encoder"})
    waiting = os.path.join(out, "run", "waiting")
    for _ in range(3000):
        if os.path.exists(waiting):
            break
        time.sleep(0.01)
    assert os.path.exists(waiting), "the stand-in never reached the encoder"
    p.send_signal(15)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 1, err
    segments = json.load(open(os.path.join(out, "segments.json")))["segments"]
    assert [s["stage"] for s in segments] == ["collect", "encoder"]
    encoder = segments[1]
    assert encoder["exit"] == 1 and encoder["interrupted"] and encoder["peak_mb"] > 0
    assert "encoder" not in encoder["stages_after"]


def test_a_driver_leading_its_session_sets_the_sessions_group_to_its_nice(tmp_path):
    if not os.path.exists("/proc/self/autogroup"):
        import pytest
        pytest.skip("no autogroup scheduling in this kernel")
    exe, out = fake_cwp(tmp_path), str(tmp_path / "paper")
    led = subprocess.run([sys.executable, DRIVER, "--cwp", exe, "--out", out, "--nice", "17"],
                         capture_output=True, text=True, start_new_session=True)
    assert led.returncode == 0, led.stderr
    assert "paper_scale_run: session group at nice 17 (/autogroup-" in led.stdout
    # In the caller's session the driver leaves the caller's group alone.
    shared = driver("--cwp", exe, "--out", str(tmp_path / "again"))
    assert shared.returncode == 0 and "session group" not in shared.stdout
