"""The compiled (numba) path pinned to the readable numpy path.

Both integrate the same equations with the same RK4 steps; they differ only in the order of
floating-point operations (vectorised block sums, hand-written small linear algebra), so over
the paper's study (5 s here, through the payload event) every recorded signal agrees to 1e-9 (observed:
~1e-13).
"""

import numpy as np
import pytest

from adaptarm import compiled, signals
from adaptarm.controllers import RBFTaskSpaceController
from adaptarm.errors import ConfigError
from adaptarm.experiments import build_scenario, ge1997_config
from adaptarm.rbf import make_network
from adaptarm.references import Circle, Setpoint
from adaptarm.robots import CartesianPointMass, Ge1997TwoLink, PlanarArm
from adaptarm.sim import PayloadChange, simulate

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")

TOL = 1e-9


def both(plant, ctl, ref, **kw):
    a = simulate(plant, ctl, ref, backend="numpy", **kw)
    b = simulate(plant, ctl, ref, backend="numba", **kw)
    assert a.info["backend"] == "numpy" and b.info["backend"] == "numba"
    return a, b


def max_diff(a, b):
    assert a.t.shape == b.t.shape
    np.testing.assert_array_equal(a.t, b.t)
    assert set(a.signals) == set(b.signals)
    out = {}
    for k in a.signals:
        x, y = a.signals[k], b.signals[k]
        assert x.shape == y.shape, k
        assert np.array_equal(np.isnan(x), np.isnan(y)), k
        out[k] = float(np.nanmax(np.abs(x - y))) if np.any(np.isfinite(x)) else 0.0
    return out


@pytest.mark.parametrize("case", [1, 2])
def test_paper_study_identical_on_both_paths(case):
    """The paper's study over 5 s (Case 2's payload at 4 s inside it: two segments and the event)."""
    scn = build_scenario(ge1997_config(case))
    a, b = both(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=5.0, dt=1e-3, events=scn.events)
    d = max_diff(a, b)
    assert max(d.values()) < TOL, sorted(d.items(), key=lambda kv: -kv[1])[:3]
    np.testing.assert_allclose(a.final_state, b.final_state, atol=TOL)
    assert a.events == b.events


ANALYSIS = tuple(s.name for s in signals.TABLE if s.when == "analysis")


def test_recording_without_the_analysis_leaves_everything_else_and_every_metric_unchanged():
    """record_analysis=False: the plant's D_x, C_x, G_x (and V_r) are computed at the final sample
    only; every other signal is bit-identical to the full recording on either path, the two paths
    still agree to TOL, and every tracking metric (the final Ĝ_x error included) is unchanged
    (the sweep relies on this). Case 2: the payload event splits the run in two segments."""
    from adaptarm.results import tracking_metrics

    scn = build_scenario(ge1997_config(2))
    kw = dict(q0=scn.q0, t_final=6.0, dt=1e-3, events=scn.events)
    full_np, full_nb = both(scn.plant, scn.controller, scn.reference, **kw)
    lean_np, lean_nb = both(scn.plant, scn.controller, scn.reference, record_analysis=False, **kw)
    d = max_diff(lean_np, lean_nb)
    assert max(d.values()) < TOL, sorted(d.items(), key=lambda kv: -kv[1])[:3]
    for full, lean in ((full_np, lean_np), (full_nb, lean_nb)):
        for k in full.signals:
            if k in ANALYSIS:
                assert np.all(np.isnan(lean.signals[k][:-1])), k
                np.testing.assert_array_equal(lean.signals[k][-1], full.signals[k][-1])
            else:
                np.testing.assert_array_equal(lean.signals[k], full.signals[k], err_msg=k)
        assert tracking_metrics(lean) == tracking_metrics(full)
        assert np.isfinite(tracking_metrics(lean)["gx_final_relative_error"])


