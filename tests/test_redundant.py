"""Redundant arms (n joints, an m-D task, n > m): the operational-space quantities (Λ, C_x, G_x with
the dynamically consistent inverse), the null-space projectors, and the controllers with a posture task.

Tolerances: identities that are exact in exact arithmetic are checked to 1e-9 (round-off of a few
small solves); the skew-symmetry of Ḋ_x − 2C_x uses a central difference of step 1e-6 (error
O(h²) ≈ 1e-12 times the third derivative, plus round-off ε/h ≈ 1e-10), so 1e-6 relative.
"""

import numpy as np
import pytest

from adaptarm.controllers import ComputedTorque, NullSpace, RBFTaskSpaceController, TaskSpacePD
from adaptarm.errors import ConfigError, SingularityError
from adaptarm.experiments import build_scenario, parse_config
from adaptarm.rbf import make_network
from adaptarm.references import Circle
from adaptarm.robots import PlanarArm
from adaptarm.sim import simulate
from adaptarm.taskspace import task_force, task_space_dynamics

ARM = PlanarArm((0.5, 0.4, 0.3), (2.0, 1.5, 1.0), payload=0.3, task="position")  # 3 joints, 2-D task
Q0 = np.array([0.3, 0.9, 0.6])


def _states(rng, count=5):
    out = []
    while len(out) < count:
        q = rng.uniform(-np.pi, np.pi, 3)
        if np.linalg.cond(ARM.jacobian(q)) < 20:
            out.append((q, rng.normal(size=3)))
    return out


