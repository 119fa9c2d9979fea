"""MJCF arms as compiled spatial chains (``compiled.chain_spatial.from_robot`` on a
:class:`~adaptarm.robots.mjcf.MujocoArm`), and the compiled loops that then run them: the MuJoCo plant's
sampled loop, a Gymnasium environment stepped as ``mj_step`` inside the kernel, the own plant's continuous loop.

Tolerances: the chain and MuJoCo compute x, J, J̇, D and C q̇ + G by the same rigid-body algebra from the same
model numbers, so they agree to round-off — 1e-12 of each quantity's scale (measured ≤ 1e-15); the pose task's
rotation rows of J̇ are central differences in the MujocoArm (step 1e-6), so 1e-7 there. The loops: every signal
with ``assert_same_signals`` (1e-9 of scale; ‖C_x‖ 1e-5, as the numpy path's C is a central difference of D);
the compiled MuJoCo loop against the Python loop with the same compiled controller step, 1e-12 — the only
difference being who calls ``mj_step`` (Gymnasium's ``step`` or the kernel).
"""

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_same_signals, chain_quantities, python_and_compiled

from adaptarm import compiled
from adaptarm.experiments import build_scenario, parse_config, run_scenario

mujoco = pytest.importorskip("mujoco")
pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")

from adaptarm.compiled import chain_spatial as cs  # noqa: E402
from adaptarm.robots.mjcf import MujocoArm  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ARM3 = ROOT / "tests" / "data" / "arm3.xml"

