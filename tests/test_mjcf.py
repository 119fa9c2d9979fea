"""MJCF arms (robot.model = "mjcf"): kinematics and dynamics from MuJoCo itself, pinned to Pinocchio on
the same arm (the UR5 URDF compiled by MuJoCo) and to finite differences; the model–plant consistency
check; bad input.

Tolerances: x, J, D, G and the bias are the same rigid-body algorithms in two libraries, so 1e-9;
C(q, q̇) is built from central differences of D (step 1e-6), so C q̇ against MuJoCo's bias to 1e-7;
finite-difference checks of J and J̇ (step 1e-6) to 1e-6.
"""

import copy

import numpy as np
import pytest

from adaptarm.errors import ConfigError

mujoco = pytest.importorskip("mujoco")

from pathlib import Path  # noqa: E402

from adaptarm.experiments import build_scenario, parse_config, run_scenario  # noqa: E402
from adaptarm.experiments.config import resolve_paths  # noqa: E402
from adaptarm.robots.mjcf import MujocoArm  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

ARM3 = ROOT / "tests" / "data" / "arm3.xml"


def _ur5_both(task):
    pytest.importorskip("pinocchio")
    from adaptarm.robots.pinocchio_robot import PinocchioRobot
    from adaptarm.robots.urdf import strip_meshes

    ur5 = PinocchioRobot.from_example("ur5", task=task)
    spec = mujoco.MjSpec.from_string(strip_meshes(ur5.model_urdf))
    spec.compiler.fusestatic = False  # keep tool0 as a body
    model = spec.compile()
    model.opt.gravity[:] = ur5.gravity_vector
    return ur5, MujocoArm(model, "tool0", task=task, orientation_reference=ur5.R0)


@pytest.mark.parametrize("task", ["position", "pose"])
def test_mjcf_arm_equals_pinocchio(task, rng):
    ur5, arm = _ur5_both(task)
    for payload in (0.0, 2.0):
        a, b = ur5.with_payload(payload), arm.with_payload(payload)
        for _ in range(4):
            q, qd = rng.uniform(-2.0, 2.0, 6), rng.normal(size=6)
            np.testing.assert_allclose(b.forward_kinematics(q), a.forward_kinematics(q), atol=1e-9)
            np.testing.assert_allclose(b.jacobian(q), a.jacobian(q), atol=1e-9)
            np.testing.assert_allclose(b.mass_matrix(q), a.mass_matrix(q), atol=1e-9)
            np.testing.assert_allclose(b.gravity(q), a.gravity(q), atol=1e-9)
            np.testing.assert_allclose(b.bias(q, qd), a.coriolis_matrix(q, qd) @ qd + a.gravity(q), atol=1e-9)


def test_mjcf_arm_against_finite_differences(rng):
    arm = MujocoArm.from_file(ARM3, "tip", joints=["yaw", "shoulder", "elbow"], hold={"wrist": 0.3}, task="position")
    h = 1e-6
    for _ in range(4):
        q, qd = rng.uniform(-1.0, 1.0, 3), rng.normal(size=3)
        J = arm.jacobian(q)
        Jfd = np.column_stack([(arm.forward_kinematics(q + h * e) - arm.forward_kinematics(q - h * e)) / (2 * h)
                               for e in np.eye(3)])
        np.testing.assert_allclose(J, Jfd, atol=1e-6)
        Jd_fd = (arm.jacobian(q + h * qd) - arm.jacobian(q - h * qd)) / (2 * h)
        np.testing.assert_allclose(arm.jacobian_dot(q, qd), Jd_fd, atol=1e-6)
        C = arm.coriolis_matrix(q, qd)
        np.testing.assert_allclose(C @ qd, arm.bias(q, qd) - arm.gravity(q), atol=1e-7)
        Dd = (arm.mass_matrix(q + h * qd) - arm.mass_matrix(q - h * qd)) / (2 * h)
        S = Dd - 2 * C
        assert np.abs(S + S.T).max() < 1e-6  # Property 2: Ḋ − 2C skew-symmetric
        assert np.all(np.linalg.eigvalsh(arm.mass_matrix(q)) > 0)