def test_operational_space_quantities(rng):
    """Λ = (J D⁻¹ Jᵀ)⁻¹ = J̄ᵀ D J̄ and F_x = J̄ᵀτ, with J̄ = D⁻¹JᵀΛ a right inverse of J."""
    for q, qd in _states(rng):
        J, D = ARM.jacobian(q), ARM.mass_matrix(q)
        ts = task_space_dynamics(ARM, q, qd)
        Lam = np.linalg.inv(J @ np.linalg.solve(D, J.T))
        np.testing.assert_allclose(ts.Dx, Lam, rtol=1e-10)
        Jbar = np.linalg.solve(D, J.T) @ Lam
        np.testing.assert_allclose(J @ Jbar, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(ts.Gx, Jbar.T @ ARM.gravity(q), rtol=1e-10)
        tau = rng.normal(size=3)
        np.testing.assert_allclose(task_force(ARM, q, tau), Jbar.T @ tau, rtol=1e-10)
        assert np.all(np.linalg.eigvalsh(ts.Dx) > 0)


def test_task_space_equation_of_motion_without_self_motion(rng):
    """Λẍ + C_xẋ + G_x = J̄ᵀτ exactly when the joint velocity has no null-space part (q̇ = J̄ẋ)."""
    for q, v in _states(rng):
        J, D = ARM.jacobian(q), ARM.mass_matrix(q)
        Jbar = np.linalg.solve(D, J.T) @ np.linalg.inv(J @ np.linalg.solve(D, J.T))
        qd = Jbar @ (J @ v)  # no self-motion
        tau = rng.normal(size=3) * 5
        qdd = ARM.forward_dynamics(q, qd, tau)
        xdot, xdd = J @ qd, J @ qdd + ARM.jacobian_dot(q, qd) @ qd
        ts = task_space_dynamics(ARM, q, qd)
        np.testing.assert_allclose(ts.Dx @ xdd + ts.Cx @ xdot + ts.Gx, task_force(ARM, q, tau), rtol=1e-8, atol=1e-9)


def test_skew_symmetry_of_the_projected_dynamics(rng):
    """Ḋ_x − 2C_x is skew-symmetric for the redundant arm too (the task block of the full skew matrix)."""
    h = 1e-6
    for q, qd in _states(rng):
        Dx_dot = (task_space_dynamics(ARM, q + h * qd, qd).Dx - task_space_dynamics(ARM, q - h * qd, qd).Dx) / (2 * h)
        S = Dx_dot - 2 * task_space_dynamics(ARM, q, qd).Cx
        assert np.abs(S + S.T).max() <= 1e-6 * max(1.0, np.abs(S).max())


def test_projectors(rng):
    """Kinematic: J Nᵀτ₀ = 0 (the posture torque is orthogonal to the task rows). Dynamic with the true
    inertia: J D⁻¹ Nᵀτ₀ = 0 (no task acceleration at all). Both leave τ₀ in the null space unchanged."""
    for q, qd in _states(rng):
        J, D = ARM.jacobian(q), ARM.mass_matrix(q)
        kin = NullSpace(3, Q0, projector="kinematic")
        dyn = NullSpace(3, Q0, projector="dynamic", inertia=ARM.mass_matrix)
        t0 = rng.normal(size=3)
        np.testing.assert_allclose(J @ kin.project(q, J, t0), 0.0, atol=1e-12)
        np.testing.assert_allclose(J @ np.linalg.solve(D, dyn.project(q, J, t0)), 0.0, atol=1e-12)
        for ns in (kin, dyn):  # a projector: applying it twice changes nothing
            once = ns.project(q, J, t0)
            np.testing.assert_allclose(ns.project(q, J, once), once, atol=1e-12)
        np.testing.assert_allclose(kin.posture_torque(q, qd), -10.0 * (q - Q0) - 2.0 * qd)


def _rbf(n, m, **kw):
    return RBFTaskSpaceController(ARM.with_payload(0.0), make_network(m, m, n, nodes=20, sigma2=4.0),
                                  make_network(m, m, 2 * n, nodes=20, sigma2=4.0),
                                  make_network(m, 1, n, nodes=20, sigma2=4.0), **kw)


def _run(ctl, t_final=6.0, offset=(-0.05, 0.0)):
    ref = Circle(center=ARM.forward_kinematics(Q0) + offset, radius=0.05, omega=2.0)
    # the compiled path where the controller has a compiled form (pinned to numpy by
    # test_compiled_redundant_loop_equals_numpy); the dynamic projector and the baselines run on numpy
    return simulate(ARM, ctl, ref, q0=Q0, t_final=t_final, dt=1e-3)


@pytest.mark.parametrize("projector", ["kinematic", "dynamic"])
def test_redundant_adaptive_run_converges_and_self_motion_stays_bounded(projector):
    """The paper's controller on the 3-joint arm with a 2-D task: the tracking error falls to a small
    fraction of adaptation off, and with the posture task the joints stay near the rest posture."""
    ns = NullSpace(3, Q0, stiffness=5.0, damping=3.0, projector=projector,
                   inertia=ARM.with_payload(0.0).mass_matrix if projector == "dynamic" else None)
    kw = dict(K=60.0, Lambda=10.0, Gamma=5.0, Q=5.0, N=200.0, null_space=ns)
    on, off = _run(_rbf(3, 2, **kw)), _run(_rbf(3, 2, adapt=False, **kw))
    late = on.t > 3.0
    e_on = np.sqrt(np.mean(np.sum(on.e[late] ** 2, axis=1)))
    e_off = np.sqrt(np.mean(np.sum(off.e[late] ** 2, axis=1)))
    assert on.status == "success" and e_on < 0.3 * e_off, (e_on, e_off)
    assert np.abs(on.q - Q0).max() < 1.0  # bounded self-motion
    assert np.abs(on.qd[late]).max() < 3.0


def test_without_posture_task_the_self_motion_is_undamped():
    """The same run without the null-space term (τ = JᵀF_x only) drifts further from the rest posture:
    the damping of the posture task is what bounds the self-motion."""
    kw = dict(K=60.0, Lambda=10.0, Gamma=5.0, Q=5.0, N=200.0)
    free = _run(_rbf(3, 2, **kw))
    held = _run(_rbf(3, 2, null_space=NullSpace(3, Q0, stiffness=5.0, damping=3.0), **kw))
    assert np.abs(held.q - Q0).max() < np.abs(free.q - Q0).max()


def test_redundant_baselines():
    """Task-space PD tracks with a posture term; computed torque with the exact model obeys
    ë + K_d ė + K_p e = 0 (error below 1e-6 after 3 s from a 5 cm start offset)."""
    ns = NullSpace(3, Q0, stiffness=5.0, damping=3.0)
    pd = _run(TaskSpacePD(ARM.with_payload(0.0), K=60.0, Lambda=10.0, null_space=ns), t_final=3.0)
    assert pd.status == "success" and np.abs(pd.q - Q0).max() < 1.0
    ct = _run(ComputedTorque(ARM, Kp=100.0, Kd=20.0, null_space=ns), t_final=3.0, offset=(0.0, 0.0))
    assert np.linalg.norm(ct.e[0]) > 0.04
    assert np.abs(ct.e[ct.t > 2.9]).max() < 1e-6


def test_bad_null_space_inputs():
    with pytest.raises(ConfigError, match="controller.null_space.posture.*expected 3"):
        NullSpace(3, [0.0, 0.0])
    with pytest.raises(ConfigError, match="controller.null_space.inertia.*singular"):
        NullSpace(3, Q0, projector="dynamic", inertia=[1.0, 0.0, 1.0])
    with pytest.raises(ConfigError, match="controller.null_space.inertia.*singular"):
        NullSpace(3, Q0, projector="dynamic", inertia=lambda q: np.diag([1.0, 1.0, 0.0])).check_inertia_at(Q0)
    with pytest.raises(ConfigError, match="controller.null_space.projector"):
        NullSpace(3, Q0, projector="pseudo")
    with pytest.raises(ConfigError, match="controller.null_space.damping"):
        NullSpace(3, Q0, damping=[1.0, -1.0, 0.0])
    wide = PlanarArm((1.0,), (1.0,), task="position")  # 2-D task on 1 joint
    with pytest.raises(ConfigError, match="robot.task.*only 1 joints"):
        TaskSpacePD(wide)
    with pytest.raises(SingularityError, match="at least as many joints"):
        task_space_dynamics(wide, np.zeros(1), np.zeros(1))


PANDA = {"name": "panda7", "robot": {"model": "urdf", "name": "panda", "task": "position",
                                     "lock": {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}},
         "initial": {"q": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]},
         "reference": {"type": "circle", "center": "start", "radius": 0.04, "omega": 1.0},
         "controller": {"networks": {"D": {"nodes": 2}, "C": {"nodes": 2}, "G": {"nodes": 2}}}}