#: every way MuJoCo poses a body that the chain must fold: hinge anchors off the body origin, ``ref`` (qpos0 ≠ 0)
#: on a hinge and on a slide, two arm joints in one body, a non-unit axis, rotated bodies, a held hinge and a held
#: ball joint mid-chain, a massless body between, a body with no joint below the last one, a site with its own
#: rotation, armature, and a free box elsewhere in the scene
TWISTED = """
<mujoco model="twisted">
  <compiler angle="radian"/>
  <option timestep="0.001" gravity="0.3 -0.2 -9.81"/>
  <worldbody>
    <body name="box" pos="1 1 0.5"><freejoint/><inertial pos="0 0 0" mass="3" diaginertia="0.1 0.2 0.3"/></body>
    <body name="base" pos="0.1 -0.05 0.2" quat="0.9659 0 0 0.2588">
      <joint name="yaw" type="hinge" axis="0 0 1" ref="0.3" armature="0.05"/>
      <inertial pos="0.01 0 0.05" mass="2.0" diaginertia="0.01 0.012 0.009"/>
      <body name="upper" pos="0 0.02 0.1" euler="0.1 0 0.2">
        <joint name="shoulder" type="hinge" axis="0 1 0" pos="0 0 0.02"/>
        <joint name="roll" type="hinge" axis="1 0.2 0" pos="0.03 0 0" ref="-0.2" armature="0.02"/>
        <inertial pos="0.2 0.01 0" quat="0.98 0.1 0.1 0.1" mass="1.5" diaginertia="0.002 0.02 0.021"/>
        <body name="link" pos="0.4 0 0">
          <joint name="held" type="hinge" axis="0 0 1" pos="0.01 0 0"/>
          <inertial pos="0.01 0 0" mass="0.1" diaginertia="0.0001 0.0001 0.0001"/>
          <body name="fore" quat="0.96 0 0.28 0">
            <joint name="extend" type="slide" axis="1 0 0" ref="0.05" armature="0.1"/>
            <inertial pos="0.15 0 0.01" mass="1.0" diaginertia="0.001 0.008 0.0085"/>
            <body name="spacer" pos="0.1 0 0" euler="0.2 0 0"><body name="wrist" pos="0.2 0 0">
              <joint name="ball" type="ball" pos="0.01 0.01 0"/>
              <inertial pos="0.02 0 0" mass="0.2" diaginertia="0.0002 0.0002 0.0002"/>
              <body name="hand" pos="0.05 0 0" euler="0 0.3 0">
                <joint name="flex" type="hinge" axis="0 1 0" pos="0.01 0 0.005"/>
                <inertial pos="0.03 0 0" mass="0.3" diaginertia="0.0003 0.0004 0.0003"/>
                <body name="tool" pos="0.08 0 0" quat="0.7071 0.7071 0 0">
                  <inertial pos="0.01 0.02 0" quat="0.9 0 0.3 0.3" mass="0.2" diaginertia="0.0001 0.0002 0.0003"/>
                  <site name="tip" pos="0.04 0.01 0" quat="0.9 0.1 0.3 0.2"/>
                </body>
              </body>
            </body></body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
JOINTS = ["yaw", "shoulder", "roll", "extend", "flex"]


def _twisted(task="position", payload=0.0):
    model = mujoco.MjModel.from_xml_string(TWISTED)
    arm = MujocoArm(model, "tip", joints=JOINTS, task=task, hold={"held": 0.4})
    b = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "ball")]
    arm.hold_qpos[b: b + 4] = [0.9, 0.2, -0.3, 0.1]  # the held ball joint turned (MuJoCo normalises the quaternion)
    return arm.with_payload(payload) if payload else arm


def _pusher(task="position"):
    pytest.importorskip("gymnasium")
    import gymnasium as gym

    env = gym.make("Pusher-v5")
    names = tomllib.loads((ROOT / "configs" / "pusher_circle.toml").read_text())["robot"]["joints"]
    arm = MujocoArm(env.unwrapped.model, "tips_arm", joints=names, task=task)
    env.close()
    return arm


def _close(a, b, tol, what):
    scale = max(1.0, float(np.abs(b).max()))
    assert np.abs(a - b).max() <= tol * scale, (what, float(np.abs(a - b).max()))


@pytest.mark.parametrize("make", ["twisted", "twisted-payload", "arm3-held", "pusher"])
@pytest.mark.parametrize("task", ["planar", "position", "pose"])
def test_the_chain_of_an_mjcf_arm_is_mujocos_arm(make, task, rng):
    """x, J, J̇, D (armature included), C q̇ + G and G of the chain against MuJoCo's own functions on the arm
    (MujocoArm: mj_kinematics, mj_jac, mj_jacDot, mj_crb/mj_fullM, mj_rne) at seeded states."""
    if make == "pusher":
        arm = _pusher(task)
    elif make == "arm3-held":
        arm = MujocoArm.from_file(ARM3, "tip", joints=["yaw", "shoulder", "elbow"], hold={"wrist": 0.3}, task=task)
    else:
        arm = _twisted(task, payload=0.7 if make == "twisted-payload" else 0.0)
    ch, why = cs.from_robot(arm)
    assert ch is not None, why
    assert cs.from_robot(arm)[0] is ch  # remembered per arm
    n = arm.n_joints
    for _ in range(4):
        q, qd = rng.uniform(-1.2, 1.2, n), rng.normal(size=n)
        x, J, Jd, D, h, g = chain_quantities(ch, q, qd)
        _close(x, arm.forward_kinematics(q), 1e-12, "x")
        _close(J, arm.jacobian(q), 1e-12, "J")
        Jd_mj = arm.jacobian_dot(q, qd)
        p = arm.position_dims
        _close(Jd[:p], Jd_mj[:p], 1e-12, "Jdot")
        if task == "pose":
            _close(Jd[p:], Jd_mj[p:], 1e-7, "Jdot rotation rows")
        _close(D, arm.mass_matrix(q), 1e-12, "D")
        _close(h, arm.bias(q, qd), 1e-12, "C qd + G")
        _close(g, arm.gravity(q), 1e-12, "G")
    if make.startswith("twisted"):
        assert ch.arm.tolist() == [0.05, 0.0, 0.02, 0.1, 0.0]


def test_an_arm_listed_child_first_has_no_chain_and_says_why():
    model = mujoco.MjModel.from_xml_string(TWISTED)
    arm = MujocoArm(model, "tip", joints=["shoulder", "yaw", "roll", "extend", "flex"])
    ch, why = cs.from_robot(arm)
    assert ch is None and why == "the arm's joints are not listed parents first (robot.joints)"
    from adaptarm.compiled.select import choose_step_form
    from adaptarm.controllers import RBFTaskSpaceController
    from adaptarm.rbf import make_network

    nets = [make_network(3, c, k, nodes=2, ranges=[[-1, 1]] * k) for c, k in ((3, 5), (3, 10), (1, 5))]
    assert choose_step_form(RBFTaskSpaceController(arm, *nets)).kernel == "xj"  # x and J then come from MuJoCo


def _arm3(**solver):
    d = {"name": "arm3", "robot": {"model": "mjcf", "path": str(ARM3), "frame": "tip",
                                    "joints": ["yaw", "shoulder", "elbow"], "hold": {"wrist": 0.3}},
         "initial": {"q": [0.2, -0.6, 1.2]},
         "reference": {"type": "circle", "center": "start", "radius": 0.04, "omega": 3.14159},
         "events": [{"t": 0.5, "payload": 0.5}],
         "controller": {"K": 100.0, "Lambda": 10.0, "Gamma": 1.0, "Q": 1.0, "N": 500.0,
                        "networks": {"D": {"nodes": 10}, "C": {"nodes": 10}, "G": {"nodes": 10}}},
         "solver": {"plant": "mujoco", "t_final": 1.0, **solver}}
    return d


def test_an_mjcf_arm_runs_in_the_compiled_mujoco_loop_pinned_to_the_python_loop():
    """The MJCF-only arm in MuJoCo with a payload at 0.5 s: the compiled loop (controller, analysis and plant in one
    kernel) against the numpy path's Python loop, every signal; the payload reached the recorded analysis."""
    a, b = python_and_compiled(_arm3(record_every=2))
    assert a.ok and b.ok
    assert_same_signals(a, b)
    assert np.ptp(b.signals["payload"]) == 0.5 and np.all(np.isfinite(b.signals["Dx_norm"]))
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=0, atol=1e-9 * np.abs(a.final_state).max())