def test_held_joint_and_payload_change_the_model():
    a = MujocoArm.from_file(ARM3, "tip", joints=["yaw", "shoulder", "elbow"], hold={"wrist": 0.0})
    b = MujocoArm.from_file(ARM3, "tip", joints=["yaw", "shoulder", "elbow"], hold={"wrist": 1.0})
    q = np.array([0.1, -0.5, 1.0])
    np.testing.assert_allclose(a.forward_kinematics(q), b.forward_kinematics(q), atol=1e-12)  # the tip is on the wrist axis
    heavy = a.with_payload(0.5)
    Jp = a.jacobian(q)
    g = np.array([0.0, 0.0, -9.81])
    np.testing.assert_allclose(heavy.gravity(q) - a.gravity(q), -0.5 * Jp.T @ g, atol=1e-9)  # a point mass at the tip
    np.testing.assert_allclose(heavy.mass_matrix(q) - a.mass_matrix(q), 0.5 * Jp.T @ Jp, atol=1e-9)


def _cfg(**robot):
    d = {"name": "arm3", "robot": {"model": "mjcf", "path": "arm3.xml", "frame": "tip",
                                    "joints": ["yaw", "shoulder", "elbow"], "hold": {"wrist": 0.3}, **robot},
         "initial": {"q": [0.2, -0.6, 1.2]},
         "reference": {"type": "circle", "center": "start", "radius": 0.04, "omega": 3.14159},
         "events": [{"t": 2.0, "payload": 0.5}],
         "controller": {"K": 100.0, "Lambda": 10.0, "Gamma": 1.0, "Q": 1.0, "N": 500.0,
                        "networks": {"D": {"nodes": 10}, "C": {"nodes": 10}, "G": {"nodes": 10}}},
         "solver": {"plant": "mujoco", "t_final": 6.0}}
    return d


def _run(d):
    return run_scenario(build_scenario(parse_config(resolve_paths(copy.deepcopy(d), ARM3.parent))))


def test_mjcf_arm_runs_in_mujoco_and_adapts():
    """The MJCF-only arm in MuJoCo, a 0.5 kg payload at 2 s: the adaptive error after it is below a
    third of adaptation off (measured 0.2 mm against 21.6 mm over 4–10 s of the 10 s run)."""
    on = _run(_cfg())
    d = _cfg()
    d["controller"]["adapt"] = False
    off = _run(d)
    late = on.t > 3.0
    rms = lambda r: float(np.sqrt(np.mean(np.sum(r.e[late] ** 2, axis=1))))
    assert on.ok and off.ok and on.info["consistency"]["gap_x"] < 1e-12
    assert rms(on) < rms(off) / 3, (rms(on), rms(off))
    assert np.all(on.payload[on.t > 2.0] == 0.5)


def test_model_plant_mismatch_is_refused():
    """A planar robot model on the spatial 3-joint MJCF is accepted by joint names and count alone;
    the consistency check refuses it in one line naming the configuration and the gap."""
    d = _cfg()
    d["robot"] = {"model": "planar", "lengths": [0.1, 0.4, 0.36], "masses": [2.0, 1.5, 1.3]}
    d["solver"].update(mjcf="arm3.xml", joints=["yaw", "shoulder", "elbow"], frame="tip")
    d["events"] = []
    with pytest.raises(ConfigError, match=r"solver.consistency_check: the robot model and the MuJoCo plant disagree:"
                                          r" at q = \[.*\] the task frame's displacement differs by [\d.e-]+ m") as exc:
        _run(d)
    assert "\n" not in str(exc.value)
    d["solver"]["consistency_check"] = "off"
    d["solver"]["t_final"] = 0.2
    assert _run(d).status in ("success", "diverged")  # runs when asked to, as the user's own risk


def test_mjcf_bad_input():
    for robot, match in (({"joints": ["yaw", "nosuch"]}, "robot.joints: the MuJoCo model has no joint 'nosuch'"),
                         ({"frame": "nosuch"}, "robot.frame: the MJCF has no site or body 'nosuch'"),
                         ({"hold": {"yaw": 0.0}}, "robot.hold.yaw: is one of the arm's joints"),
                         ({"path": "missing.xml"}, "robot.path")):
        with pytest.raises(ConfigError, match=match):
            _run(_cfg(**robot))


def test_robot_command_on_an_mjcf(capsys):
    from adaptarm.cli import main

    assert main(["robot", str(ARM3), "--frame", "tip"]) == 0
    out = capsys.readouterr().out
    assert "4 moving joints" in out and "wrist" in out and "tip" in out


