"""URDF robots through Pinocchio and MuJoCo as the plant: cross-checks against independent models.

Finite differences are central with h = 1e-6 (error ~1e-9 on quantities of order 1–100), so the
structural checks use 1e-6 relative tolerances; model-to-model comparisons are to round-off.
"""

import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from adaptarm.errors import MissingExtraError  # noqa: E402
from adaptarm.experiments import build_scenario, ge1997_config, parse_config, run_scenario  # noqa: E402
from adaptarm.results import tracking_metrics  # noqa: E402
from adaptarm.robots import Ge1997TwoLink, PlanarArm  # noqa: E402
from adaptarm.robots.pinocchio_robot import PinocchioRobot  # noqa: E402
from adaptarm.robots.urdf import planar_urdf  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
H = 1e-6
UR5_Q = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
PANDA_LOCK = {"panda_joint7": 0.0, "panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}


@pytest.fixture(scope="module")
def ur5():
    return PinocchioRobot.from_example("ur5", task="pose")


@pytest.fixture(scope="module")
def panda():
    return PinocchioRobot.from_example("panda", task="pose", lock=PANDA_LOCK)


def test_planar_urdf_through_pinocchio_equals_the_analytic_model(rng):
    arm = PlanarArm((0.5, 0.4, 0.3), (2.0, 1.5, 1.0), (0.2, 0.25, 0.1), (0.05, 0.03, 0.01), payload=0.4, g=9.81)
    pr = PinocchioRobot(planar_urdf(arm), "tip", task="planar", payload=0.4, gravity=(0.0, -9.81, 0.0))
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3)
        for f in ("mass_matrix", "gravity", "forward_kinematics", "jacobian"):
            np.testing.assert_allclose(getattr(pr, f)(q), getattr(arm, f)(q), atol=1e-12)
        np.testing.assert_allclose(pr.coriolis_matrix(q, qd), arm.coriolis_matrix(q, qd), atol=1e-12)
        np.testing.assert_allclose(pr.jacobian_dot(q, qd), arm.jacobian_dot(q, qd), atol=1e-7)
        assert pr.potential_energy(q) - arm.potential_energy(q) == pytest.approx(
            pr.potential_energy(np.zeros(3)) - arm.potential_energy(np.zeros(3)), abs=1e-12)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_structural_properties_of_ur5_and_panda(name, ur5, panda, rng):
    robot = ur5 if name == "ur5" else panda
    n = robot.n_joints
    assert n == 6 and robot.task_dim == 6
    for _ in range(4):
        q = (UR5_Q if name == "ur5" else np.zeros(n)) + 0.3 * rng.normal(size=n)
        qd = rng.normal(size=n)
        D = robot.mass_matrix(q)
        np.testing.assert_allclose(D, D.T, atol=1e-14)
        assert np.linalg.eigvalsh(D).min() > 0
        Dd = (robot.mass_matrix(q + H * qd) - robot.mass_matrix(q - H * qd)) / (2 * H)
        N = Dd - 2 * robot.coriolis_matrix(q, qd)
        np.testing.assert_allclose(N, -N.T, atol=1e-6 * max(1.0, np.abs(Dd).max()))
        # the pose-task Jacobian is the derivative of the task coordinates (rotation vector included)
        Jfd = np.column_stack([(robot.forward_kinematics(q + H * e) - robot.forward_kinematics(q - H * e)) / (2 * H)
                               for e in np.eye(n)])
        np.testing.assert_allclose(robot.jacobian(q), Jfd, atol=1e-7)
        grad = [(robot.potential_energy(q + H * e) - robot.potential_energy(q - H * e)) / (2 * H) for e in np.eye(n)]
        np.testing.assert_allclose(robot.gravity(q), grad, atol=1e-6)


