"""Joint-position limits (``controller.joint_limits``): the null-space barrier of a redundant arm, the
checks before the run, and the metrics that count what a run did.

The arm is a planar 3-link arm on a 2-D position task (one redundant joint) with limits from its config,
whose posture task pulls joint 2 onto its upper limit: the paper's null-space term alone takes it past
the limit, the barrier keeps it inside the kept range (limit less the margin), both counted by
``joint_limit_violations`` and ``joint_margin_min``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from adaptarm.cli import main
from adaptarm.controllers import NullSpace

ARM = """
name = "planar3_limits"
[robot]
model = "planar"
lengths = [0.5, 0.4, 0.3]
masses = [3.0, 2.0, 1.0]
task = "{task}"
limits = {limits}
[initial]
q = [0.4, 1.0, -0.5]
[reference]
type = "circle"
center = "start"
radius = 0.1
omega = 3.141592653589793
[controller]
K = 20.0
Lambda = 5.0
Gamma = 0.05
Q = 0.1
N = 5.0
[controller.null_space]
posture = [0.4, 1.3, -0.5]
stiffness = 20.0
damping = 4.0
[controller.networks.D]
nodes = 20
[controller.networks.C]
nodes = 20
[controller.networks.G]
nodes = 20
[solver]
dt = 0.001
t_final = 2.0
backend = "numpy"
"""
LIMITS = "[[-3.0, 3.0], [0.3, 1.3], [-2.0, 0.5]]"


def _config(tmp_path, task="position", limits=LIMITS):
    p = tmp_path / f"arm_{task}.toml"
    p.write_text(ARM.format(task=task, limits=limits))
    return str(p)


def _metrics(out):
    return json.loads((out / "metrics.json").read_text())["cases"]["planar3_limits"]


def test_the_null_space_barrier_keeps_a_joint_the_posture_pulls_past_its_limit(tmp_path, capsys):
    cfg = _config(tmp_path)
    assert main(["simulate", cfg, "--out", str(tmp_path / "free"), "--quiet", "--no-figures"]) == 0
    assert main(["simulate", cfg, "--out", str(tmp_path / "kept"), "--quiet", "--set",
                 "controller.joint_limits={margin = 0.1, gain = 0.5}"]) == 0
    free, kept = _metrics(tmp_path / "free"), _metrics(tmp_path / "kept")
    assert free["joint_limit_violations"] > 100 and free["joint_margin_min"] < -0.05, free
    assert kept["joint_limit_violations"] == 0, kept
    assert kept["joint_margin_min"] > 0.09 and kept["joint_margin_joint"] == 1, kept  # the kept range, to 10 mrad
    assert (tmp_path / "kept" / "joints.png").stat().st_size > 1000
    err = capsys.readouterr().err
    assert "controller.joint_limits: the reference takes joint 2" in err  # the walk's solution leaves the range


def test_barrier_gradient_is_the_derivative_of_its_potential():
    ns = NullSpace(3, [0.0, 0.8, 0.0], stiffness=0.0, damping=0.0, limits=([-1.0, 0.4, -np.inf], [1.0, 1.2, np.inf]),
                   limit_gain=2.0)
    a, b = np.array([-1.0, 0.4]), np.array([1.0, 1.2])

    def phi(q):
        return -np.sum(np.log((q[:2] - a) * (b - q[:2]) / ((b - a) / 2) ** 2))

    q = np.array([0.3, 1.1, 5.0])
    fd = np.array([(phi(q + h) - phi(q - h)) / 2e-7 for h in np.eye(3) * 1e-7])
    np.testing.assert_allclose(ns.limit_gradient(q), fd, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ns.posture_torque(q, np.zeros(3)), -2.0 * fd, rtol=1e-6, atol=1e-9)
    assert ns.limit_gradient(np.array([0.0, 0.8, 0.0]))[:2] == pytest.approx([0.0, 0.0], abs=1e-12)  # zero mid-range


@pytest.mark.parametrize("task,sets,field,words", [
    ("position", ["controller.joint_limits={margin = 0.6}"], "controller.joint_limits.margin",
     "0.6 on each side is wider than joint 2's range [0.3, 1.3] allows"),
    ("position", ["controller.joint_limits={margin = 0.35}"], "initial.q",
     "joint 2 = 1 starts outside its kept range [0.65, 0.95]"),
    ("pose", ["controller.joint_limits={gain = 1.0}"], "controller.joint_limits.gain",
     "a square arm has no self-motion"),
    ("position", ["controller.joint_limits={gain = 1.0}", "controller.null_space.projector=none"],
     "controller.joint_limits.gain", "null_space.projector"),
    ("position", ["robot.limits=[[0, 1], [0, 1]]"], "robot.limits", "one [lower, upper] per joint (3)"),
])
def test_bad_joint_limit_settings_are_one_line_with_exit_2(tmp_path, capsys, task, sets, field, words):
    args = ["simulate", _config(tmp_path, task), "--out", str(tmp_path / "o"), "--quiet", "--no-figures"]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"adaptarm: error: {field}: ") and words in err[0], err


def test_a_square_arm_whose_path_leaves_the_kept_range_is_refused(tmp_path, capsys):
    """A square arm's joints follow its task: the walk along the circle takes joint 1 past a 0.35–0.45 range."""
    cfg = _config(tmp_path, "pose", "[[0.35, 0.45], [0.3, 1.3], [-2.0, 0.5]]")
    assert main(["simulate", cfg, "--out", str(tmp_path / "o"), "--quiet", "--no-figures", "--set",
                 "controller.joint_limits={margin = 0.0}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("adaptarm: error: controller.joint_limits: the reference takes joint 1"), err


def test_a_robot_without_limits_has_none_to_keep(capsys, tmp_path):
    assert main(["simulate", "configs/ge1997_case1.toml", "--out", str(tmp_path / "o"), "--quiet", "--set",
                 "controller.joint_limits={margin = 0.1}"]) == 2
    assert capsys.readouterr().err.strip() == ("adaptarm: error: controller.joint_limits: this robot model has no joint"
                                               " position limits to keep")
