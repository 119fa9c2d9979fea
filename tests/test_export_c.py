"""The C99 export of the paper's controller (`adaptarm export`): compiled with the system C compiler
(-std=c99 -pedantic -Wall -Wextra -Werror), pinned to the Python real-time step over a whole run, and
the paper's Case 2 run entirely in C (examples/c/ge1997_case2.c) against the Python study.

Tolerance: the C code mirrors the kernels' order of operations, but libm's exp and the compiler's
contractions differ from numba's by an ulp here and there; over 2000 steps the torques agree to
1e-12 relative (1e-12 N·m absolute near zero), the final weights likewise.
"""

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from adaptarm.cli import main
from adaptarm.controllers import RealtimeStepper
from adaptarm.controllers.export_c import export_c
from adaptarm.errors import ConfigError
from adaptarm.experiments import build_scenario, load_config, replace_fields, run_scenario

ROOT = Path(__file__).resolve().parents[1]
CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")
FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror"]


def _library(ctl, tmp_path, dt=1e-3):
    h, c = export_c(ctl, tmp_path, dt)
    lib = tmp_path / "libctl.so"
    subprocess.run([CC, *FLAGS, "-shared", "-fPIC", str(c), "-o", str(lib), "-lm"], check=True, capture_output=True)
    return ctypes.CDLL(str(lib))


