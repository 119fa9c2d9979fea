"""Your own arm: robots by name, locked joints in every plant, plants you bring (MuJoCo models with
actuators, Gymnasium), sampled-data mode on both code paths, references relative to the start,
reachability, the kinematics protocol.

Model-to-model comparisons (Pinocchio's reduced model against the fixed-joint URDF, MuJoCo against
Pinocchio) are to round-off (1e-10 on quantities of order 1–100); the two code paths of the
sampled loop differ only in operation order (1e-9, as for the continuous loop)."""

import tomllib
from pathlib import Path

import numpy as np
import pytest

import adaptarm as aa
from adaptarm import compiled
from adaptarm.errors import ConfigError, ShapeError
from adaptarm.experiments import build_scenario, ge1997_config, load_config, parse_config, run_scenario
from adaptarm.rbf import make_network
from adaptarm.results import tracking_metrics
from adaptarm.robots import Kinematics, PlanarArm, PlanarKinematics
from adaptarm.sim import ModelPlant, Plant, simulate_sampled

ROOT = Path(__file__).resolve().parents[1]
pin = pytest.importorskip("pinocchio")
from conftest import assert_same_signals

from adaptarm.robots.pinocchio_robot import PinocchioRobot  # noqa: E402
from adaptarm.robots.registry import arm_names, example_robots  # noqa: E402
from adaptarm.robots.urdf import lock_joints, planar_urdf, strip_meshes  # noqa: E402

PANDA_LOCK = {"panda_joint7": 0.785, "panda_finger_joint1": 0.01, "panda_finger_joint2": 0.02}


def small_nets(n, m, nodes=3):
    return make_network(m, m, n, nodes=nodes), make_network(m, m, 2 * n, nodes=nodes), make_network(m, 1, n, nodes=nodes)


# ------------------------------------------------------------------ robots by name


def test_the_registry_is_read_not_copied():
    names = set(arm_names())
    assert {"ur3", "ur5", "ur10", "panda", "kinova", "xarm7", "z1", "so100", "so101", "bravo7_gripper",
            "talos_arm", "double_pendulum"} <= names
    assert not names & {"go1", "anymal", "talos", "romeo", "solo12", "hyq"}
    from example_robot_data.robots_loader import ROBOTS

    assert set(example_robots()) == set(ROBOTS)


def test_every_arm_by_name_loads_at_its_default_frame():
    loaded = 0
    for name in arm_names():
        try:
            robot = PinocchioRobot.from_example(name, task="position")
        except ConfigError as exc:  # several arms (dual-arm, hands, mobile bases): the frame must be named
            assert exc.field == "robot.frame" and "name the end-effector frame" in exc.message, (name, str(exc))
            continue
        q = robot.neutral()
        D = robot.mass_matrix(q)
        assert D.shape == (robot.n_joints, robot.n_joints) and np.allclose(D, D.T)
        assert robot.forward_kinematics(q).shape == (3,)
        loaded += 1
    assert loaded >= 25
    assert PinocchioRobot.from_example("ur10").frame == "tool0"
    assert PinocchioRobot.from_example("panda").frame == "panda_hand"


@pytest.mark.parametrize("name,needle", [("go1", "floating-base"), ("no_such_robot", "ur10")])
def test_unknown_or_floating_robots_are_refused_by_name(name, needle):
    cfg = {"name": "x", "robot": {"model": "urdf", "name": name}, "initial": {"q": [0.0] * 6},
           "reference": {"type": "setpoint", "target": [0.3, 0.0, 0.5]}}
    with pytest.raises(ConfigError, match=needle) as info:
        build_scenario(parse_config(cfg))
    assert info.value.field == "robot.name"


