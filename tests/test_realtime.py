"""The real-time stepper: forward-Euler adaptation, state in and out, both backends agree."""

import numpy as np
import pytest

from adaptarm import compiled
from adaptarm.controllers import RealtimeStepper
from adaptarm.errors import ConfigError, ShapeError
from adaptarm.experiments import build_scenario, ge1997_config


@pytest.fixture(scope="module")
def ctl():
    return build_scenario(ge1997_config(2)).controller


def inputs(rng, ctl):
    q = np.array([0.1, 1.4]) + 0.05 * rng.normal(size=2)
    qd = rng.normal(size=2)
    ref = (np.array([1.1, 0.95]), rng.normal(size=2), rng.normal(size=2))
    return q, qd, ref


def test_step_is_forward_euler_of_the_adaptation_law(ctl, rng):
    st = RealtimeStepper(ctl, dt=1e-3, backend="numpy")
    w = rng.normal(size=ctl.n_weights) * 0.01
    q, qd, ref = inputs(rng, ctl)
    out = np.empty_like(w)
    tau = st.advance(q, qd, ref, w, out)
    ev = ctl.evaluate(0.0, q, qd, ref, w)
    np.testing.assert_allclose(tau, ev.tau, rtol=1e-14)
    np.testing.assert_allclose(out, w + 1e-3 * ev.dw, rtol=1e-14)
    # the held-weights form: two steps equal two advances
    st.reset(w)
    st.step(q, qd, ref)
    tau2 = st.step(q, qd, ref)
    np.testing.assert_allclose(tau2, ctl.evaluate(0.0, q, qd, ref, out).tau, rtol=1e-14)
    np.testing.assert_allclose(st.weights, out + 1e-3 * ctl.evaluate(0.0, q, qd, ref, out).dw, rtol=1e-14)


@pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")
def test_compiled_step_matches_numpy_and_updates_in_place(ctl, rng):
    fast = RealtimeStepper(ctl, dt=1e-3)
    slow = RealtimeStepper(ctl, dt=1e-3, backend="numpy")
    assert fast.backend == "numba"
    w_fast = rng.normal(size=ctl.n_weights) * 0.01
    w_slow = w_fast.copy()
    for _ in range(50):
        q, qd, ref = inputs(rng, ctl)
        t1 = fast.advance(q, qd, ref, w_fast, w_fast)  # in place
        t2 = slow.advance(q, qd, ref, w_slow, w_slow)
        np.testing.assert_allclose(t1, t2, rtol=1e-11, atol=1e-11)
        a, b = fast.last(), slow.last()
        for k in ("Fx", "r", "Dx_hat", "Cx_hat", "Gx_hat"):
            np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=1e-11, atol=1e-11, err_msg=k)
    np.testing.assert_allclose(w_fast, w_slow, rtol=1e-11, atol=1e-13)


class OpaqueKinematics:
    """The 2-link kinematics behind the bare protocol (no chain parameters): the compiled stepper
    then takes x and J from Python and runs only the law (``realtime_step_xj``)."""

    n_joints = 2
    task_dim = 2

    def __init__(self, arm):
        self._arm = arm

    def forward_kinematics(self, q):
        return self._arm.forward_kinematics(q)

    def jacobian(self, q):
        return self._arm.jacobian(q)


@pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")
def test_compiled_law_with_kinematics_from_python_matches_numpy(ctl, rng):
    from adaptarm.controllers import RBFTaskSpaceController

    opaque = RBFTaskSpaceController(OpaqueKinematics(ctl.kinematics), ctl.D_net, ctl.C_net, ctl.G_net, K=10.0,
                                    Lambda=5.0, Gamma=0.02, Q=0.1, N=5.0)
    fast = RealtimeStepper(opaque, dt=1e-3)
    slow = RealtimeStepper(opaque, dt=1e-3, backend="numpy")
    assert fast.backend == "numba" and not fast._chain and fast.step_form.kernel == "xj"
    assert RealtimeStepper(ctl, dt=1e-3).step_form.kernel == "chain"  # the paper's arm: x and J in the kernel
    w0 = rng.normal(size=opaque.n_weights) * 0.01
    fast.reset(w0)
    slow.reset(w0)
    for _ in range(50):
        q, qd, ref = inputs(rng, opaque)
        np.testing.assert_allclose(fast.step(q, qd, ref), slow.step(q, qd, ref), rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(fast.weights, slow.weights, rtol=1e-11, atol=1e-13)
    assert np.abs(fast.weights - w0).max() > 1e-6  # the weights moved: forward Euler really ran


@pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")
def test_lists_and_float32_are_converted_and_tau_is_safe_to_keep(ctl, rng):
    st = RealtimeStepper(ctl, dt=1e-3)
    ref = (np.array([1.125, 0.875]), np.zeros(2), np.zeros(2))  # exact in float32 too
    t_list = st.step([0.125, 1.5], [0.0, 0.0], ([1.125, 0.875], [0.0, 0.0], [0.0, 0.0]))
    kept = t_list.copy()
    st.reset()
    t32 = st.step(np.array([0.125, 1.5], np.float32), np.zeros(2, np.float32), tuple(r.astype(np.float32) for r in ref))
    np.testing.assert_array_equal(t_list, t32)
    st.step([0.25, 1.0], [0.5, 0.5], ref)  # a later call does not change an earlier result
    np.testing.assert_array_equal(t_list, kept)
    # float32 inputs run the compiled kernel without a new compilation
    sigs = len(st._kernel.signatures)
    st.step(np.array([0.25, 1.0], np.float32), np.zeros(2, np.float32), tuple(np.asarray(r, np.float32) for r in ref))
    assert len(st._kernel.signatures) == sigs


def test_realtime_example_tracks_like_the_continuous_simulation():
    """examples/realtime_loop.py (1 kHz, forward Euler) reaches the continuous-time Case 2 accuracy:
    after the payload the rms error is within 20 % of the ODE result (0.0098 m)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("rt", Path(__file__).parents[1] / "examples" / "realtime_loop.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r = mod.main(10.0)
    assert r["rms_error"] < 0.04
    assert abs(r["rms_error_after_4s"] - 0.0098) < 0.2 * 0.0098


def test_step_into_the_loops_own_buffer(ctl):
    """``step(…, out=buf)`` writes τ into ``buf`` and returns it: the same τ and weights as the copying form, on both
    code paths; a buffer of the wrong shape or dtype is a one-line ShapeError."""
    for backend in ("numpy", "auto"):
        a, b = RealtimeStepper(ctl, dt=1e-3, backend=backend), RealtimeStepper(ctl, dt=1e-3, backend=backend)
        buf = np.zeros(2)
        for k in range(20):
            q, qd = np.array([0.3 + 0.01 * k, 1.2]), np.array([0.1, -0.2])
            ref = (np.array([1.0, 1.0]), np.zeros(2), np.zeros(2))
            got = b.step(q, qd, ref, out=buf)
            assert got is buf
            np.testing.assert_array_equal(a.step(q, qd, ref), buf)
        np.testing.assert_array_equal(a.weights, b.weights)
        z = np.zeros(2)
        with pytest.raises(ShapeError, match="out: expected a float64 array of 2 numbers"):
            b.step(z, z, (z, z, z), out=np.zeros(3))
        with pytest.raises(ShapeError, match="out: expected a float64 array of 2 numbers"):
            b.step(z, z, (z, z, z), out=np.zeros(2, np.float32))


def test_bad_arguments(ctl):
    with pytest.raises(ConfigError, match="dt"):
        RealtimeStepper(ctl, dt=0.0)
    st = RealtimeStepper(ctl, dt=1e-3, backend="numpy")
    z = np.zeros(2)
    with pytest.raises(ShapeError, match="q: expected 2 numbers"):
        st.step(np.zeros(3), z, (z, z, z))
    with pytest.raises(ShapeError, match="x_d: expected 2"):
        st.step(z, z, (np.zeros(3), z, z))
    with pytest.raises(ShapeError, match="ref"):
        st.step(z, z, (z, z))
    with pytest.raises(ShapeError, match="state"):
        st.advance(z, z, (z, z, z), np.zeros(5), np.zeros(5))
    with pytest.raises(ShapeError, match="NaN"):
        st.check_inputs(np.array([np.nan, 0.0]), z, (z, z, z))


def test_quickstart_example_reproduces_case_2():
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("qs", Path(__file__).parents[1] / "examples" / "quickstart.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    m = mod.main()
    assert m["status"] == "success"
    assert m["rms_error"] == pytest.approx(0.0268, abs=0.001) and m["rms_error_4_10"] < 0.012


def test_urdf_arm_step_takes_x_and_j_from_the_compiled_chain_and_matches_numpy():
    """A Pinocchio arm's compiled step computes x and J in the kernel (the compiled spatial chain,
    no Python kinematics per step), along a moving trajectory; τ and the weights equal the numpy
    path's to 1e-11 relative (the kinematics agree with Pinocchio's to 1e-15)."""
    pytest.importorskip("pinocchio")
    if not compiled.available():
        pytest.skip("numba not installed")
    from adaptarm.bench import _ur5_controller
    from adaptarm.controllers import RealtimeStepper

    ctl = _ur5_controller()
    fast, slow = RealtimeStepper(ctl, dt=1e-3, backend="numba"), RealtimeStepper(ctl, dt=1e-3, backend="numpy")
    assert fast._kernel.py_func.__name__ == "realtime_step_spatial"
    q0 = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
    x0 = ctl.kinematics.forward_kinematics(q0)
    for k in range(60):
        t = k * 1e-3 * 50  # a coarse sweep: every call a clearly different configuration
        q = q0 + 0.3 * np.sin(2.0 * t + np.arange(6))
        qd = 0.6 * np.cos(2.0 * t + np.arange(6))
        ref = (x0 + 0.02 * np.sin(t), np.full(6, 0.02 * np.cos(t)), np.full(6, -0.02 * np.sin(t)))
        a, b = fast.step(q, qd, ref), slow.step(q, qd, ref)
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11 * np.abs(b).max())
    np.testing.assert_allclose(fast.weights, slow.weights, rtol=1e-11, atol=1e-13)


@pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")
def test_a_urdf_arm_steps_its_spatial_chain_unless_its_task_is_not_the_chains():
    """``compiled.select.choose_step_form``, the one choice of the compiled step: a Pinocchio arm's controller runs the
    spatial chain in the kernel, with the chain's own task code; a controller whose task dimension the chain does not
    have (the UR5's pose chain under a 3-D controller) takes x and J from Python."""
    pytest.importorskip("pinocchio")
    from adaptarm.bench import _ur5_controller
    from adaptarm.compiled.select import choose_step_form

    ur5 = _ur5_controller()
    form = choose_step_form(ur5)
    assert form.kernel == "spatial" and int(form.spatial.fpar[1]) == 2 and form.spatial.jtype.size == 6

    class Posed:  # the same arm and controller, but asking for a 3-D task of a 6-D chain
        kinematics, m = ur5.kinematics, 3

    assert choose_step_form(Posed()).kernel == "xj"