def _arr(a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a, a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _pin(scn, tmp_path, steps=2000, planar=True, backend="numpy"):
    """Drive the C step and the Python step (the numpy path, or ``backend``) with the same recorded states
    and references."""
    ctl = scn.controller
    lib = _library(ctl, tmp_path)
    ns = ctl.init_state().size
    state = (ctypes.c_double * ns)()
    lib.adaptarm_init(state)
    np.testing.assert_array_equal(np.array(state[:]), ctl.init_state())
    py = RealtimeStepper(ctl, dt=1e-3, backend=backend)
    res = run_scenario(build_scenario(replace_fields(scn.config, {"solver.t_final": steps * 1e-3})))
    tau_c = np.zeros(ctl.n)
    _, tp = _arr(tau_c)
    worst = 0.0
    for i in range(min(steps, res.t.size)):
        q, qd = res.q[i], res.qd[i]
        ref = scn.reference.evaluate(float(res.t[i]))
        tau_p = py.step(q, qd, ref)
        qa, qp = _arr(q)
        qda, qdp = _arr(qd)
        refs = [_arr(r) for r in ref]
        if planar:
            lib.adaptarm_step(state, qp, qdp, refs[0][1], refs[1][1], refs[2][1], tp)
        else:
            x, J = ctl.kinematics.forward_kinematics(q), ctl.kinematics.jacobian(q)
            xa, xp = _arr(x)
            Ja, Jp = _arr(J)
            lib.adaptarm_step_xj(state, qp, qdp, xp, Jp, refs[0][1], refs[1][1], refs[2][1], tp)
        np.testing.assert_allclose(tau_c, tau_p, rtol=1e-12, atol=1e-12, err_msg=f"step {i}")
        worst = max(worst, float(np.max(np.abs(tau_c - tau_p))))
    np.testing.assert_allclose(np.array(state[:]), py.weights, rtol=1e-12, atol=1e-12)
    return worst


def test_two_link_paper_controller_pinned(tmp_path):
    scn = build_scenario(load_config(ROOT / "configs" / "ge1997_case2.toml"))
    _pin(scn, tmp_path)


def test_planar_three_link_pose_with_robust_terms_pinned(tmp_path):
    cfg = replace_fields(load_config(ROOT / "configs" / "planar3_circle.toml"),
                         {"controller.ks": 0.5, "controller.switching": "sat", "controller.boundary_layer": 0.05,
                          "controller.e_mod": 0.05, "controller.projection_radius": 40.0,
                          "controller.saturation": "conditional", "controller.tau_limits": 20.0})
    _pin(build_scenario(cfg), tmp_path, steps=1500)


@pytest.mark.parametrize("switching,layer", [("tanh", 0.05), ("sign", 0.0)])
def test_every_switching_function_pinned(tmp_path, switching, layer):
    """k_s·tanh(r/φ) and k_s·sgn(r) in C (the "sat" form is pinned above): 400 steps of the paper's study."""
    cfg = replace_fields(load_config(ROOT / "configs" / "ge1997_case2.toml"),
                         {"controller.ks": 2.0, "controller.switching": switching, "controller.boundary_layer": layer})
    _pin(build_scenario(cfg), tmp_path, steps=400)


def test_augmented_saturation_pinned(tmp_path):
    cfg = replace_fields(load_config(ROOT / "configs" / "ge1997_case2.toml"),
                         {"controller.saturation": "augmented", "controller.tau_limits": 25.0,
                          "controller.sigma_mod": 0.01, "controller.dead_zone": 1e-4})
    _pin(build_scenario(cfg), tmp_path, steps=1500)


def test_ur5_and_redundant_panda_with_caller_kinematics_pinned(tmp_path):
    pytest.importorskip("pinocchio")
    for name in ("ur5_circle", "panda_circle"):
        scn = build_scenario(replace_fields(load_config(ROOT / "configs" / f"{name}.toml"),
                                            {"solver.plant": "internal", "solver.mode": "sampled"}))
        _pin(scn, tmp_path / name, steps=300, planar=False)


def _kinematics_pinned(lib, arm, rng, samples=200):
    """The exported ``adaptarm_kinematics`` against the arm's own x and J at ``samples`` random q, to 1e-12 (1e-10
    within 0.15 rad of a half turn, where log3 is ill-conditioned)."""
    n, m = arm.n_joints, arm.task_dim
    x, xp = _arr(np.zeros(m))
    J, Jp = _arr(np.zeros((m, n)))
    for _ in range(samples):
        q = rng.uniform(-2.5, 2.5, n)
        qa, qp = _arr(q)
        lib.adaptarm_kinematics(qp, xp, Jp)
        ref = arm.forward_kinematics(q)
        tol = 1e-10 if m == 6 and np.linalg.norm(ref[3:]) > np.pi - 0.15 else 1e-12
        np.testing.assert_allclose(x, ref, rtol=0, atol=tol)
        np.testing.assert_allclose(J, arm.jacobian(q), rtol=0, atol=tol)


@pytest.mark.parametrize("robot,task,lock", [("ur5", "pose", None), ("ur5", "position", None),
                                             ("panda", "pose", {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}),
                                             ("ur10", "position", {"wrist_3_joint": 0.3})])
def test_urdf_serial_chain_kinematics_in_c(tmp_path, robot, task, lock):
    """A URDF arm's x and J in C (``adaptarm_kinematics``: poses, axes, the task frame, log3/Jlog3 for a
    pose task) equal the robot model's (Pinocchio) at 200 random q, to 1e-12 — UR5 pose and position,
    the 7-joint Panda (fingers locked), a UR10 with a locked wrist (position). Within 0.15 rad of a half turn the
    orientation error's log is ill-conditioned (its derivative grows like 1/(π − θ)) and two correct
    implementations part by up to ~1e-11 there: 1e-10 for those samples."""
    pytest.importorskip("pinocchio")
    from adaptarm.controllers import RBFTaskSpaceController
    from adaptarm.rbf import make_network
    from adaptarm.robots.pinocchio_robot import PinocchioRobot

    arm = PinocchioRobot.from_example(robot, task=task, lock=lock)
    n, m = arm.n_joints, arm.task_dim
    rng = np.random.default_rng(1)
    if task == "pose":
        arm = arm.with_orientation_reference(arm._rotation(rng.uniform(-1, 1, n)))
    nets = (make_network(m, m, n, nodes=2), make_network(m, m, 2 * n, nodes=2), make_network(m, 1, n, nodes=2))
    _kinematics_pinned(_library(RBFTaskSpaceController(arm, *nets), tmp_path), arm, rng)


@pytest.mark.parametrize("task", ["planar", "position"])
def test_mjcf_arm_kinematics_in_c(tmp_path, task):
    """An MJCF arm's x and J in C (its chain read from the MuJoCo model, the held wrist folded in) equal MuJoCo's own
    (``MujocoArm``: mj_kinematics, mj_jac) at 200 random q, to 1e-12 (1e-10 within 0.15 rad of a half turn, as
    above); and its whole sample in C against the compiled step along a run of configs/arm3_circle.toml."""
    pytest.importorskip("mujoco")
    from adaptarm.controllers import RBFTaskSpaceController
    from adaptarm.rbf import make_network
    from adaptarm.robots.mjcf import MujocoArm

    arm = MujocoArm.from_file(ROOT / "configs" / "data" / "arm3.xml", "tip", joints=["yaw", "shoulder", "elbow"],
                              hold={"wrist": 0.3}, task=task)
    n, m = arm.n_joints, arm.task_dim
    nets = (make_network(m, m, n, nodes=2), make_network(m, m, 2 * n, nodes=2), make_network(m, 1, n, nodes=2))
    _kinematics_pinned(_library(RBFTaskSpaceController(arm, *nets), tmp_path / "kin"), arm, np.random.default_rng(2))
    if task == "position":
        scn = build_scenario(load_config(ROOT / "configs" / "arm3_circle.toml"))
        _pin(scn, tmp_path / "run", steps=300, planar=True, backend="numba")


def test_ur5_whole_sample_in_c_pinned(tmp_path):
    """``adaptarm_step`` of the UR5 pose controller, kinematics inside the C code, against the compiled
    Python real-time step (its spatial chain) along a recorded run, to 1e-12. (Against the numpy path the
    torques part by ~1e-10: Pinocchio's Jlog3 leaves out its second-order term at small angles — 1.3e-9
    in J at θ = 1.2e-4 rad, where the series I + ½[r]× + (1/12 + θ²/720)[r]×² of the compiled chain and
    the C code is exact to round-off.)"""
    pytest.importorskip("pinocchio")
    scn = build_scenario(replace_fields(load_config(ROOT / "configs" / "ur5_circle.toml"),
                                        {"solver.plant": "internal", "solver.mode": "sampled"}))
    _pin(scn, tmp_path, steps=300, planar=True, backend="numba")


def test_case2_entirely_in_c(tmp_path):
    """examples/c/ge1997_case2.c: the exported law, the paper's 2-link plant (eq. 6.1) and RK4 in C,
    payload 0.5 kg at 4 s; its rms errors against the Python study's to 1e-9 m."""
    import json

    out = tmp_path / "exp"
    assert main(["export", str(ROOT / "configs" / "ge1997_case2.toml"), "--out", str(out)]) == 0
    exe = tmp_path / "case2"
    subprocess.run([CC, *FLAGS, "-I", str(out), str(ROOT / "examples" / "c" / "ge1997_case2.c"),
                    str(out / "adaptarm_controller.c"), "-o", str(exe), "-lm"], check=True, capture_output=True)
    got = json.loads(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout)
    from adaptarm.results import tracking_metrics

    res = run_scenario(build_scenario(replace_fields(load_config(ROOT / "configs" / "ge1997_case2.toml"),
                                                     {"solver.backend": "numpy"})))
    m = tracking_metrics(res, [(0.0, 4.0), (4.0, 10.0)])
    for key in ("rms_error", "rms_error_0_4", "rms_error_4_10", "final_error"):
        assert got[key] == pytest.approx(m[key], abs=1e-9), key


def test_export_refusals(tmp_path, capsys):
    """What the C code cannot represent is refused in one line, naming the field: another controller
    type, full-block adaptation gains, a projector with the model's inertia."""
    from adaptarm.controllers import NullSpace, RBFTaskSpaceController
    from adaptarm.rbf import make_network
    from adaptarm.robots import PlanarArm

    cfg = tmp_path / "pd.toml"
    text = (ROOT / "configs" / "ge1997_case2.toml").read_text()
    cfg.write_text(text[: text.index("[controller]")] + '[controller]\ntype = "pd"\nK = 10.0\n')
    assert main(["export", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("adaptarm: error: controller: only the paper's controller"), err
    arm = PlanarArm((0.5, 0.4, 0.3), (1.0, 1.0, 1.0), task="position")
    nets = (make_network(2, 2, 3, nodes=2), make_network(2, 2, 6, nodes=2), make_network(2, 1, 3, nodes=2))
    m = nets[0].layout.row_length(0)
    block = RBFTaskSpaceController(arm, *nets, Gamma=[0.02 * np.eye(m)] * 2)
    with pytest.raises(ConfigError, match="controller.Gamma/Q/N: full-block"):
        export_c(block, tmp_path, 1e-3)
    model_inertia = RBFTaskSpaceController(arm, *nets, null_space=NullSpace(3, np.zeros(3), projector="dynamic",
                                                                            inertia=arm.mass_matrix))
    with pytest.raises(ConfigError, match="controller.null_space.inertia"):
        export_c(model_inertia, tmp_path, 1e-3)
    capsys.readouterr()
    assert main(["export", str(ROOT / "configs" / "ge1997_case2.toml"), "--out", str(tmp_path / "f"), "--set",
                 'controller.constraints={kind = "funnel", rho_0 = 0.3, rho_inf = 0.01}']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["adaptarm: error: controller.constraints: a task-error funnel (the compiled kernels carry it): the C"
                   " export does not carry it yet"], err
    assert main(["export", str(ROOT / "configs" / "ge1997_case2.toml"), "--out", str(tmp_path / "p"),
                 "--dt", "0"]) == 2