def test_robot_path_is_relative_to_the_config_file(tmp_path, monkeypatch):
    arm = PlanarArm((0.5, 0.4), (2.0, 1.5))
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "two.urdf").write_text(planar_urdf(arm))
    cfg = tmp_path / "arms" / "c.toml"
    cfg.write_text('name = "rel"\n[robot]\nmodel = "urdf"\npath = "two.urdf"\ntask = "planar"\ngravity = [0.0, -9.81, 0.0]\n'
                   '[initial]\nq = [0.3, 0.9]\n[reference]\ntype = "setpoint"\ntarget = "start"\n'
                   '[controller.networks.D]\nnodes = 2\n[controller.networks.C]\nnodes = 2\n[controller.networks.G]\nnodes = 2\n'
                   '[solver]\nt_final = 0.05\n')
    monkeypatch.chdir(tmp_path)  # elsewhere than the config's folder
    scn = build_scenario(load_config(cfg))
    assert scn.plant.frame == "tip"  # the default frame: the fixed link that ends the chain
    np.testing.assert_allclose(scn.plant.mass_matrix(np.array([0.3, 0.9])), arm.mass_matrix(np.array([0.3, 0.9])),
                               atol=1e-12)
    cfg.write_text(cfg.read_text().replace("two.urdf", "missing.urdf"))
    with pytest.raises(ConfigError, match="no such URDF") as info:
        build_scenario(load_config(cfg))
    assert info.value.field == "robot.path"


# ------------------------------------------------------------------ locked joints


@pytest.fixture(scope="module")
def locked_panda():
    return PinocchioRobot.from_example("panda", task="pose", lock=PANDA_LOCK)


def test_locked_urdf_equals_pinocchios_reduced_model(locked_panda, rng):
    full = pin.buildModelFromXML(strip_meshes(locked_panda.urdf))
    q_ref = pin.neutral(full)
    ids = []
    for k, v in PANDA_LOCK.items():
        jid = full.getJointId(k)
        q_ref[full.joints[jid].idx_q] = v
        ids.append(jid)
    red = pin.buildReducedModel(full, ids, q_ref)
    data = red.createData()
    fid = red.getFrameId("panda_hand")
    assert locked_panda.n_joints == red.nv == 6
    for _ in range(5):
        q, qd = rng.uniform(-1.5, 1.5, 6), rng.normal(size=6)
        M = pin.crba(red, data, q)
        np.testing.assert_allclose(locked_panda.mass_matrix(q), np.triu(M) + np.triu(M, 1).T, atol=1e-12)
        np.testing.assert_allclose(locked_panda.gravity(q), pin.computeGeneralizedGravity(red, data, q), atol=1e-11)
        np.testing.assert_allclose(locked_panda.coriolis_matrix(q, qd), pin.computeCoriolisMatrix(red, data, q, qd),
                                   atol=1e-11)
        pin.framesForwardKinematics(red, data, q)
        np.testing.assert_allclose(locked_panda._placement(q).homogeneous, data.oMf[fid].homogeneous, atol=1e-12)


def test_locked_panda_in_mujoco_equals_the_reduced_model(locked_panda, rng):
    pytest.importorskip("mujoco")
    from adaptarm.sim.mujoco_plant import MujocoPlant
    from adaptarm.sim.mujoco_plant import frame_body as _frame_body
    from adaptarm.sim.mujoco_plant import urdf_joints as _urdf_joints

    link, offset = _frame_body(locked_panda)
    mj = MujocoPlant.from_urdf(locked_panda.model_urdf, link, offset, joints=_urdf_joints(locked_panda))
    mj.model.opt.gravity[:] = locked_panda.gravity_vector
    assert mj.n_joints == 6 and mj.model.nv == 6
    for payload in (0.0, 1.5):
        mj.set_payload(payload)
        robot = locked_panda.with_payload(payload)
        for _ in range(4):
            q, qd = rng.uniform(-1.2, 1.2, 6), rng.normal(size=6)
            np.testing.assert_allclose(mj.mass_matrix(q), robot.mass_matrix(q), atol=1e-10)
            np.testing.assert_allclose(mj.bias(q, qd), robot.coriolis_matrix(q, qd) @ qd + robot.gravity(q), atol=1e-9)


