"""cwp: Control with Patterns (D-learning) from Python.

The C++ library's Lyapunov program, offline D-learning with its policy and
D-function, the trajectory CSV and HDF5 flight-dataset readers, and the
multicopter simulator as a Gymnasium-style environment (reset/step on numpy
arrays). Arrays are float64 numpy arrays (images uint8); errors raise cwp.Error
(a ValueError) with the same one-line message as the command line.

    import cwp
    data = cwp.read_csv("log.csv")
    v = cwp.solve_lyapunov(data)          # v["certified"], v["eta"], v["P"]
    r = cwp.learn(data, seed=1)           # r.policy.act(x), r.d_function.evaluate(x, u)
    env = cwp.HoverEnv(seed=0)            # obs, info = env.reset(); env.step(action)

A saved policy directory also holds policy_torchscript.pt, which PyTorch loads
without cwp: torch.jit.load(path)(x) -> u.
"""
from ._cwp import (  # noqa: F401
    DFunction,
    Dataset,
    Error,
    FlightDataset,
    FlightTrajectory,
    HoverEnv,
    LearnResult,
    Policy,
    Trajectory,
    __version__,
    learn,
    read_csv,
    read_flight_dataset,
    sample_linear_trajectories,
    solve_lyapunov,
)
