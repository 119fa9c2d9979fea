"""The compiled spatial chain (compiled/chain_spatial.py) against Pinocchio on every registry arm.

At random q, q̇, τ: the task position and Jacobian against the robot's own (Pinocchio's frame
kinematics), the mass matrix against CRBA, C q̇ + G against RNEA, G against the generalized gravity,
q̈ against ABA — all to 1e-10 relative to the larger of 1 and the reference's size (the algorithms
differ, so only round-off separates them). J̇: the position rows against Pinocchio's frame Jacobian
time variation to 1e-10; the pose task's rotation rows (d/dt of Jlog3 · R_fᵀ J_ω, which Pinocchio
does not give) against a fourth-order central difference of the compiled J along q̇ to 1e-7 (its
truncation error is about h⁴ = 1e-12 of the fifth derivative, its round-off 1e-13).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import chain_quantities

pin = pytest.importorskip("pinocchio")

from adaptarm.compiled import chain_spatial as cs  # noqa: E402
from adaptarm.errors import AdaptarmError  # noqa: E402
from adaptarm.robots.pinocchio_robot import PinocchioRobot  # noqa: E402
from adaptarm.robots.registry import arm_names  # noqa: E402

TOL = 1e-10


def work(n):
    return cs.work_arrays(n)


def compiled_all(ch, q, qd, tau):
    n = q.size
    cw = work(n)
    x, J, Jd, D, h, G = chain_quantities(ch, q, qd)
    qdd, L, DD, hh = np.zeros(n), np.zeros((n, n)), np.zeros((n, n)), np.zeros(n)
    if not cs.spatial_forward_dynamics(ch, q, qd, tau, cw, DD, L, hh, qdd):
        qdd[:] = np.nan  # D not positive definite (massless links): no q̈, as Pinocchio's ABA gives NaN
    return x, J, Jd, D, h, G, qdd


def task_jacobian(ch, q):
    n, m = q.size, {0: 2, 1: 3, 2: 6}[int(ch.fpar[1])]
    cw, x, J = work(n), np.zeros(m), np.zeros((m, n))
    cs.spatial_forward(ch, q, np.zeros(n), cw)
    cs.spatial_task(ch, q, cw, x, J)
    return J


def close(a, b, tol=TOL):
    return float(np.abs(a - b).max()) <= tol * max(1.0, float(np.abs(b).max()))


def _robots():
    out = []
    for name in arm_names():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = PinocchioRobot.from_example(name, task="pose")
        except AdaptarmError:  # several chains and no frame named: the registry's business (docs/robots.md)
            continue
        out.append(r)
    return out


@pytest.fixture(scope="module")
def registry():
    return _robots()


def test_every_registry_arm_that_loads_matches_pinocchio(registry):
    rng = np.random.default_rng(2024)
    compiled, refused = [], {}
    for r in registry:
        ch, why = cs.from_robot(r)
        if ch is None:
            refused[r.name] = why
            continue
        n, model, data = r.n_joints, r.model, r.data
        for _ in range(3):
            q, qd, tau = rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-5, 5, n)
            x, J, Jd, D, h, G, qdd = compiled_all(ch, q, qd, tau)
            assert close(x, r.forward_kinematics(q)) and close(J, r.jacobian(q)), r.name
            assert close(D, r.mass_matrix(q)), r.name
            assert close(h, pin.rnea(model, data, q, qd, np.zeros(n))), r.name
            assert close(G, r.gravity(q)), r.name
            ref = r.forward_dynamics(q, qd, tau)
            if np.all(np.isfinite(ref)):
                assert close(qdd, ref), r.name
            else:  # a massless link (bravo7_gripper's jaws): D singular on both sides
                assert np.isnan(qdd).all() and np.linalg.eigvalsh(D)[0] < 1e-12, r.name
            pin.computeJointJacobiansTimeVariation(model, data, q, qd)
            pin.updateFramePlacements(model, data)
            dJ = pin.getFrameJacobianTimeVariation(model, data, r.fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            assert close(Jd[:3], dJ[:3]), r.name
            hs = 1e-3
            fd = (-task_jacobian(ch, q + 2 * hs * qd) + 8 * task_jacobian(ch, q + hs * qd)
                  - 8 * task_jacobian(ch, q - hs * qd) + task_jacobian(ch, q - 2 * hs * qd)) / (12 * hs)
            assert close(Jd[3:], fd[3:], 1e-7), r.name
        compiled.append(r.name)
    # the arms the compiled chain covers, and why the rest are not (a frame on the base)
    assert len(compiled) >= 25 and {"ur5", "panda", "kinova", "xarm7", "z1", "so100"} <= set(compiled), compiled
    assert all("base" in why for why in refused.values()), refused


def test_planar_and_position_tasks_and_a_payload_and_locked_joints():
    rng = np.random.default_rng(5)
    cases = [PinocchioRobot.from_example("ur5", task="position", payload=1.3),
             PinocchioRobot.from_example("panda", task="position", lock={"panda_finger_joint1": 0.01,
                                                                           "panda_finger_joint2": 0.01,
                                                                           "panda_joint7": 0.3}),
             PinocchioRobot.from_example("double_pendulum", task="planar")]
    for r in cases:
        ch, why = cs.from_robot(r)
        assert ch is not None, why
        n = r.n_joints
        q, qd, tau = rng.uniform(-2, 2, n), rng.uniform(-1, 1, n), rng.uniform(-3, 3, n)
        x, J, _, D, h, G, qdd = compiled_all(ch, q, qd, tau)
        assert x.size == r.task_dim and close(x, r.forward_kinematics(q)) and close(J, r.jacobian(q))
        assert close(D, r.mass_matrix(q)) and close(G, r.gravity(q)) and close(qdd, r.forward_dynamics(q, qd, tau))


def test_log3_matches_pinocchio_up_to_a_half_turn():
    """The rotation vector of the pose task, including rotations within 1e-9 of θ = π."""
    rng = np.random.default_rng(11)
    r = np.zeros(3)
    for k in range(400):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        th = np.pi - 10.0 ** rng.uniform(-9, 0) if k % 2 else rng.uniform(0, np.pi)
        R = pin.exp3(th * axis)
        cs.log3(np.ascontiguousarray(R), r)
        ref = pin.log3(R)
        # at θ → π the vector and its negative are the same rotation: compare the rotations as well
        assert np.abs(pin.exp3(r) - R).max() < 1e-12
        if th < np.pi - 1e-6:
            np.testing.assert_allclose(r, ref, atol=1e-10)


def test_a_non_chain_joint_is_refused_with_its_reason():
    """A free-flyer or spherical joint has more than one configuration coordinate: no compiled form."""
    from types import SimpleNamespace

    model = pin.buildSampleModelHumanoidRandom()
    ch, why = cs.from_robot(SimpleNamespace(model=model, fid=1, task="position", R0=np.eye(3)))
    assert ch is None and "more than one configuration coordinate" in why


def test_coriolis_matrix_is_pinocchios_and_makes_ddot_minus_2c_skew(registry):
    """The Christoffel C against Pinocchio's computeCoriolisMatrix to 1e-10, and Ḋ − 2C skew-symmetric
    (Ḋ by a central difference of D along q̇, h = 1e-6: error ~1e-10 of ‖D‖)."""
    rng = np.random.default_rng(3)
    names = {"ur5", "panda", "kinova", "z1", "so100", "xarm7", "bravo7_gripper"}
    for r in [r for r in registry if r.name in names]:
        ch, _ = cs.from_robot(r)
        n = r.n_joints
        q, qd = rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n)
        cw = cs.work_arrays(n)
        C, dD = np.zeros((n, n)), np.zeros((n, n, n))
        cs.spatial_forward(ch, q, qd, cw)
        cs.spatial_coriolis_matrix(ch, q, qd, cw, dD, C)
        assert close(C, r.coriolis_matrix(q, qd)), r.name
        h = 1e-6
        Ddot = (r.mass_matrix(q + h * qd) - r.mass_matrix(q - h * qd)) / (2 * h)
        S = Ddot - 2 * C
        assert np.abs(S + S.T).max() <= 1e-8 * max(1.0, np.abs(Ddot).max()), r.name


def test_continuous_loop_of_a_urdf_arm_is_compiled_and_pinned_to_numpy():
    """The paper's co-simulation of the UR5 (6-D pose task) on the project's own plant, a payload
    added mid-run, runs as one compiled kernel (plant, law, adaptation, RK4, recording with the
    task-space analysis) and equals the numpy path: every signal to 1e-9 of its own scale, except
    ‖C_x‖ (the numpy path takes J̇ from a central difference, h = 1e-6: ~1e-6 relative) and cond J
    (the compiled Jacobi SVD stops at its own tolerance: ~1e-9 relative)."""
    from pathlib import Path

    from adaptarm.experiments import build_scenario, load_config, replace_fields, run_scenario

    cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "ur5_circle.toml")
    cfg = replace_fields(cfg, {"solver.plant": "internal", "solver.mode": "continuous", "solver.t_final": 0.3,
                               "events": [{"t": 0.15, "payload": 2.0}]})
    runs = {b: run_scenario(build_scenario(replace_fields(cfg, {"solver.backend": b}))) for b in ("numba", "numpy")}
    a, b = runs["numba"], runs["numpy"]
    assert a.ok and b.ok and a.info["backend"] == "numba" and b.info["backend"] == "numpy"
    assert a.events == b.events and len(a.events) == 1
    np.testing.assert_array_equal(a.t, b.t)
    assert a.signals["payload"][-1] == 2.0 and a.signals["payload"][0] == 0.0
    for k in a.signals:
        x, y = a.signals[k], b.signals[k]
        assert np.array_equal(np.isnan(x), np.isnan(y)), k
        if np.any(np.isfinite(y)):
            rel = {"Cx_norm": 1e-5, "Cx_err": 1e-5, "Cxv_norm": 1e-5, "Cxv_err": 1e-5, "cond_J": 1e-8}.get(k, 1e-9)
            assert np.nanmax(np.abs(x - y)) <= rel * max(1.0, float(np.nanmax(np.abs(y)))), k
    np.testing.assert_allclose(a.final_state, b.final_state, rtol=1e-9, atol=1e-9)
