"""Tests of the Python module cwp against known answers (run by ctest PythonTests)."""
import math
import os
import pathlib

import numpy as np
import pytest

import cwp

SOURCE = pathlib.Path(os.environ.get("CWP_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[1]))
CORPUS = SOURCE / "fuzz" / "corpus" / "flight_dataset"


def rotation_data():
    # xdot = A x, eigenvalues -1 +- 2i: |x|^2 contracts by exp(-2t) in every
    # direction, so the best sample rate with lambda_max(P) <= 1 is P = I's,
    # eta = (1 - exp(-2 dt)) / dt (cmake/install_test/certify.cc).
    A = np.array([[-1.0, 2.0], [-2.0, -1.0]])
    return cwp.sample_linear_trajectories(A, 20, 50, 0.05, seed=1)


def test_version_is_the_librarys():
    assert cwp.__version__.count(".") == 2


def test_lyapunov_certifies_the_rotation_with_the_known_rate():
    v = cwp.solve_lyapunov(rotation_data())
    assert v["certified"] is True
    assert v["eta"] == pytest.approx((1 - math.exp(-0.1)) / 0.05, abs=1e-3)
    assert np.allclose(v["P"], np.eye(2), atol=1e-3)
    assert "certified" in v["report"]


def test_lyapunov_refuses_an_unstable_system():
    data = cwp.sample_linear_trajectories(np.array([[0.3, 0.0], [0.0, -1.0]]), 10, 30, 0.05)
    v = cwp.solve_lyapunov(data)
    assert v["certified"] is False


def test_bad_input_raises_cwp_error_with_one_line():
    with pytest.raises(cwp.Error, match="form must be 'difference' or 'derivative'"):
        cwp.solve_lyapunov(rotation_data(), form="sideways")
    with pytest.raises(cwp.Error, match="x has 3 rows but t has 2 samples"):
        cwp.Trajectory(np.array([0.0, 0.1]), np.zeros((3, 2)))
    with pytest.raises(cwp.Error, match="no such file"):
        cwp.read_csv("/nonexistent/log.csv")


def test_csv_round_trip(tmp_path):
    t = np.arange(5) * 0.1
    x = np.stack([np.exp(-t), 2 * np.exp(-t)], axis=1)
    u = -x[:, :1]
    data = cwp.Dataset([cwp.Trajectory(t, x, u, label="a"), cwp.Trajectory(t, 2 * x, 2 * u, label="b")])
    assert (data.n, data.m, data.num_samples) == (2, 1, 10)
    data.write_csv(tmp_path / "d.csv")
    back = cwp.read_csv(tmp_path / "d.csv")
    assert [tr.label for tr in back.trajectories] == ["a", "b"]
    assert np.allclose(back.trajectories[1].x, 2 * x, atol=1e-12)
    assert np.allclose(back.trajectories[0].u, u, atol=1e-12)


def integrator_log(seed=3):
    # xdot = u on [-1, 1], logged by u = -x + exploration: the decrease D(x, c(x))
    # of V = p x^2 is -2 p x^2 for c = -x, so the log and a good policy certify.
    rng = np.random.default_rng(seed)
    trajectories = []
    dt = 0.05
    for k, x0 in enumerate(np.linspace(-1, 1, 8)):
        if abs(x0) < 1e-9:
            continue
        x = [x0]
        us = []
        for _ in range(60):
            u = -x[-1] + 0.2 * rng.standard_normal()
            us.append(u)
            x.append(x[-1] + dt * u)
        us.append(-x[-1])
        t = dt * np.arange(len(x))
        trajectories.append(cwp.Trajectory(t, np.array(x)[:, None], np.array(us)[:, None],
                                           label=f"t{k}"))
    return cwp.Dataset(trajectories)


@pytest.fixture(scope="module")
def learned():
    return cwp.learn(integrator_log(), seed=1, iterations=1, policy_steps=40, bc_steps=200,
                     hidden=16)


def test_learned_policy_pushes_toward_zero_and_is_certified(learned):
    assert learned.certified
    assert learned.eta > 0
    p = learned.policy
    assert (p.state_dim, p.action_dim) == (1, 1)
    u = p.act(np.array([[-0.6], [0.6]]))
    assert u.shape == (2, 1) and u[0, 0] > 0.2 and u[1, 0] < -0.2
    x = np.linspace(-0.9, 0.9, 7)[:, None]
    x = x[np.abs(x[:, 0]) > 0.05]
    assert np.all(learned.d_function.evaluate(x, p.act(x)) < 0)
    assert len(learned.iterations) >= 1 and learned.stop_reason


def test_policy_save_load_and_torchscript_agree(learned, tmp_path):
    learned.policy.save(tmp_path / "policy")
    back = cwp.Policy.load(tmp_path / "policy")
    x = np.linspace(-1, 1, 11)[:, None]
    # policy.json stores L, the network L / u_max: equal to rounding
    assert np.allclose(back.act(x), learned.policy.act(x), atol=1e-12, rtol=0)
    torch = pytest.importorskip("torch")
    script = torch.jit.load(str(tmp_path / "policy" / "policy_torchscript.pt"))
    u = script(torch.tensor(x)).numpy()
    assert np.allclose(u, learned.policy.act(x), atol=1e-12, rtol=0)
    assert script(torch.tensor([0.5], dtype=torch.float32)).shape == (1,)


def test_flight_dataset_reader_known_contents():
    d = cwp.read_flight_dataset(CORPUS / "numeric_2x3.h5")
    assert d.seed == 7 and np.allclose(d.r_star, [1.5, 0, 1.5])
    assert [t.label for t in d.trajectories] == ["grid_0", "grid_1"] and d.num_frames == 6
    t1 = d.trajectories[1]
    assert np.allclose(t1.t, np.arange(3) / 30.0)
    assert np.allclose(t1.p_WB[:, 0], [2.0, 2.1, 2.2]) and t1.images.size == 0
    data = d.to_dataset()
    assert np.allclose(data.trajectories[1].x[2], [0.7, 0.2, -0.1])
    assert np.allclose(data.trajectories[1].u[0], [0.1, 0, 0])
    e = cwp.read_flight_dataset(CORPUS / "images_extra_1x2.h5")
    assert e.trajectories[0].images.shape == (2, 6, 8) and e.trajectories[0].images.dtype == np.uint8
    assert e.extra_columns == ["battery_pct", "rc_b"]
    assert e.trajectories[0].extra[1, 0] == 86.0 and math.isnan(e.trajectories[0].extra[1, 1])
    assert cwp.read_flight_dataset(CORPUS / "images_extra_1x2.h5", images=False).trajectories[0].images.size == 0


def test_kinematic_env_integrates_the_command_exactly():
    env = cwp.HoverEnv(vehicle="kinematic", dt=0.1, max_steps=3, action_weight=0.5, seed=4)
    obs, info = env.reset(start=env.r_star + np.array([0.2, -0.1, 0.05]))
    assert np.allclose(obs, [0.2, -0.1, 0.05])
    obs, reward, terminated, truncated, info = env.step(np.array([-1.0, 0.3, 0.0]))
    # the action is clipped to the PBVS bound 0.5 m/s per axis
    assert np.allclose(info["v_cmd"], [-0.5, 0.3, 0.0])
    assert np.allclose(obs, [0.15, -0.07, 0.05])
    assert reward == pytest.approx(-(0.15**2 + 0.07**2 + 0.05**2 + 0.5 * (0.25 + 0.09)))
    assert not terminated and not truncated
    env.step(np.zeros(3))
    *_, truncated, _ = env.step(np.zeros(3))
    assert truncated


def test_pbvs_hovers_the_quadrotor_and_seeds_repeat():
    env = cwp.HoverEnv(seed=11)
    obs0, _ = env.reset()
    again, _ = cwp.HoverEnv(seed=11).reset()
    assert np.array_equal(obs0, again) and np.linalg.norm(obs0) > 0.05
    obs = obs0
    for _ in range(env.max_steps):
        obs, reward, terminated, truncated, _ = env.step(env.pbvs(obs))
        assert reward <= 0 and not terminated
        if truncated:
            break
    assert np.linalg.norm(obs) < 0.02
    with pytest.raises(cwp.Error, match="vehicle must be one of 'quadrotor', 'kinematic'"):
        cwp.HoverEnv(vehicle="blimp")