def test_planar3_pose_ragged_lhs_networks_with_bias_and_boundary_layer():
    """A 3-link arm, pose task, ragged per-element LHS networks with bias nodes, sat boundary layer,
    payload on and off: everything the compiled path supports, against numpy."""
    arm = PlanarArm((0.5, 0.4, 0.3), (2.0, 1.5, 1.0), task="pose")
    ranges_q = [[-2, 2]] * 3
    D = make_network(3, 3, 3, layout="lhs", nodes=np.arange(9).reshape(3, 3) + 2, ranges=ranges_q, seed=1,
                     per_element=True, bias=True, sigma2=2.0)
    C = make_network(3, 3, 6, layout="random", nodes=6, ranges=[[-2, 2]] * 6, seed=2, sigma2=4.0)
    G = make_network(3, 1, 3, layout="lattice", ranges=ranges_q, points=3, bias=True, sigma2=1.0)
    ctl = RBFTaskSpaceController(arm, D, C, G, K=[8.0, 8.0, 2.0], Lambda=4.0, ks=0.5, switching="sat",
                                 boundary_layer=0.05, Gamma=[0.5, 0.4, 0.3], Q=0.1, N=[3.0, 3.0, 1.0])
    q0 = np.array([0.3, 0.9, -0.6])
    x0 = arm.forward_kinematics(q0)
    ref = Circle(center=tuple(x0), radius=0.08, omega=2.0, axes=(0, 1))
    ev = [PayloadChange(0.7, 0.4), PayloadChange(1.3, 0.0)]
    a, b = both(arm, ctl, ref, q0=q0, t_final=2.0, dt=1e-3, events=ev, record_every=3)
    assert a.ok and b.ok
    d = max_diff(a, b)
    assert max(d.values()) < TOL, sorted(d.items(), key=lambda kv: -kv[1])[:3]


def test_tanh_switching_and_setpoint():
    scn = build_scenario(ge1997_config(2, t_final=1.0))
    c = scn.controller
    ctl = RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0, ks=2.0,
                                 switching="tanh", boundary_layer=0.02, Gamma=0.02, Q=0.1, N=5.0)
    a, b = both(scn.plant, ctl, Setpoint((1.1, 0.9)), q0=scn.q0, t_final=1.0, dt=1e-3)
    assert max(max_diff(a, b).values()) < TOL


def test_divergence_stops_with_the_same_status_on_both_paths():
    """A destabilising (huge) adaptation gain with a tight state bound: both stop at the same step."""
    scn = build_scenario(ge1997_config(2))
    c = scn.controller
    ctl = RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0,
                                 Gamma=2e3, Q=2e3, N=5e3)
    a, b = both(scn.plant, ctl, scn.reference, q0=scn.q0, t_final=10.0, dt=1e-3, state_bound=50.0)
    assert a.status == b.status and a.status in ("diverged", "nonfinite", "failed")
    assert a.t.size == b.t.size and a.t.size > 1
    assert a.message == b.message


def test_auto_falls_back_to_numpy_where_there_is_no_compiled_form():
    plant = CartesianPointMass(mass=1.0, dim=2)
    nets = (make_network(2, 2, 2, nodes=3), make_network(2, 2, 4, nodes=3), make_network(2, 1, 2, nodes=3))
    ctl = RBFTaskSpaceController(plant, *nets)
    with pytest.warns(compiled.FallbackWarning, match="numpy path: plant CartesianPointMass has no compiled form"):
        res = simulate(plant, ctl, Setpoint((0.1, 0.1)), q0=[0.0, 0.0], t_final=0.01)
    assert res.info["backend"] == "numpy"
    with pytest.raises(ConfigError, match="no compiled form"):
        simulate(plant, ctl, Setpoint((0.1, 0.1)), q0=[0.0, 0.0], t_final=0.01, backend="numba")
    scn = build_scenario(ge1997_config(2, t_final=0.05))
    with pytest.warns(compiled.FallbackWarning, match="'RK45' runs on the numpy path"):
        res = simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=0.05, method="RK45")
    assert res.info["backend"] == "numpy"