def test_an_mjcf_arm_as_its_own_plant_runs_the_compiled_continuous_loop():
    """The same arm as the project's own plant in the paper's continuous mode: one compiled kernel (the plant's RK4
    on the chain, D⁻¹ by Cholesky) against the numpy path (MuJoCo's D and bias through Python each stage)."""
    runs = {}
    for backend in ("numpy", "numba"):
        d = _arm3(plant="internal", mode="continuous", backend=backend, t_final=0.6)
        runs[backend] = run_scenario(build_scenario(parse_config(d)))
    a, b = runs["numpy"], runs["numba"]
    assert a.ok and b.ok and b.info["backend"] == "numba" and a.info["backend"] == "numpy"
    assert_same_signals(a, b)


def _pusher_config(t_final=1.0):
    pytest.importorskip("gymnasium")
    d = tomllib.loads((ROOT / "configs" / "pusher_circle.toml").read_text())
    d["solver"]["t_final"] = t_final
    d["metrics"] = {"windows": [[0.0, t_final]]}
    return d


def _reacher_config(t_final=1.0):
    """Gymnasium's Reacher-v5 (two hinges in the x-y plane, its fingertip body, ±1 N·m motors of gear 200, the
    target's two slides left to the environment): a 2 cm circle inside the arm's 0.21 m reach."""
    pytest.importorskip("gymnasium")
    return {
        "name": "reacher_circle",
        "robot": {"model": "mjcf", "frame": "fingertip", "joints": ["joint0", "joint1"], "task": "planar"},
        "initial": {"q": [0.3, 1.6]},
        "reference": {"type": "circle", "center": "start", "radius": 0.02, "omega": 1.5},
        "controller": {"K": 2.0, "Lambda": 5.0, "Gamma": 1.0, "Q": 1.0, "N": 1.0,
                       "networks": {"D": {"nodes": 5}, "C": {"nodes": 5}, "G": {"nodes": 5}}},
        "solver": {"plant": "gym", "env": "Reacher-v5", "t_final": t_final},
        "metrics": {"windows": [[0.0, t_final]]},
    }


@pytest.mark.parametrize("config", [_pusher_config, _reacher_config], ids=["pusher", "reacher"])
def test_the_environment_runs_in_the_compiled_loop(config, monkeypatch):
    """configs/pusher_circle.toml (Gymnasium's Pusher-v5, its own float32 actions through ±2 N·m motors) and a
    Reacher-v5 circle: the compiled loop against the numpy path, and against the Python loop with the same
    compiled controller step, where Gymnasium's own ``step`` advances the environment — equal to 1e-12 (the
    kernel's ``mj_step`` on the same data and the same rounded action)."""
    from adaptarm.sim.gym_plant import GymPlant

    a, b = python_and_compiled(config())
    assert a.ok and b.ok
    assert_same_signals(a, b)
    d = config()
    d["solver"]["backend"] = "numba"
    monkeypatch.setattr(GymPlant, "compiled_problem", lambda self: "the periods through Gymnasium's step (this test)")
    c = run_scenario(build_scenario(parse_config(d)))
    assert c.info["loop"] == "python" and c.info["loop_note"] == "the periods through Gymnasium's step (this test)"
    assert_same_signals(c, b, loose={"cond_J": 1e-12})
    for k in c.signals:
        x, y = c.signals[k], b.signals[k]
        if np.any(np.isfinite(x)):
            assert np.nanmax(np.abs(x - y)) <= 1e-12 * max(1.0, float(np.nanmax(np.abs(x)))), k
    assert c.info["saturated_samples"] == b.info["saturated_samples"]


def test_an_environment_with_its_own_step_keeps_the_python_loop(monkeypatch):
    """An environment not known to step as mj_step (here: the list emptied), one that renders, or one with other
    actuated joints to hold: the periods run through its own ``step``, and the result says why."""
    from adaptarm.sim.gym_plant import GymPlant

    monkeypatch.setattr(GymPlant, "STEP_IS_MJ_STEP", ())
    d = _pusher_config(t_final=0.1)
    d["solver"]["backend"] = "numba"
    res = run_scenario(build_scenario(parse_config(copy.deepcopy(d))))
    assert res.ok and res.info["loop"] == "python"
    assert res.info["loop_note"].startswith("the environment PusherEnv runs its own step")


def test_a_ball_joint_takes_no_held_value():
    model = mujoco.MjModel.from_xml_string(TWISTED)
    from adaptarm.errors import ConfigError

    with pytest.raises(ConfigError, match=r"robot.hold.ball: is a ball or free joint: only hinge and slide joints take"):
        MujocoArm(model, "tip", joints=JOINTS, hold={"ball": 0.2})