def test_a_lock_on_a_missing_or_fixed_joint_is_refused():
    urdf = planar_urdf(PlanarArm((0.5, 0.4), (2.0, 1.5)))
    with pytest.raises(ConfigError, match="no joint 'elbow'") as info:
        lock_joints(urdf, {"elbow": 0.1})
    assert info.value.field == "robot.lock.elbow" and "joint1, joint2" in info.value.message
    with pytest.raises(ConfigError, match="not a moving joint"):
        lock_joints(urdf, {"tip_joint": 0.0})
    # locking joint 2 of the planar arm at 0.4 rad: a one-link arm whose tip is where the two-link tip was
    one = PinocchioRobot(lock_joints(urdf, {"joint2": 0.4}), "tip", task="planar")
    two = PinocchioRobot(urdf, "tip", task="planar")
    np.testing.assert_allclose(one.forward_kinematics(np.array([0.3])), two.forward_kinematics(np.array([0.3, 0.4])),
                               atol=1e-14)


@pytest.mark.slow
def test_locked_panda_circle_with_a_payload_closes_the_loop_in_mujoco():
    """configs/panda_locked_circle.toml: adaptation beats the same controller with adaptation off
    after the 1 kg payload (measured 4.4 mm against 44 mm rms, 2–4 s)."""
    pytest.importorskip("mujoco")
    cfg = load_config(ROOT / "configs" / "panda_locked_circle.toml")
    out = {}
    for adapt in (True, False):
        d = cfg.model_dump(mode="json")
        d["controller"]["adapt"] = adapt
        res = run_scenario(build_scenario(parse_config(d)))
        assert res.ok and res.info["plant"] == "MujocoPlant", res.message
        np.testing.assert_allclose(res.x[0], res.x_d[0], atol=1e-12)  # the circle starts at x(q0)
        out[adapt] = tracking_metrics(res, cfg.metrics.windows)["rms_error_2_4"]
    assert out[True] < 0.006 and out[True] < out[False] / 5, out


# ------------------------------------------------------------------ plants


class CountingPlant:
    """A user's own plant, by composition only (no project base class): the protocol is enough."""

    def __init__(self, model):
        self.inner = ModelPlant(model)
        self.n_joints = model.n_joints
        self.calls = 0

    def reset(self, q0, qd0):
        self.inner.reset(q0, qd0)

    def advance(self, tau, dt):
        self.calls += 1
        self.inner.advance(tau, dt)

    def state(self):
        return self.inner.state()


def test_any_object_with_the_protocol_is_a_plant():
    scn = build_scenario(ge1997_config(2, t_final=0.5))
    mine = CountingPlant(scn.plant)
    assert isinstance(mine, Plant)
    a = aa.simulate(mine, scn.controller, scn.reference, q0=scn.q0, t_final=0.5, analysis_model=scn.plant)
    b = aa.simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=0.5, mode="sampled")
    assert a.info["mode"] == b.info["mode"] == "sampled" and mine.calls == 500
    for k in a.signals:
        np.testing.assert_array_equal(a.signals[k], b.signals[k], err_msg=k)
    with pytest.raises(ShapeError, match="neither a robot model nor a plant"):
        aa.simulate(object(), scn.controller, scn.reference, q0=scn.q0, t_final=0.5)


def test_sampled_mode_tracks_like_the_continuous_one():
    """Case 2 at 1 kHz under a zero-order hold with forward-Euler adaptation, on the project's own
    plant: metrics within 3 % of the paper's continuous co-simulation."""
    cfg = ge1997_config(2)
    cont = tracking_metrics(run_scenario(build_scenario(cfg)))
    d = cfg.model_dump(mode="json")
    d["solver"]["mode"] = "sampled"
    res = run_scenario(build_scenario(parse_config(d)))
    assert res.info["mode"] == "sampled" and res.info["plant"] == "ModelPlant"
    samp = tracking_metrics(res)
    for k in ("rms_error", "rms_error_4_10", "final_error"):
        assert samp[k] == pytest.approx(cont[k], rel=0.03), k


@pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")
@pytest.mark.parametrize("robot,analysis", [("planar3", True), ("ur5_mujoco", True), ("ur5_mujoco", False)])
def test_sampled_loop_is_the_same_on_both_code_paths(robot, analysis):
    """Without the analysis the compiled path also takes cond J from the compiled Jacobi SVD: still
    pinned to numpy's, and the analysis signals are NaN before the final sample on both paths."""
    if robot == "planar3":
        d = tomllib.loads((ROOT / "configs" / "planar3_circle.toml").read_text())
        d["solver"].update(mode="sampled", t_final=2.0)
    else:
        pytest.importorskip("mujoco")
        d = tomllib.loads((ROOT / "configs" / "ur5_circle.toml").read_text())
        d["solver"]["t_final"] = 2.0
    d["solver"]["record_analysis"] = analysis
    runs = {}
    for backend in ("numpy", "numba"):
        d["solver"]["backend"] = backend
        runs[backend] = run_scenario(build_scenario(parse_config(d)))
        assert runs[backend].ok and runs[backend].info["backend"] == backend
    a, b = runs["numpy"], runs["numba"]
    # the compiled spatial chain's J̇ is analytic, the numpy path's a central difference (tolerances:
    # tests/conftest.py, assert_same_signals)
    assert_same_signals(a, b)
    if not analysis:
        assert np.all(np.isnan(b.signals["Dx_norm"][:-1])) and np.isfinite(b.signals["Dx_norm"][-1])
        assert np.all(np.isfinite(b.signals["cond_J"]))


def test_backend_key_pins_the_path_or_refuses():
    d = ge1997_config(2, t_final=0.05).model_dump(mode="json")
    d["solver"]["backend"] = "numpy"
    assert run_scenario(build_scenario(parse_config(d))).info["backend"] == "numpy"
    d["controller"] = {"type": "pd"}
    d["solver"]["backend"] = "numba"
    with pytest.raises(ConfigError, match="no compiled form") as info:
        run_scenario(build_scenario(parse_config(d)))
    assert info.value.field == "solver.backend"
    with pytest.raises(ConfigError, match="backend"):
        parse_config(dict(d, solver={"backend": "fortran"}))


# ------------------------------------------------------------------ MuJoCo models of your own

ARM_MJCF = """<mujoco model="two_link_with_target">
  <option gravity="0 -9.81 0" timestep="0.0005"/>
  <worldbody>
    <body name="link1">
      <joint name="shoulder" type="hinge" axis="0 0 1"/>
      <inertial pos="0.25 0 0" mass="2" diaginertia="1e-4 0.04 0.04"/>
      <body name="link2" pos="0.5 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1"/>
        <inertial pos="0.2 0 0" mass="1.5" diaginertia="1e-4 0.02 0.02"/>
        <body name="payload" pos="0.4 0 0"><inertial pos="0 0 0" mass="1e-9" diaginertia="1e-9 1e-9 1e-9"/></body>
      </body>
    </body>
    <body name="target" pos="0.3 0.3 0">
      <joint name="target_x" type="slide" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="elbow" gear="5" ctrlrange="-2 2" ctrllimited="true"/>
    <motor joint="shoulder" gear="10" ctrlrange="-3 3" ctrllimited="true"/>
  </actuator>
</mujoco>
"""


@pytest.fixture
def mj_model():
    pytest.importorskip("mujoco")
    from adaptarm.sim.mujoco_plant import MujocoPlant

    return MujocoPlant


def test_mujoco_actuators_joint_map_and_shaping(mj_model):
    plant = mj_model(ARM_MJCF, joints=["shoulder", "elbow"], armature=[0.01, 0.02], damping=0.3)
    assert plant.n_joints == 2 and plant.physics_dt == 0.0005  # the model's own timestep kept
    np.testing.assert_allclose(plant.torque_limits, [30.0, 10.0])  # gear × ctrlrange, in the arm's order
    np.testing.assert_allclose(plant.model.dof_armature[plant.dadr], [0.01, 0.02])
    np.testing.assert_allclose(plant.model.dof_damping[plant.dadr], [0.3, 0.3])
    plant.reset(np.array([0.2, 0.5]), np.zeros(2))
    target0 = plant.data.qpos[2]
    plant.advance(np.array([12.0, -4.0]), 0.001)
    np.testing.assert_allclose(plant.applied_torque, [12.0, -4.0], rtol=1e-12)  # inside the limits
    plant.advance(np.array([100.0, -100.0]), 0.001)
    np.testing.assert_allclose(plant.applied_torque, [30.0, -10.0], rtol=1e-12)  # clipped by ctrlrange
    assert plant.data.qpos[2] == target0  # the target's joint is left alone


