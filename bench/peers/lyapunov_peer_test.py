"""The CVXOPT twin of the Lyapunov program solves the program cwp solves: on a
small stable system both find the same eta (docs/lyapunov-program.md)."""
import os
import sys
import tempfile

import pytest

sys.path.insert(0, os.path.dirname(__file__))
import lyapunov_peer  # noqa: E402

pytest.importorskip("cvxopt")


def test_cvxopt_and_cwp_find_the_same_eta_on_a_stable_system():
    cwp = os.path.join(os.environ.get("CWP_BINARY_DIR", "build"), "cwp")
    with tempfile.TemporaryDirectory() as work:
        r = lyapunov_peer.compare(cwp, n=3, pairs=400, seed=7, work=work)
    assert r["certified_cwp"]
    assert r["cvxopt_status"] == "optimal"
    assert r["eta_cwp"] > 0
    assert r["eta_relative_difference"] < 1e-5, r
    assert r["objective_relative_difference"] < 1e-6, r