def test_a_kernel_without_a_disk_cache_is_announced_once(tmp_path, monkeypatch):
    """:func:`compiled.note_compile` on a dispatcher numba has no cache index for yet warns (a
    :class:`CompileNotice`, once per process); once the kernel has compiled and written its cache, it is
    silent. A kernel of its own, in a fresh module, so nothing else has compiled it (seconds, where a cold
    compile of the run's kernels takes minutes)."""
    import importlib.util
    import warnings

    (tmp_path / "fresh_kernel.py").write_text("import numba\n\n@numba.njit(cache=True)\ndef add_one(x):\n"
                                               "    return x + 1.0\n")
    spec = importlib.util.spec_from_file_location("fresh_kernel", tmp_path / "fresh_kernel.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr(compiled, "_announced", False)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        compiled.note_compile(mod.add_one)
        compiled.note_compile(mod.add_one)  # once per process
    notes = [w for w in seen if issubclass(w.category, compiled.CompileNotice)]
    assert len(notes) == 1 and "compiling the numba kernels this kind of run needs (once" in str(notes[0].message)
    assert mod.add_one(1.0) == 2.0  # compiles and writes the cache
    monkeypatch.setattr(compiled, "_announced", False)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        compiled.note_compile(mod.add_one)
    assert not [w for w in seen if issubclass(w.category, compiled.CompileNotice)]


def test_a_compiled_run_asks_whether_its_kernels_are_cached(monkeypatch):
    """The compiled run checks its kernel's cache before it calls it: with the cache index reported missing
    the first run announces the compilation once, the second (same process) is silent; the numpy path
    never asks."""
    import os
    import warnings
    from types import SimpleNamespace

    asked = []
    fake_os = SimpleNamespace(path=SimpleNamespace(exists=lambda p: asked.append(p) or False,
                                                   dirname=os.path.dirname))
    monkeypatch.setattr(compiled, "os", fake_os)
    monkeypatch.setattr(compiled, "_announced", False)
    s = build_scenario(ge1997_config(2, t_final=0.01))
    runs = []
    for backend in ("numpy", "numba", "numba"):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            simulate(s.plant, s.controller, s.reference, q0=s.q0, t_final=0.01, backend=backend)
        runs.append([w for w in seen if issubclass(w.category, compiled.CompileNotice)])
    assert [len(r) for r in runs] == [0, 1, 0] and len(asked) == 1
    assert asked[0].endswith(".nbi")  # numba's cache index of the loop kernel


@pytest.mark.parametrize("robust", [dict(sigma_mod=0.05), dict(e_mod=0.2), dict(projection_radius=1.0),
                                    dict(dead_zone=0.02)], ids=["sigma", "emod", "projection", "deadzone"])
def test_noise_saturation_and_robust_adaptation_on_both_paths(robust):
    from adaptarm.sim.faults import Faults

    scn = build_scenario(ge1997_config(2))
    c = scn.controller
    ctl = RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0, Gamma=0.02, Q=0.1,
                                 N=5.0, **robust)
    faults = Faults(noise_q=1e-3, noise_qd=1e-2, seed=4, tau_max=(60.0, 15.0))
    a, b = both(scn.plant, ctl, scn.reference, q0=scn.q0, t_final=3.0, dt=1e-3, events=scn.events, faults=faults)
    assert a.ok and b.ok
    assert np.abs(a.tau[:, 0]).max() <= 60.0 + 1e-12
    d = max_diff(a, b)
    assert max(d.values()) < TOL, sorted(d.items(), key=lambda kv: -kv[1])[:3]


@pytest.mark.parametrize("switching,layer", [("sign", 0.0), ("sat", 0.05), ("tanh", 0.05)])
def test_robust_term_every_switching_on_both_paths(switching, layer):
    """k_s·s(r) (5.4) with k_s > 0 in each of its forms, against numpy: a sign error in any compiled
    branch moves F_x by 2 k_s."""
    scn = build_scenario(ge1997_config(2, t_final=1.5))
    c = scn.controller
    ctl = RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0, ks=3.0,
                                 switching=switching, boundary_layer=layer, Gamma=0.02, Q=0.1, N=5.0)
    a, b = both(scn.plant, ctl, scn.reference, q0=scn.q0, t_final=1.5, dt=1e-3)
    assert a.ok and b.ok
    d = max_diff(a, b)
    assert max(d.values()) < TOL, sorted(d.items(), key=lambda kv: -kv[1])[:3]
    # the term is really there: it changes the run against k_s = 0
    plain = simulate(scn.plant, RBFTaskSpaceController(c.kinematics, c.D_net, c.C_net, c.G_net, K=10.0, Lambda=5.0,
                                                       Gamma=0.02, Q=0.1, N=5.0), scn.reference, q0=scn.q0,
                     t_final=1.5, backend="numba")
    assert np.abs(plain.Fx - b.Fx).max() > 0.5