def test_bad_joint_maps_are_one_line_errors(mj_model):
    with pytest.raises(ConfigError, match="free or ball|name the arm") as info:
        mj_model(ARM_MJCF.replace('type="slide"', 'type="ball"').replace(' axis="1 0 0"', ""))
    assert info.value.field == "solver.joints"
    with pytest.raises(ConfigError, match="no joint 'wrist'"):
        mj_model(ARM_MJCF, joints=["shoulder", "wrist"])
    with pytest.raises(ConfigError, match="not a motor"):
        mj_model(ARM_MJCF.replace('<motor joint="elbow" gear="5"', '<position joint="elbow" kp="5"'),
                 joints=["shoulder", "elbow"])


def test_a_user_mjcf_for_a_scenario_reports_saturation(tmp_path, mj_model):
    (tmp_path / "arm.xml").write_text(ARM_MJCF.replace('gear="5" ctrlrange="-2 2"', 'gear="1" ctrlrange="-2 2"'))
    d = {"name": "own_mjcf", "robot": {"model": "planar", "lengths": [0.5, 0.4], "masses": [2.0, 1.5],
                                        "com": [0.25, 0.2], "inertias": [0.04, 0.02]},
         "initial": {"q": [0.2, 0.9]},
         "reference": {"type": "circle", "center": "start", "offset": [-0.1, 0.0], "radius": 0.1, "omega": 3.0},
         "controller": {"K": 60.0, "networks": {"D": {"nodes": 3}, "C": {"nodes": 3}, "G": {"nodes": 3}}},
         "solver": {"plant": "mujoco", "mjcf": "arm.xml", "joints": ["shoulder", "elbow"], "t_final": 1.0}}
    (tmp_path / "c.toml").write_text("")  # a config file whose folder holds the MJCF
    from adaptarm.experiments.config import resolve_paths

    res = run_scenario(build_scenario(parse_config(resolve_paths(d, tmp_path))))
    assert res.ok and res.info["plant"] == "MujocoPlant"
    assert res.info["saturated_samples"] > 0  # a 2 N·m elbow motor cannot hold the arm up
    assert np.abs(res.tau[:, 1]).max() <= 2.0 + 1e-9
    d["solver"]["joints"] = ["shoulder"]
    with pytest.raises(ConfigError, match="names 1 joints") as info:
        run_scenario(build_scenario(parse_config(resolve_paths(d, tmp_path))))
    assert info.value.field == "solver.joints"


# ------------------------------------------------------------------ Gymnasium