def test_payload_is_a_point_mass_at_the_frame(ur5, rng):
    loaded = ur5.with_payload(2.0)
    q = UR5_Q + 0.2 * rng.normal(size=6)
    Jp = ur5.jacobian(q)[:3]
    np.testing.assert_allclose(loaded.mass_matrix(q) - ur5.mass_matrix(q), 2.0 * Jp.T @ Jp, atol=1e-10)
    np.testing.assert_allclose(loaded.gravity(q) - ur5.gravity(q), -2.0 * Jp.T @ np.array([0, 0, -9.81]), atol=1e-10)


def test_redundant_arm_runs_with_a_null_space_term_or_locked_square():
    cfg = {"name": "panda7", "robot": {"model": "urdf", "name": "panda", "task": "pose",
                                         "lock": {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}},
           "initial": {"q": [0.0] * 7}, "reference": {"type": "setpoint", "target": [0.3, 0.0, 0.5, 0, 0, 0]},
           "controller": {"networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}}}
    scn = build_scenario(parse_config(cfg))
    assert (scn.plant.n_joints, scn.plant.task_dim) == (7, 6) and scn.controller.null_space is not None
    cfg["robot"]["lock"]["panda_joint7"] = 0.0
    cfg["initial"]["q"] = [0.0, -0.5, 0.0, -2.0, 0.0, 1.5]
    scn = build_scenario(parse_config(cfg))
    assert scn.plant.n_joints == 6 and scn.controller.null_space is None  # square: N = 0


def test_missing_extra_is_named(monkeypatch, tmp_path):
    from adaptarm.cli import main

    monkeypatch.setitem(sys.modules, "pinocchio", None)  # as if the extra were not installed
    p = tmp_path / "u.toml"
    p.write_text((ROOT / "configs" / "ur5_circle.toml").read_text())
    assert main(["simulate", str(p), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    with pytest.raises(MissingExtraError, match="robots"):
        PinocchioRobot.from_example("ur5")


# ------------------------------------------------------------------ MuJoCo

mujoco = pytest.importorskip("mujoco")
from adaptarm.sim.mujoco_plant import MujocoPlant, ge1997_mjcf  # noqa: E402


def test_mujoco_matches_pinocchio_for_ur5(ur5, rng):
    f = ur5.model.frames[ur5.fid]
    mj = MujocoPlant.from_urdf(ur5.urdf, "wrist_3_link", f.placement.translation)
    for payload in (0.0, 2.0):
        mj.set_payload(payload)
        robot = ur5.with_payload(payload)
        for _ in range(4):
            q, qd = UR5_Q + 0.5 * rng.normal(size=6), rng.normal(size=6)
            np.testing.assert_allclose(mj.mass_matrix(q), robot.mass_matrix(q), atol=1e-10)
            np.testing.assert_allclose(mj.bias(q, qd), robot.coriolis_matrix(q, qd) @ qd + robot.gravity(q), atol=1e-9)


def test_mjcf_of_the_papers_arm_matches_eq_6_1(rng):
    xml, extra = ge1997_mjcf()
    mj = MujocoPlant(xml, extra_weight=extra)
    for payload in (0.0, 0.5):
        mj.set_payload(payload)
        arm = Ge1997TwoLink(payload=payload)
        for _ in range(5):
            q, qd = rng.uniform(-np.pi, np.pi, 2), rng.normal(size=2)
            np.testing.assert_allclose(mj.mass_matrix(q), arm.mass_matrix(q), atol=1e-10)
            np.testing.assert_allclose(mj.bias(q, qd), arm.coriolis_matrix(q, qd) @ qd + arm.gravity(q), atol=1e-10)


def test_papers_study_same_metrics_with_mujoco():
    """Case 2 with the project's RK4 plant (continuous adaptation) and with MuJoCo (controller sampled
    at 1 ms, forward-Euler adaptation): the tracking metrics agree within 2 %."""
    internal = tracking_metrics(run_scenario(build_scenario(ge1997_config(2))))
    with open(ROOT / "configs" / "ge1997_mujoco.toml", "rb") as fh:
        res = run_scenario(build_scenario(parse_config(tomllib.load(fh))))
    assert res.ok and res.info["plant"] == "MujocoPlant" and res.info["mode"] == "sampled"
    mj = tracking_metrics(res)
    for k in ("rms_error", "rms_error_0_4", "rms_error_4_10", "final_error"):
        assert mj[k] == pytest.approx(internal[k], rel=0.02), k


@pytest.mark.parametrize("adaptive,baseline", [("ur5_circle", "ur5_circle_pd"), ("planar3_circle", "planar3_circle_pd")])
def test_adaptation_pays_on_the_robot_scenarios(adaptive, baseline):
    """In each shipped robot scenario the adaptive rms error after the payload (4–10 s) is at most a
    third of the same controller's with adaptation off."""
    out = {}
    for name in (adaptive, baseline):
        with open(ROOT / "configs" / f"{name}.toml", "rb") as fh:
            res = run_scenario(build_scenario(parse_config(tomllib.load(fh))))
        assert res.ok, res.message
        out[name] = tracking_metrics(res)["rms_error_4_10"]
    assert out[adaptive] <= out[baseline] / 3, out


def test_threads_get_their_own_pinocchio_data_and_agree_with_one_thread(ur5):
    """Model and data apart: each thread makes its own Data (and kinematics cache), so threads
    working on one arm at different configurations never see each other's results."""
    import threading

    rng = np.random.default_rng(7)
    qs = rng.uniform(-2.0, 2.0, (8, ur5.n_joints))
    expected = [(ur5.forward_kinematics(q), ur5.jacobian(q), ur5.mass_matrix(q)) for q in qs]
    got, datas, errors = {}, set(), []
    barrier = threading.Barrier(4)

    def work(k):
        try:
            barrier.wait()
            datas.add(id(ur5.data))
            for _ in range(50):
                for i in range(k, len(qs), 4):
                    got[i] = (ur5.forward_kinematics(qs[i]), ur5.jacobian(qs[i]), ur5.mass_matrix(qs[i]))
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(datas) == 4 and id(ur5.data) not in datas
    for i, (x, J, D) in enumerate(expected):
        np.testing.assert_array_equal(got[i][0], x)
        np.testing.assert_array_equal(got[i][1], J)
        np.testing.assert_array_equal(got[i][2], D)


def test_a_link_and_the_joint_above_it_may_share_the_frame_name(tmp_path):
    """A valid URDF whose tip link and the fixed joint to it are both called "tip" (two Pinocchio frames of one
    name): the link is the frame meant, with no traceback; its position is the joint's origin."""
    from adaptarm.robots.pinocchio_robot import PinocchioRobot

    inertial = '<inertial><origin xyz="0.2 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    rev = ('<joint name="{0}" type="revolute"><parent link="{1}"/><child link="{2}"/><origin xyz="{3} 0 0"/>'
           '<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>')
    urdf = tmp_path / "tip.urdf"
    urdf.write_text("<robot name='r'>" + "".join(f'<link name="{n}">{inertial}</link>' for n in ("base", "a", "b", "tip"))
                    + rev.format("j1", "base", "a", 0.0) + rev.format("j2", "a", "b", 0.4)
                    + '<joint name="tip" type="fixed"><parent link="b"/><child link="tip"/><origin xyz="0.3 0 0"/></joint>'
                    + "</robot>")
    arm = PinocchioRobot.from_urdf_file(urdf, "tip", task="position")
    np.testing.assert_allclose(arm.forward_kinematics(np.zeros(2)), [0.7, 0.0, 0.0], atol=1e-12)
    pytest.importorskip("mujoco")
    from adaptarm.sim.mujoco_plant import frame_body

    link, offset = frame_body(arm)  # the MuJoCo plant's body for the frame: the link j2 moves, 0.3 m out
    assert link == "b"
    np.testing.assert_allclose(offset, [0.3, 0.0, 0.0], atol=1e-12)
