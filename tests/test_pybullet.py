"""PyBullet as the plant: its own dynamics against Pinocchio's on the UR5, a closed-loop run against the MuJoCo
plant on the same scenario, and the inputs it refuses."""

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_plant_dynamics_are_the_models

from adaptarm.errors import ConfigError, MissingExtraError

pytest.importorskip("pybullet")
pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from adaptarm.experiments import build_scenario, ge1997_config, load_config, replace_fields, run_scenario  # noqa: E402
from adaptarm.robots.pinocchio_robot import PinocchioRobot  # noqa: E402
from adaptarm.sim.mujoco_plant import frame_body, urdf_joints  # noqa: E402
from adaptarm.sim.pybullet_plant import PyBulletPlant  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _plant(arm, **kw):
    link, offset = frame_body(arm)
    return PyBulletPlant(arm.model_urdf, joints=urdf_joints(arm), frame_link=link, offset=offset,
                         gravity=tuple(arm.gravity_vector), **kw)


@pytest.fixture(scope="module")
def ur5():
    return PinocchioRobot.from_example("ur5", task="position")


def test_pybullets_dynamics_are_pinocchios_on_the_ur5(ur5):
    """calculateMassMatrix and calculateInverseDynamics (q̈ = 0) against Pinocchio's D(q) and C(q, q̇)q̇ + G(q) at
    seeded states: the same URDF, so equal to rounding (measured ≤ 3e-10 relative; tested 1e-8); the task frame's
    position and Jacobian rows (PyBullet works in single-precision-sensitive frames: measured 3e-8 m; tested 1e-6);
    a 2 kg payload at the frame gives Pinocchio's payload model (1e-9). The velocity motors are off and the
    default damping removed: a released arm falls as Pinocchio's forward dynamics says over one 1 ms step."""
    pb = _plant(ur5)
    loaded = _plant(ur5, payload=2.0)
    try:
        assert_plant_dynamics_are_the_models(pb, loaded, ur5, ur5.with_payload(2.0), frame_atol=1e-6,
                                             loaded_atol=lambda ref: 1e-9)
        q0 = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
        pb.reset(q0, np.zeros(6))
        pb.advance(np.zeros(6), 1e-3)
        q1, qd1 = pb.state()
        qdd = ur5.forward_dynamics(q0, np.zeros(6), np.zeros(6))
        # semi-implicit Euler: q̇₁ = h q̈(q₀), q₁ = q₀ + h q̇₁ (a velocity motor or damping would change q̇₁ by far more)
        np.testing.assert_allclose(qd1, 1e-3 * qdd, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(q1, q0 + 1e-6 * qdd, rtol=0, atol=1e-9)
    finally:
        pb.close()
        loaded.close()


def test_the_ur5_circle_in_pybullet_matches_the_mujoco_plant():
    """configs/ur5_circle.toml over 2 s with the 2 kg payload at 1 s, on the MuJoCo plant and on PyBullet: the same
    URDF at 1 ms steps (MuJoCo's RK4, PyBullet's semi-implicit Euler), so the two closed loops agree closely (measured: joints 3.2e-4 rad,
    tool 0.15 mm, tracking rms 10.81 against 10.75 mm); tested: tool within 1 mm, rms within 5 %."""
    pytest.importorskip("mujoco")
    cfg = load_config(ROOT / "configs" / "ur5_circle.toml")
    runs = {}
    for plant in ("mujoco", "pybullet"):
        c = replace_fields(cfg, {"solver.plant": plant, "solver.t_final": 2.0, "events": [{"t": 1.0, "payload": 2.0}]})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            runs[plant] = run_scenario(build_scenario(c))
    a, b = runs["mujoco"], runs["pybullet"]
    assert a.ok and b.ok and b.info["plant"] == "PyBulletPlant"
    assert b.info["consistency"]["gap_x"] < 1e-6  # the pre-run check ran against PyBullet's own kinematics
    assert np.abs(a.x[:, :3] - b.x[:, :3]).max() < 1e-3
    rms = [float(np.sqrt(np.mean(r.error_norm ** 2))) for r in (a, b)]
    assert abs(rms[0] - rms[1]) < 0.05 * rms[0], rms
    assert b.events and b.events[0]["mass"] == 2.0


def test_the_shipped_pybullet_config_runs_from_the_cli(tmp_path):
    """configs/ur5_circle_pybullet.toml through `adaptarm simulate` (0.5 s): exit 0, the summary line, and no
    PyBullet banner on standard output."""
    text = (ROOT / "configs" / "ur5_circle_pybullet.toml").read_text().replace("t_final = 10.0", "t_final = 0.5")
    (tmp_path / "c.toml").write_text(text)
    r = subprocess.run([sys.executable, "-m", "adaptarm", "simulate", str(tmp_path / "c.toml"), "--out",
                        str(tmp_path / "o"), "--quiet", "--no-figures"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "ur5_circle_pybullet: rms error" in r.stdout and "build time" not in r.stdout


def test_what_the_pybullet_plant_refuses(ur5, monkeypatch):
    """One line each: the paper's lumped arm (no URDF), sub-steps on another plant, a control period that is not a
    whole number of physics steps (before the run), a joint the model does not have, a bad sub-step count; and the
    extra named when PyBullet is not installed."""
    base = load_config(ROOT / "configs" / "ur5_circle_pybullet.toml")
    with pytest.raises(ConfigError, match=r"solver.plant: the PyBullet plant takes a URDF arm .*not Ge1997TwoLink"):
        run_scenario(build_scenario(replace_fields(ge1997_config(2), {"solver.plant": "pybullet", "solver.t_final": 0.01})))
    with pytest.raises(ConfigError, match=r"solver.substeps: applies to the PyBullet plant only"):
        replace_fields(base, {"solver.plant": "mujoco", "solver.substeps": 2})
    with pytest.raises(ConfigError, match=r"solver.control_dt: 0.0015 s must be a multiple of the PyBullet physics step \(solver.physics_dt\) 0.001 s"):
        run_scenario(build_scenario(replace_fields(base, {"solver.control_dt": 0.0015, "controller.K": 10.0})))
    link, offset = frame_body(ur5)
    with pytest.raises(ConfigError, match="PyBullet's model has no joint 'elbow'"):
        PyBulletPlant(ur5.model_urdf, joints=["elbow"] * 6, frame_link=link, offset=offset)
    with pytest.raises(ConfigError, match="solver.substeps: must be an integer from 1 to 100"):
        PyBulletPlant(ur5.model_urdf, joints=urdf_joints(ur5), frame_link=link, offset=offset, substeps=0)
    with pytest.raises(ConfigError, match="robot.frame: the URDF has no link 'nowhere'"):
        PyBulletPlant(ur5.model_urdf, joints=urdf_joints(ur5), frame_link="nowhere", offset=offset)
    import adaptarm.sim.pybullet_plant as pbp

    monkeypatch.setitem(sys.modules, "pybullet", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'adaptarm\[pybullet\]'"):
        pbp._pb()