def test_gymnasium_reacher_adaptive_beats_adaptation_off():
    """examples/gym_reacher.py (Reacher-v5 at its 50 Hz control rate): measured 4.7 mm against 11.9 mm
    rms over 10 s; over 6 s the adaptive error must be below 70 % of adaptation off."""
    pytest.importorskip("gymnasium")
    import importlib.util

    spec = importlib.util.spec_from_file_location("gr", ROOT / "examples" / "gym_reacher.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r = mod.main(6.0)
    on, off = r["adaptive"], r["adaptation_off"]
    assert on["status"] == off["status"] == "success" and on["control_dt"] == 0.02
    assert on["rms_error"] < 0.7 * off["rms_error"] and on["rms_error_second_half"] < 0.5 * off["rms_error_second_half"]


def test_gymnasium_bad_input_is_named():
    gym = pytest.importorskip("gymnasium")
    from adaptarm.sim import GymPlant

    env = gym.make("Reacher-v5")
    try:
        with pytest.raises(ConfigError, match="no joint 'joint7'") as info:
            GymPlant(env, joints=("joint0", "joint7"))
        assert info.value.field == "joints"
        with pytest.raises(ConfigError, match="no actuator"):
            GymPlant(env, joints=("target_x", "target_y"))
        plant = GymPlant(env, joints=("joint0", "joint1"))
        kin = PlanarKinematics((0.1, 0.11))
        ctl = aa.RBFTaskSpaceController(kin, *small_nets(2, 2))
        with pytest.raises(ConfigError, match="episode") as info:  # Reacher's time limit is 50 steps (1 s)
            simulate_sampled(plant, ctl, aa.Setpoint(tuple(kin.forward_kinematics(np.zeros(2)))), q0=np.zeros(2),
                             t_final=5.0)
        assert info.value.field == "solver.t_final"
        with pytest.raises(ConfigError, match="own period"):
            simulate_sampled(plant, ctl, aa.Setpoint((0.2, 0.0)), q0=np.zeros(2), t_final=0.5, control_dt=0.001)
    finally:
        env.close()


# ------------------------------------------------------------------ references and reach


def _two_link(reference, **solver):
    d = ge1997_config(2, t_final=1.0).model_dump(mode="json")
    d["reference"] = reference
    d["solver"].update(solver)
    return parse_config(d)


def test_references_relative_to_the_start():
    scn = build_scenario(_two_link({"type": "circle", "center": "start", "offset": [-0.2, 0.0], "radius": 0.2,
                                    "omega": 3.14}))
    x0 = scn.plant.forward_kinematics(scn.q0)
    np.testing.assert_allclose(scn.reference.evaluate(0.0)[0], x0, atol=1e-15)
    scn = build_scenario(_two_link({"type": "setpoint", "target": "start", "offset": [0.05, -0.05]}))
    np.testing.assert_allclose(scn.reference.evaluate(0.3)[0], x0 + [0.05, -0.05], atol=1e-15)
    with pytest.raises(ConfigError, match="offset") as info:
        build_scenario(_two_link({"type": "circle", "center": "start", "offset": [0.1], "radius": 0.1, "omega": 1.0}))
    assert info.value.field == "reference.offset"
    with pytest.raises(ConfigError, match='needs center = "start"'):
        build_scenario(_two_link({"type": "circle", "center": [1.0, 1.0], "offset": [0.1, 0.0], "radius": 0.1,
                                  "omega": 1.0}))


@pytest.mark.parametrize("ref,needle", [
    ({"type": "circle", "center": [1.5, 1.5], "radius": 0.5, "omega": 1.0}, "outside the arm's workspace"),
    ({"type": "circle", "center": [1.0, 1.0], "radius": 1.2, "omega": 1.0}, "outside the arm's workspace"),
    ({"type": "setpoint", "target": [0.0, 0.00005]}, "near a singularity"),  # q₂ → π: the hand at the base
])
def test_unreachable_references_are_refused_before_the_run(ref, needle):
    with pytest.raises(ConfigError, match=needle) as info:
        build_scenario(_two_link(ref))
    assert info.value.field == "reference"
    with pytest.raises(ConfigError, match=needle):  # the remembered verdict (sweeps) refuses again
        build_scenario(_two_link(ref))
    ref = dict(ref, check_reach=False)  # the explicit opt-out for studies that leave the workspace
    assert build_scenario(_two_link(ref)).reference is not None


def test_the_cli_names_an_unreachable_reference(tmp_path):
    import subprocess
    import sys

    text = (ROOT / "configs" / "ge1997_case2.toml").read_text().replace("center = [1.0, 1.0]", "center = [2.5, 1.0]")
    (tmp_path / "c.toml").write_text(text)
    r = subprocess.run([sys.executable, "-m", "adaptarm", "simulate", str(tmp_path / "c.toml"), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "reference: x_d(t=0 s)" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------------ kinematics only


def test_kinematics_protocol_and_a_controller_without_dynamics(rng):
    kin = PlanarKinematics((0.5, 0.4, 0.3), task="pose")
    arm = PlanarArm((0.5, 0.4, 0.3), (2.0, 1.5, 1.0), task="pose")
    assert isinstance(kin, Kinematics) and isinstance(arm, Kinematics)
    nets = small_nets(3, 3)
    a = aa.RBFTaskSpaceController(kin, *nets, K=5.0)
    b = aa.RBFTaskSpaceController(arm, *nets, K=5.0)
    w = rng.normal(size=a.n_weights)
    q, qd = rng.normal(size=3), rng.normal(size=3)
    ref = (np.array([0.6, 0.3, 0.2]), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(a.evaluate(0.0, q, qd, ref, w).tau, b.evaluate(0.0, q, qd, ref, w).tau)
    # finite differences: J is the derivative of x
    h = 1e-6
    Jfd = np.column_stack([(kin.forward_kinematics(q + h * e) - kin.forward_kinematics(q - h * e)) / (2 * h)
                           for e in np.eye(3)])
    np.testing.assert_allclose(kin.jacobian(q), Jfd, atol=1e-8)
    # a URDF without inertial data gives kinematics too
    from adaptarm.robots import urdf_kinematics

    bare = "\n".join(ln for ln in planar_urdf(PlanarArm((0.5, 0.4), (1.0, 1.0))).splitlines()
                     if "inertia" not in ln and "mass" not in ln)
    uk = urdf_kinematics(bare, task="planar")
    assert uk.frame == "tip"
    np.testing.assert_allclose(uk.forward_kinematics(np.array([0.2, 0.3])),
                               PlanarKinematics((0.5, 0.4)).forward_kinematics(np.array([0.2, 0.3])), atol=1e-14)


def test_reacher_kinematics_match_the_env(rng):
    gym = pytest.importorskip("gymnasium")
    import mujoco

    env = gym.make("Reacher-v5")
    try:
        env.reset(seed=1)
        u = env.unwrapped
        kin = PlanarKinematics((0.1, 0.11))
        for _ in range(3):
            q = rng.uniform(-2.5, 2.5, 2)
            qpos = u.data.qpos.copy()
            qpos[:2] = q
            u.set_state(qpos, np.zeros_like(u.data.qvel))
            tip = u.data.body("fingertip").xpos[:2] - u.data.body("body0").xpos[:2]
            np.testing.assert_allclose(kin.forward_kinematics(q), tip, atol=1e-12)
        assert mujoco is not None
    finally:
        env.close()


def test_sampled_mode_feeds_the_velocity_noise_and_applies_a_payload_at_its_sample():
    """Two behaviours no other test pinned (mutants survived): the q̇ sensor noise reaches the
    controller in sampled mode, and a payload event takes effect at its own sample, not one period
    later (the plant's dynamics change from that period on)."""
    from adaptarm.sim import PayloadChange, simulate
    from adaptarm.sim.faults import Faults

    scn = build_scenario(ge1997_config(2, t_final=0.05))
    kw = dict(q0=scn.q0, t_final=0.05, mode="sampled", control_dt=1e-3, backend="numpy")
    clean = simulate(scn.plant, scn.controller, scn.reference, **kw)
    noisy = simulate(scn.plant, scn.controller, scn.reference, faults=Faults(noise_qd=0.01, seed=3), **kw)
    assert np.abs(noisy.Fx[0] - clean.Fx[0]).max() > 1e-4  # the first sample already sees δq̇
    np.testing.assert_array_equal(noisy.q[0], clean.q[0])  # the true state is recorded, not the reading
    ev = simulate(scn.plant, scn.controller, scn.reference, events=[PayloadChange(0.02, 3.0)], **kw)
    k = int(np.argmin(np.abs(ev.t - 0.02)))
    assert ev.t[k] == pytest.approx(0.02) and ev.payload[k] == 3.0 and ev.payload[k - 1] == 0.0
    # the state one period after the event already differs from the run without it (3 kg pulls down)
    np.testing.assert_array_equal(ev.q[k], clean.q[k])
    assert np.abs(ev.q[k + 1] - clean.q[k + 1]).max() > 1e-9


@pytest.mark.parametrize("name", ["baxter", "tiago_dual"])
def test_a_robot_with_several_arms_asks_for_its_frame(name):
    """Two arms (or an arm and a head) are several long chains: the default-frame walk stops at the
    branch and asks for robot.frame, naming candidates (a looser rule once loaded Baxter at its
    torso with 19 joints: a surviving mutant)."""
    with pytest.raises(ConfigError, match="branches into several chains") as info:
        PinocchioRobot.from_example(name)
    assert info.value.field == "robot.frame" and "name the end-effector frame" in str(info.value)
