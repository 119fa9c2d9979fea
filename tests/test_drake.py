"""Drake: its MultibodyPlant as the plant (dynamics against Pinocchio's on the UR5, closed loops against the other
plants on the same scenario), the controller as a Drake system in a Diagram against the project's own sampled
loop, and the inputs both refuse."""

import importlib.util
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_plant_dynamics_are_the_models

from adaptarm.errors import ConfigError, MissingExtraError

pytest.importorskip("pydrake")
pytest.importorskip("pinocchio")
pytest.importorskip("example_robot_data")

from adaptarm.experiments import build_scenario, ge1997_config, load_config, replace_fields, run_scenario  # noqa: E402
from adaptarm.robots.pinocchio_robot import PinocchioRobot  # noqa: E402
from adaptarm.sim.drake_plant import DrakePlant  # noqa: E402
from adaptarm.sim.mujoco_plant import frame_body, urdf_joints  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
UR5 = ROOT / "configs" / "ur5_circle.toml"


def _plant(arm, **kw):
    link, offset = frame_body(arm)
    return DrakePlant(arm.model_urdf, joints=urdf_joints(arm), frame_link=link, offset=offset,
                      gravity=tuple(arm.gravity_vector), **kw)


def _run(cfg, fields):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_scenario(build_scenario(replace_fields(cfg, fields)))


@pytest.fixture(scope="module")
def ur5():
    return PinocchioRobot.from_example("ur5", task="position")


