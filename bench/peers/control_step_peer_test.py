"""The control step's PyTorch twin runs cwp's own step: from the files the
benchmark exports, PyTorch gives the same latent error and command as cwp's fused
chain (and as its libtorch path) on the same frame."""
import os
import sys
import tempfile

import pytest

sys.path.insert(0, os.path.dirname(__file__))
import control_step_peer  # noqa: E402

pytest.importorskip("torch")
pytest.importorskip("cv2")


def test_the_twin_computes_cwps_control_step():
    bench = os.path.join(os.environ.get("CWP_BINARY_DIR", "build"), "bench", "control_step_bench")
    if not os.path.exists(bench):
        pytest.skip(f"{bench} not built (CWP_BUILD_BENCHMARKS=OFF)")
    with tempfile.TemporaryDirectory() as work:
        r = control_step_peer.compare(bench, threads=1, steps=5, repetitions=1, work=work)
    a = r["agreement"]
    # Float rounding of two implementations of the same float32 network.
    assert a["e_max_abs_difference"] < 1e-5 * a["e_scale"], a
    assert a["e_libtorch_max_abs_difference"] < 1e-5 * a["e_scale"], a
    assert a["u_max_abs_difference"] < 1e-5, a
    assert r["cwp_fused_ms"] > 0 and r["twin_best_ms"] > 0
