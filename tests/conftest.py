import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless GL for the renderer's tests, before anything imports mujoco

import numpy as np
import pytest

from adaptarm.experiments import build_scenario, ge1997_config, parse_config, run_scenario


@pytest.fixture(scope="session")
def paper_runs():
    """Both cases of the paper's study, full 10 s horizon at dt = 1 ms (run once per session)."""
    out = {}
    for name, case in (("nonadaptive", 1), ("adaptive", 2)):
        out[name] = run_scenario(build_scenario(ge1997_config(case)))
    return out


@pytest.fixture(scope="session")
def planar3_pose_run():
    """A 50 ms run of a planar 3-link arm with a pose task (x, y, φ), holding its start."""
    d = {"name": "p3", "robot": {"model": "planar", "lengths": [0.5, 0.4, 0.3], "masses": [2.0, 1.5, 1.0],
                                 "task": "pose"},
         "initial": {"q": [0.3, 0.9, -0.6]}, "reference": {"type": "setpoint", "target": "start"},
         "controller": {"networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}},
         "solver": {"t_final": 0.05}}
    return run_scenario(build_scenario(parse_config(d)))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