def test_drakes_dynamics_are_pinocchios_on_the_ur5(ur5):
    """CalcMassMatrix and CalcBiasTerm − CalcGravityGeneralizedForces against Pinocchio's D(q) and C(q, q̇)q̇ + G(q)
    at seeded states: the same URDF text, so equal but for its printed digits (measured ≤ 1.5e-10 relative; tested
    1e-8); the task frame's position and Jacobian rows (measured 1e-15; tested 1e-9); a 2 kg payload set as the
    payload body's parameters gives Pinocchio's payload model (1e-8 relative). One 1 ms step of the discrete plant
    from rest is the semi-implicit Euler step of Pinocchio's forward dynamics (measured 4e-13 in q̇; tested 1e-9)."""
    pl, loaded = _plant(ur5), _plant(ur5, payload=2.0)
    assert_plant_dynamics_are_the_models(pl, loaded, ur5, ur5.with_payload(2.0), frame_atol=1e-9,
                                         loaded_atol=lambda ref: 1e-8 * np.abs(ref).max())
    q0 = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
    pl.reset(q0, np.zeros(6))
    pl.advance(np.zeros(6), 1e-3)
    q1, qd1 = pl.state()
    qdd = ur5.forward_dynamics(q0, np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(qd1, 1e-3 * qdd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q1, q0 + 1e-6 * qdd, rtol=0, atol=1e-12)


def test_the_drake_plant_in_closed_loop_matches_pybullet_and_rk4():
    """configs/ur5_circle.toml over 1 s with the 2 kg payload at 0.5 s. Drake's discrete plant and PyBullet both take
    semi-implicit Euler steps of the same URDF's dynamics, so their closed loops are one (measured 5e-16 m in the
    tool, 2e-15 rad; tested 1e-10). Drake's continuous plant (error-controlled RK3, accuracy 1e-8) against the
    project's own plant under RK4 sub-steps of 1 ms: both near the exact flow (measured 1e-10 m; tested 1e-7); the
    discrete and continuous closed loops differ by the Euler step's error (measured 0.3 mm, tested below 2 mm, and
    rms within 2 %)."""
    pytest.importorskip("pybullet")
    cfg = load_config(UR5)
    base = {"solver.t_final": 1.0, "events": [{"t": 0.5, "payload": 2.0}], "solver.backend": "numpy"}
    dk = _run(cfg, {**base, "solver.plant": "drake"})
    pb = _run(cfg, {**base, "solver.plant": "pybullet"})
    dc = _run(cfg, {**base, "solver.plant": "drake", "solver.drake_time": "continuous"})
    own = _run(cfg, {**base, "solver.mode": "sampled", "solver.physics_dt": 1e-3})
    assert all(r.ok for r in (dk, pb, dc, own)) and dk.info["plant"] == "DrakePlant"
    assert dk.info["consistency"]["gap_x"] < 1e-9 and dk.events[0]["mass"] == 2.0
    assert np.abs(dk.x[:, :3] - pb.x[:, :3]).max() < 1e-10 and np.abs(dk.q - pb.q).max() < 1e-10
    assert np.abs(dc.x[:, :3] - own.x[:, :3]).max() < 1e-7
    assert 1e-6 < np.abs(dk.x[:, :3] - dc.x[:, :3]).max() < 2e-3
    rms = [float(np.sqrt(np.mean(r.error_norm ** 2))) for r in (dk, dc)]
    assert abs(rms[0] - rms[1]) < 0.02 * rms[1], rms


def test_a_planar_arm_in_drake_and_pybullet():
    """configs/planar3_circle.toml (a URDF written from the planar arm, whose base and tip links carry no mass) over
    1 s: Drake's discrete plant against PyBullet — which gives a link without an <inertial> 1 kg unless the plant
    adds a tiny one (before that fix: 0.14 rad apart) — measured 1.4e-10 rad, tested 1e-8; Drake's continuous plant
    against the project's RK4 plant sampled at 1 ms, measured 3e-10 rad, tested 1e-8."""
    pytest.importorskip("pybullet")
    cfg = load_config(ROOT / "configs" / "planar3_circle.toml")
    base = {"solver.t_final": 1.0, "solver.backend": "numpy"}
    runs = [_run(cfg, {**base, **f}) for f in ({"solver.plant": "drake"}, {"solver.plant": "pybullet"},
                                               {"solver.plant": "drake", "solver.drake_time": "continuous"},
                                               {"solver.mode": "sampled", "solver.physics_dt": 1e-3})]
    assert all(r.ok for r in runs)
    assert np.abs(runs[0].q - runs[1].q).max() < 1e-8
    assert np.abs(runs[2].q - runs[3].q).max() < 1e-8


def _example():
    spec = importlib.util.spec_from_file_location("drake_ur5", ROOT / "examples" / "drake_ur5.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_controller_as_a_drake_system_is_the_projects_sampled_loop():
    """examples/drake_ur5.py — MultibodyPlant + adaptarm.drake.AdaptiveController + loggers in a Diagram run by Drake's
    Simulator, the 2 kg payload set in the plant's context at 0.5 s — against `solver.plant = "drake"` through the
    project's own sampled loop on the same scenario: one law, one plant, one hold, so the state trajectories agree
    to round-off (measured 2e-15 rad in q, 3e-13 rad/s in q̇ over 1 s; tested 1e-10, 1e-8) and the logged tracking
    error is the loop's e at every sample. The compiled step (numba) is the same loop to 1e-9."""
    mod = _example()
    r = mod.main(1.0, payload_at=0.5)
    cfg = replace_fields(load_config(UR5), {"solver.t_final": 1.0, "events": [{"t": 0.5, "payload": 2.0}],
                                            "solver.plant": "drake"})
    for backend, tol in (("numpy", 1e-10), ("auto", 1e-9)):
        res = _run(cfg, {"solver.backend": backend})
        assert r["t"].shape == res.t.shape and np.array_equal(r["t"], res.t)
        assert np.abs(r["x"][:, :6] - res.q).max() < tol
        assert np.abs(r["x"][:, 6:] - res.qd).max() < 100 * tol
    e_loop = np.linalg.norm(res.e[:, :3], axis=1)
    np.testing.assert_allclose(r["e"][1:], e_loop[1:], rtol=0, atol=1e-9)
    assert 1e-3 < r["rms_after"] < 0.05


def test_every_shipped_controller_runs_as_a_drake_system():
    """The baselines too (any `evaluate`/`init_state` controller): PD, Slotine–Li, Lewis's NN and the paper's on the paper's 2-link arm as a
    Drake system wired to a fixed state, one sample each: τ equals the controller's own evaluate at t = 0, clipped
    to tau_max, and the weights advanced by one forward-Euler step."""
    from pydrake.systems.analysis import Simulator

    from adaptarm.controllers import LewisNN, SlotineLi2Link, TaskSpacePD
    from adaptarm.drake import AdaptiveController

    scn = build_scenario(ge1997_config(2))
    kin = scn.controller.kinematics
    for law in (TaskSpacePD(kin), SlotineLi2Link(kin), LewisNN(kin), scn.controller):
        ctl = AdaptiveController(law, control_dt=1e-3, reference=scn.reference, tau_max=5.0)
        ctx = ctl.CreateDefaultContext()
        q, qd = scn.q0 + 0.05, np.array([0.1, -0.2])
        ctl.get_state_input_port().FixValue(ctx, np.concatenate([q, qd]))
        sim = Simulator(ctl, ctx)
        sim.Initialize()
        w0 = law.init_state()
        ev = law.evaluate(0.0, q, qd, scn.reference.evaluate(0.0), w0)
        np.testing.assert_allclose(ctl.get_tau_output_port().Eval(ctx), np.clip(ev.tau, -5.0, 5.0), atol=1e-12)
        np.testing.assert_allclose(ctl.GetOutputPort("weights").Eval(ctx), w0 + 1e-3 * np.asarray(ev.dw), atol=1e-12)


def test_the_shipped_drake_config_runs_from_the_cli(tmp_path):
    """configs/ur5_circle_drake.toml through `adaptarm simulate` (0.5 s): exit 0 and the summary line."""
    text = (ROOT / "configs" / "ur5_circle_drake.toml").read_text().replace("t_final = 10.0", "t_final = 0.5")
    (tmp_path / "c.toml").write_text(text)
    r = subprocess.run([sys.executable, "-m", "adaptarm", "simulate", str(tmp_path / "c.toml"), "--out",
                        str(tmp_path / "o"), "--quiet", "--no-figures"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "ur5_circle_drake: rms error" in r.stdout


def test_what_drake_refuses(ur5, tmp_path, monkeypatch):
    """One line each: a URDF Drake cannot parse (its message, shortened), a joint the model does not have, a control
    period that is not a whole number of the discrete plant's steps (before the run), drake_time on another plant,
    the paper's lumped arm (no URDF), a bad `lead` or a non-controller for the system; the extra named when pydrake
    is missing."""
    base = load_config(ROOT / "configs" / "ur5_circle_drake.toml")
    link, offset = frame_body(ur5)
    with pytest.raises(ConfigError, match=r"robot.path: Drake cannot load this URDF \(") as err:
        DrakePlant(ur5.model_urdf.replace('type="revolute"', 'type="bogus"', 1), joints=urdf_joints(ur5),
                   frame_link=link, offset=offset)
    assert "\n" not in str(err.value) and len(str(err.value)) < 300
    with pytest.raises(ConfigError, match=r"robot.path: the URDF is not well-formed XML \(junk after document element"):
        DrakePlant(ur5.model_urdf + "<bad", joints=urdf_joints(ur5), frame_link=link, offset=offset)
    with pytest.raises(ConfigError, match="Drake's model has no joint 'elbow'"):
        DrakePlant(ur5.model_urdf, joints=["elbow"] * 6, frame_link=link, offset=offset)
    with pytest.raises(ConfigError, match=r"solver.control_dt: 0.0015 s must be a multiple of the Drake plant's time"
                       r" step \(solver.physics_dt\) 0.001 s"):
        run_scenario(build_scenario(replace_fields(base, {"solver.control_dt": 0.0015, "controller.K": 10.0})))
    with pytest.raises(ConfigError, match=r"solver.drake_time: applies to the Drake plant only"):
        replace_fields(base, {"solver.plant": "mujoco", "solver.drake_time": "continuous"})
    with pytest.raises(ConfigError, match=r"solver.plant: the Drake plant takes a URDF arm .*not Ge1997TwoLink"):
        run_scenario(build_scenario(replace_fields(ge1997_config(2), {"solver.plant": "drake", "solver.t_final": 0.01})))
    from adaptarm.drake import AdaptiveController

    scn = build_scenario(ge1997_config(2))
    with pytest.raises(ConfigError, match="lead: must be > 0 and below 1 % of control_dt"):
        AdaptiveController(scn.controller, control_dt=1e-3, reference=scn.reference, lead=1e-4)
    with pytest.raises(ConfigError, match="controller: dict has no evaluate"):
        AdaptiveController({}, control_dt=1e-3)
    with pytest.raises(ConfigError, match="tau_max: torque limits must be > 0"):
        AdaptiveController(scn.controller, control_dt=1e-3, tau_max=[1.0, -1.0])
    import adaptarm.sim.drake_plant as dp

    monkeypatch.setitem(sys.modules, "pydrake.multibody.parsing", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'adaptarm\[drake\]'"):
        dp.drake_modules()