def test_a_control_period_the_mjcf_timestep_cannot_step_is_refused_before_the_run(tmp_path, capsys):
    """arm3.xml steps at 1 ms: a 2.5 ms control period is a config error known before the first step — exit 2,
    one line, no result written (it used to end as "run stopped early: failed: ConfigError…", exit 1)."""
    from adaptarm.cli import main

    d = _cfg()
    d["robot"]["path"] = str(ARM3)
    d["solver"].update(control_dt=0.0025, t_final=0.1)
    d["events"] = []
    cfg = tmp_path / "arm3.toml"
    cfg.write_text("\n".join(_toml_lines(d)))
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o"), "--quiet", "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["adaptarm: error: solver.control_dt: 0.0025 s must be a multiple of the MuJoCo timestep 0.001 s"], err
    assert not (tmp_path / "o" / "result.npz").exists()


def _toml_lines(d, prefix=""):
    """A small TOML writer for the test's nested dict (tables, arrays, scalars)."""
    import json

    scalars = {k: v for k, v in d.items() if not isinstance(v, dict) and not (isinstance(v, list) and v
                                                                             and isinstance(v[0], dict))}
    out = [f"[{prefix}]"] if prefix else []
    for k, v in scalars.items():
        out.append(f"{k} = {json.dumps(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            out += _toml_lines(v, f"{prefix}.{k}" if prefix else k)
    return out


def test_a_plant_whose_base_is_moved_passes_the_consistency_check(tmp_path):
    """The same arm with its base 0.3 m away in the plant's world: the check compares displacements of the task
    frame and J, so a constant offset is no gap (comparing absolute positions would refuse it); a changed link is
    still a gap."""
    from adaptarm.sim.kinds import compare_model
    from adaptarm.sim.mujoco_plant import MujocoPlant

    arm = MujocoArm.from_file(ARM3, "tip", joints=["yaw", "shoulder", "elbow"], hold={"wrist": 0.0})
    text = ARM3.read_text()
    moved = text.replace('<body name="base" pos="0 0 0.1">', '<body name="base" pos="0.3 -0.2 0.1">')
    plant = MujocoPlant(moved, joints=["yaw", "shoulder", "elbow"])
    q0 = np.array([0.2, -0.6, 1.2])
    found = compare_model(arm, plant, q0, frame="tip")
    assert found["gap_x"] < 1e-9, found
    longer = MujocoPlant(text.replace('<body name="hand" pos="0.3 0 0">', '<body name="hand" pos="0.35 0 0">'),
                         joints=["yaw", "shoulder", "elbow"])
    with pytest.raises(ConfigError, match="solver.consistency_check: the robot model and the MuJoCo plant disagree"):
        compare_model(arm, longer, q0, frame="tip")


def test_pose_task_jdot_of_an_mjcf_arm_is_the_derivative_of_its_jacobian(rng):
    """The orientation rows of J̇ (central differences inside the model) against a central difference of J along q̇:
    the position-task test above does not see them."""
    arm = MujocoArm.from_file(ARM3, "tip", joints=["yaw", "shoulder", "elbow"], hold={"wrist": 0.3}, task="pose")
    h = 1e-6
    for _ in range(3):
        q, qd = rng.uniform(-1.0, 1.0, 3), rng.normal(size=3)
        fd = (arm.jacobian(q + h * qd) - arm.jacobian(q - h * qd)) / (2 * h)
        np.testing.assert_allclose(arm.jacobian_dot(q, qd), fd, atol=1e-6)


def test_a_free_body_before_the_arm_changes_none_of_its_dynamics():
    """A loose box with a free joint declared before the arm (7 qpos, 6 dofs): the arm's D(q), C q̇ + G and J are
    the arm's alone — indexed by its dof addresses, not its qpos addresses."""
    text = ARM3.read_text()
    box = '<body name="box" pos="1 1 0.5"><freejoint/><inertial pos="0 0 0" mass="3" diaginertia="0.1 0.2 0.3"/></body>\n    '
    scene = text.replace('<body name="base"', box + '<body name="base"', 1)
    kw = dict(joints=["yaw", "shoulder", "elbow"], hold={"wrist": 0.3})
    import mujoco

    a = MujocoArm.from_file(ARM3, "tip", **kw)
    b = MujocoArm(mujoco.MjModel.from_xml_string(scene), "tip", **kw)
    q, qd = np.array([0.2, -0.6, 1.2]), np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(b.mass_matrix(q), a.mass_matrix(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.bias(q, qd), a.bias(q, qd), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(b.jacobian(q), a.jacobian(q), rtol=1e-12, atol=1e-12)