def test_chunked_compiled_loop_is_exact_and_reports_progress():
    """The compiled loop paused every few steps and resumed gives bit-identical results."""
    from adaptarm.sim.compiled_loop import run_closed_loop

    scn = build_scenario(ge1997_config(2, t_final=1.0))
    y0 = np.concatenate([scn.q0, np.zeros(2), scn.controller.init_state()])
    kw = dict(y0=y0, t_final=1.0, dt=1e-3, events_later=[PayloadChange(0.4, 0.5)], record_every=3,
              state_bound=1e4)
    whole = run_closed_loop(scn.plant, scn.controller, scn.reference, **kw)
    seen = []
    pieces = run_closed_loop(scn.plant, scn.controller, scn.reference, chunk_steps=7,
                             progress=lambda t, T: seen.append(t), **kw)
    np.testing.assert_array_equal(whole.t, pieces.t)
    for k in whole.signals:
        np.testing.assert_array_equal(whole.signals[k], pieces.signals[k], err_msg=k)
    np.testing.assert_array_equal(whole.final_state, pieces.final_state)
    assert len(seen) > 100 and seen == sorted(seen) and 0 < seen[-1] < 1.0


def test_condition_number_agrees_with_numpy_through_the_singularity_cut_off():
    """The compiled cond(J) (one-sided Jacobi on J) on the 2-link Jacobian as q₂ → 0 (cond ≈ 5/q₂),
    across the 1e8 cut-off, against the exact condition number of the floating-point J (from its
    Frobenius norm and determinant in exact rational arithmetic) and against numpy's SVD. Any
    backward-stable method computes σ_min with an absolute error of order ε·σ_max, so cond's
    relative error is of order ε·cond (observed: ≤ 0.3·ε·cond for both): the bounds are ε·cond
    against the exact value and 2·ε·cond between the two paths (2e-8 and 4e-8 at the cut-off)."""
    from decimal import Decimal, getcontext
    from fractions import Fraction

    from adaptarm.compiled import kernels

    getcontext().prec = 60
    arm = Ge1997TwoLink()
    A = np.zeros((2, 2))
    eps = np.finfo(float).eps
    for q2 in np.geomspace(1e-1, 1e-10, 91):
        J = arm.jacobian(np.array([0.3, q2]))
        a, b, c, d = (Fraction(float(v)) for v in J.ravel())
        F, det = a * a + b * b + c * c + d * d, abs(a * d - b * c)
        Fd, dd = (Decimal(x.numerator) / Decimal(x.denominator) for x in (F, det))
        exact = float((Fd + (Fd * Fd - 4 * dd * dd).sqrt()) / (2 * dd))
        got = kernels.cond2(J, A)
        ref = np.linalg.cond(J)
        assert abs(got - exact) <= max(1e-13, eps * exact) * exact, (q2, got, exact)
        assert abs(ref - exact) <= max(1e-13, eps * exact) * exact, (q2, ref, exact)
        assert abs(got - ref) <= max(1e-13, 2 * eps * ref) * ref, (q2, got, ref)
    # a 6×6 pose-task Jacobian of a planar arm padded with an ill-conditioned block
    rng = np.random.default_rng(0)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    for smallest in (1e-3, 1e-7, 1.2e-8, 9e-9):
        J = U @ np.diag([1.0, 0.7, 0.3, 0.1, 0.05, smallest]) @ V.T
        assert abs(kernels.cond2(J, np.zeros((6, 6))) - np.linalg.cond(J)) <= 1e-6 * np.linalg.cond(J)


def test_both_paths_flag_the_same_samples_singular_at_the_boundary():
    """Starting where cond(J) sits just past 1e8 (q₂ = 4.06e-8, the case that once split the paths):
    numpy and the compiled path agree on which samples are singular (NaN) and on the values."""
    from adaptarm.robots import Ge1997TwoLink as Arm

    scn = build_scenario(ge1997_config(1, t_final=0.01))
    c = scn.controller
    arm = Arm()
    for q2 in (4.06e-8, 3.9e-8, 4.2e-8, 2.1e-8):
        a, b = both(arm, c, Setpoint((1.9, 0.1)), q0=[0.05, q2], t_final=0.002, dt=1e-3)
        assert np.array_equal(np.isnan(a.Dx_norm), np.isnan(b.Dx_norm)), (q2, a.cond_J, b.cond_J)
        np.testing.assert_allclose(a.cond_J, b.cond_J, rtol=1e-6)