def _panda(**controller):
    import copy

    pytest.importorskip("pinocchio")
    cfg = copy.deepcopy(PANDA)
    cfg["controller"].update(controller)
    return cfg


def test_config_null_space_defaults_and_errors():
    scn = build_scenario(parse_config(_panda()))
    ns = scn.controller.null_space
    assert ns.projector == "kinematic" and np.allclose(ns.posture, scn.q0)  # default posture: the start
    scn = build_scenario(parse_config(_panda(null_space={"projector": "dynamic"})))
    assert scn.controller.null_space.describe()["inertia"] == "model"
    assert build_scenario(parse_config(_panda(null_space={"projector": "none"}))).controller.null_space is None
    with pytest.raises(ConfigError, match="controller.null_space.posture: expected 7 joint values, got 6"):
        build_scenario(parse_config(_panda(null_space={"posture": [0.0] * 6})))
    with pytest.raises(ConfigError, match=r"controller.null_space.posture: panda_joint4 = 0 is outside its limits"):
        build_scenario(parse_config(_panda(null_space={"posture": [0.0] * 7})))
    with pytest.raises(ConfigError, match="controller.null_space.inertia.*singular"):
        build_scenario(parse_config(_panda(null_space={"projector": "dynamic", "inertia": [1.0] * 6 + [1e-20]})))


def test_compiled_redundant_loop_equals_numpy():
    """The compiled continuous loop (null-space term in the law, J̄ in the recorded analysis) against
    the numpy path on the 3-joint arm with a 2-D task: every recorded signal to 1e-9 (round-off of
    2000 RK4 steps is ~1e-13)."""
    pytest.importorskip("numba")
    ns = NullSpace(3, Q0, stiffness=5.0, damping=3.0)
    kw = dict(K=60.0, Lambda=10.0, Gamma=5.0, Q=5.0, N=200.0, null_space=ns)
    ref = Circle(center=ARM.forward_kinematics(Q0) + [-0.05, 0.0], radius=0.05, omega=2.0)
    a = simulate(ARM, _rbf(3, 2, **kw), ref, q0=Q0, t_final=1.0, dt=1e-3, backend="numpy")
    b = simulate(ARM, _rbf(3, 2, **kw), ref, q0=Q0, t_final=1.0, dt=1e-3, backend="numba")
    for name in ("q", "qd", "tau", "Fx", "e", "Dx_norm", "Cx_norm", "Gx", "V_r", "cond_J", "weight_norm"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.all(np.isfinite(x)), name
        np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-9, err_msg=name)


def test_compiled_realtime_step_with_null_space_equals_numpy(rng):
    """The real-time step of the 7-joint Panda (3-D task, kinematic projector) on the compiled path
    equals the numpy path at random states, torques to 1e-10 N·m."""
    pytest.importorskip("numba")
    pytest.importorskip("pinocchio")
    from adaptarm.controllers import RealtimeStepper

    scn = build_scenario(parse_config(_panda()))
    fast = RealtimeStepper(scn.controller, dt=1e-3, backend="numba")
    slow = RealtimeStepper(scn.controller, dt=1e-3, backend="numpy")
    for _ in range(20):
        q = scn.q0 + 0.2 * rng.normal(size=7)
        qd = rng.normal(size=7)
        ref = (scn.plant.forward_kinematics(scn.q0) + 0.01 * rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))
        np.testing.assert_allclose(fast.step(q, qd, ref), slow.step(q, qd, ref), rtol=1e-10, atol=1e-10)
