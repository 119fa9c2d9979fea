"""The compiled sampled loop around MuJoCo (``compiled.loop_sampled``: sense, control, hold, ``mj_step``,
record in one kernel) against the Python loop it replaces: every recorded signal, the saturation count,
the status and message of a stopped run; events, sensor noise, torque limits, motor actuators,
decimated recording, the analysis off, and pausing between calls (which must not change anything)."""

import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_same_signals, python_and_compiled

from adaptarm import compiled
from adaptarm.experiments import build_scenario, parse_config, run_scenario
from adaptarm.sim.steppers import ZOH

pytest.importorskip("mujoco")
pytest.importorskip("pinocchio")
pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")

ROOT = Path(__file__).resolve().parents[1]


def ur5(**solver):
    d = tomllib.loads((ROOT / "configs" / "ur5_circle.toml").read_text())
    d["solver"].update({"t_final": 1.0, **solver})
    d["events"] = [{"t": 0.5, "payload": 2.0}]
    d["metrics"] = {"windows": [[0.0, 0.5], [0.5, 1.0]]}
    return d


def assert_same(a, b):
    """Every signal of the two loops (tests/conftest.py: assert_same_signals, with its tolerances)."""
    assert_same_signals(a, b)


@pytest.mark.parametrize("case", ["event-noise-decimated", "limits-no-analysis", "funnel-rearmed"])
def test_compiled_mujoco_loop_equals_the_python_loop(case):
    if case == "event-noise-decimated":
        d = ur5(record_every=3)
        d["faults"] = {"noise_q": 1e-4, "noise_qd": 1e-3, "noise_dt": 2e-3, "seed": 4}
    elif case == "funnel-rearmed":  # the law's time reaches the kernel: ρ(t), re-opened at the payload event
        d = ur5()
        d["controller"]["constraints"] = {"kind": "funnel", "rho_0": 0.15, "rho_inf": 0.01, "rate": 3.0,
                                          "axes": [0, 1, 2], "rearm": True}
    else:
        d = ur5(record_analysis=False)
        d["faults"] = {"tau_max": [150.0, 36.0, 20.0, 28.0, 28.0, 28.0]}
    a, b = python_and_compiled(d)
    assert a.ok and b.ok
    assert_same(a, b)
    assert a.info["saturated_samples"] == b.info["saturated_samples"]
    if case == "funnel-rearmed":
        rho = b.signals["bound"]
        assert np.nanmax(rho[b.t >= 0.5, 0]) == pytest.approx(0.15) and rho[b.t < 0.5, 0].min() < 0.05
    if case == "limits-no-analysis":
        assert b.info["saturated_samples"] > 0
        assert np.all(np.isnan(b.signals["Dx_norm"][:-1])) and np.isfinite(b.signals["Dx_norm"][-1])
    else:
        assert np.ptp(b.signals["payload"]) == 2.0  # the event reached the recorded plant
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-9 * np.abs(a.final_state).max())


def test_a_stopped_run_stops_at_the_same_sample_with_the_same_message():
    d = ur5()
    d["solver"]["state_bound"] = 2.0  # |q| starts at 1.97 rad and passes 2 as the arm moves
    a, b = python_and_compiled(d)
    assert a.status == b.status == "diverged" and a.message == b.message
    assert_same(a, b)


def test_pausing_between_calls_changes_nothing(monkeypatch):
    d = ur5(t_final=0.6)
    d["solver"]["backend"] = "numba"
    whole = run_scenario(build_scenario(parse_config(d)))
    monkeypatch.setattr(ZOH, "lean_budget", 7)
    ticks = []
    scn = build_scenario(parse_config(d))
    from adaptarm.experiments.scenario import run_scenario as run

    paused = run(scn, progress=lambda t, tf: ticks.append(t))
    assert len(ticks) > 20  # progress between the calls
    for k in whole.signals:
        np.testing.assert_array_equal(whole.signals[k], paused.signals[k], err_msg=k)


def _motor_plant(limit_scale):
    """The UR5 as MuJoCo compiles its URDF, driven by motors (gear 2, ctrl ranges ±limit/2)."""
    import mujoco

    from adaptarm.robots.pinocchio_robot import PinocchioRobot
    from adaptarm.robots.urdf import strip_meshes
    from adaptarm.sim.mujoco_plant import MujocoPlant

    robot = PinocchioRobot.from_example("ur5", task="pose")
    spec = mujoco.MjSpec.from_string(strip_meshes(robot.urdf))
    spec.compiler.fusestatic = False
    names = robot.joint_names
    for name, lim in zip(names, limit_scale):
        a = spec.add_actuator()
        a.target = name
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.gear[0] = 2.0
        a.ctrllimited = True
        a.ctrlrange = np.array([-lim / 2, lim / 2])
    model = spec.compile()
    return MujocoPlant(model, joints=names, integrator="RK4", physics_dt=5e-4), robot


def test_motor_actuators_in_the_compiled_loop():
    """Torques through motors (ctrl = τ/gear clipped to its range, two MuJoCo steps a period) in both loops;
    the elbow's 12 N·m motor saturates."""
    from adaptarm.sim.simulate import simulate_sampled

    d = ur5()
    scn = build_scenario(parse_config(d))
    runs = {}
    for backend in ("numpy", "numba"):
        plant, _ = _motor_plant([150.0, 150.0, 12.0, 28.0, 28.0, 28.0])
        runs[backend] = simulate_sampled(plant, scn.controller, scn.reference, q0=scn.q0, t_final=0.4,
                                         control_dt=1e-3, analysis_model=scn.plant, backend=backend)
    a, b = runs["numpy"], runs["numba"]
    assert a.info["loop"] == "python" and b.info["loop"] == "compiled"
    assert a.ok and b.ok and b.info["saturated_samples"] == a.info["saturated_samples"] > 0
    assert np.abs(b.signals["tau"][:-1, 2]).max() <= 12.0 + 1e-9  # applied (the final sample: commanded)
    assert_same(a, b)