def test_empty_elements_on_both_paths():
    """Found by mutation testing: elements with no nodes (ragged blocks of length 0, eq. 2.1) in the
    compiled node table, against numpy."""
    scn = build_scenario(ge1997_config(2, t_final=0.5))
    kin = scn.controller.kinematics
    D = make_network(2, 2, 2, layout="lhs", nodes=np.array([[0, 3], [2, 0]]), ranges=[[-2, 2]] * 2, seed=1,
                     per_element=True, sigma2=2.0)
    C = make_network(2, 2, 4, layout="lhs", nodes=np.array([[4, 0], [0, 3]]), ranges=[[-2, 2]] * 4, seed=2,
                     per_element=True, sigma2=3.0)
    G = make_network(2, 1, 2, layout="lhs", nodes=np.array([[0], [5]]), ranges=[[-2, 2]] * 2, seed=3,
                     per_element=True, sigma2=2.0, bias=True)
    ctl = RBFTaskSpaceController(kin, D, C, G, K=10.0, Lambda=5.0, Gamma=0.5, Q=0.5, N=5.0)
    a, b = both(scn.plant, ctl, scn.reference, q0=scn.q0, t_final=0.5, dt=1e-3)
    assert a.ok and b.ok and np.abs(a.Gx_hat).max() > 1e-3
    assert max(max_diff(a, b).values()) < TOL


def test_vectorisable_exp_is_pinned_to_math_exp():
    """kernels.vexp (range reduction, degree-13 Taylor, 2^k from its bits) against math.exp:
    within 4e-16 relative (2 ulp) over the whole range it serves, the points of the reduction's
    edges included; what the Gaussians see (arguments ≤ 0) and the positive side alike."""
    import math

    from adaptarm.compiled import kernels

    rng = np.random.default_rng(7)
    ln2 = math.log(2.0)
    x = np.concatenate([rng.uniform(-708.0, 709.0, 100_000), rng.uniform(-30.0, 0.0, 100_000),
                        -rng.exponential(1e-3, 10_000),
                        np.arange(-1020, 1020) * ln2 / 2,  # every half-way point of the reduction
                        [0.0, -0.0, -1e-300, 1e-300, -708.0, 709.0, -5e-324]])
    out, scratch = np.empty_like(x), np.empty_like(x)
    x = x[(x >= -708.0) & (x <= 709.0)]
    out, scratch = out[: x.size], scratch[: x.size]
    kernels.vexp_array(x, out, scratch)
    ref = np.array([math.exp(v) for v in x])
    assert np.max(np.abs(out / ref - 1.0)) <= 4e-16
    assert out[x == 0.0][0] == 1.0
    # below the range the value is exp(-708): smaller than any Gaussian that matters (3e-308)
    y, o, s = np.array([-800.0, -1e6]), np.empty(2), np.empty(2)
    kernels.vexp_array(y, o, s)
    np.testing.assert_allclose(o, math.exp(-708.0), rtol=4e-16, atol=0)



def test_kernels_are_compiled_without_reference_counting_and_refuse_to_allocate():
    """Every kernel runs without numba's reference counting (half the loop's time otherwise, see
    kernels.kernel), which this numba supports; such a kernel cannot allocate: asking it to fails
    at compile time instead of leaking."""
    import numba
    from numba.core.options import DefaultOptions

    from adaptarm.compiled import kernels

    assert hasattr(DefaultOptions, "_nrt")
    dispatchers = [v for v in vars(kernels).values() if isinstance(v, numba.core.registry.CPUDispatcher)]
    assert len(dispatchers) >= 25
    assert all(d.targetoptions.get("_nrt") is False for d in dispatchers), [
        d.__name__ for d in dispatchers if d.targetoptions.get("_nrt") is not False]

    def allocates(n):
        return np.zeros(n)

    with pytest.raises(numba.core.errors.TypingError):
        kernels.kernel()(allocates)(3)


def test_one_cache_stamp_for_every_kernel_module(tmp_path):
    """Kernels inline each other across files (the sampled loop inlines loop.py's recorder): numba's per-file
    cache stamp would load a stale kernel after another file changed. Every kernel carries one stamp of all the
    compiled modules' sources, and editing any one of them changes it."""
    import shutil
    from pathlib import Path

    from adaptarm.compiled import jit, law, loop_sampled

    assert jit.LOCATORS_INSTALLED
    for dispatcher in (law.gl_fused, loop_sampled.sampled_model):
        loc = dispatcher._cache._impl.locator
        assert loc.get_source_stamp() == ("adaptarm kernels", jit.kernels_stamp())
    src = Path(jit.__file__).parent
    copy = tmp_path / "compiled"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert jit.layer_stamp(copy) == jit.kernels_stamp()
    (copy / "loop.py").write_text((copy / "loop.py").read_text() + "\n# an edit\n")
    assert jit.layer_stamp(copy) != jit.kernels_stamp()
