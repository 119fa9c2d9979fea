"""The real-time step's arena (one float and one integer buffer for all its structures) and its fused
one-pass update (``compiled.law.gl_euler``): the packed structures read back field by field, and the
fused step equals the two-pass law + Euler update and the numpy path, with every robust term it
carries (σ-, e-modification, dead zone), in place and not, with per-weight gains (two-pass form)."""

import numpy as np
import pytest

from adaptarm import compiled
from adaptarm.controllers import RBFTaskSpaceController, RealtimeStepper
from adaptarm.rbf import make_network
from adaptarm.robots import PlanarArm

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba (extra 'fast') not installed")


def test_every_field_reads_back_from_the_arena():
    """Each ``unpack_*`` rebuilds its structure with the same shapes and values as packed (a field added
    to a structure and not to its unpacker fails here); the Python-side views share the buffers."""
    from numba import literal_unroll, njit

    from adaptarm.compiled import arena, chain_spatial
    from adaptarm.compiled.spec import Controller, ControllerWork

    rng = np.random.default_rng(3)

    def filled(nt, shapes, ints=()):
        return nt(*[(rng.integers(0, 9, s) if name in ints else rng.normal(size=s))
                    for name, s in zip(nt._fields, shapes)])

    n = 4
    ctl = filled(Controller, [(8, 5), (5,), (3, 9), (2, 7), (3, 2, 2), (15,), (11,)], ints=("blk", "ipar"))
    cw = filled(ControllerWork, [(17, 8), (2, 4), (6, 2, 2), (10,), (7,)])
    ch = filled(chain_spatial.ChainSpatial, [(n,), (n,), (n, n), (n, 3), (n, 3, 3), (n, 3), (n,), (n, 3), (n, 3, 3),
                                             (2,), (3, 3), (3,), (3, 3), (3,), (n,)], ints=("jtype", "parent", "fpar"))
    ch = ch._replace(anc=rng.random((n, n)) > 0.5)  # booleans travel as 0/1
    chw = chain_spatial.work_arrays(n)
    chw = type(chw)(*[rng.normal(size=a.shape) for a in chw])
    structs = (ctl, cw, ch, chw)
    af, ai, lay, views = arena.pack(*structs)
    for s, v in zip(structs, views):
        assert type(v) is type(s)
        for name, a, b in zip(s._fields, s, v):
            np.testing.assert_array_equal(b, a, err_msg=name)
            assert np.shares_memory(b, af) or np.shares_memory(b, ai), name

    @njit
    def fill(p, out, k):
        for a in literal_unroll(p):  # a structure's fields differ in type: unrolled
            out[k, 0] = a.size
            out[k, 1] = a.ndim
            out[k, 2] = a.shape[0]
            out[k, 3] = a.sum()
            k += 1
        return k

    @njit
    def read(af, ai, lay, out):
        k = fill(arena.unpack_controller(af, ai, lay, 0), out, 0)
        k = fill(arena.unpack_work(af, ai, lay, 7), out, k)
        k = fill(arena.unpack_chain(af, ai, lay, 12), out, k)
        return fill(arena.unpack_chain_work(af, ai, lay, 27), out, k)

    out = np.zeros((len(lay), 4))
    assert read(af, ai, lay, out) == len(lay) == 35
    k = 0
    for s in structs:
        for name, a in zip(s._fields, s):
            np.testing.assert_allclose(out[k], [a.size, a.ndim, a.shape[0], a.astype(float).sum()], rtol=1e-13,
                                       err_msg=name)
            k += 1
    # the Python side sees what a kernel writes
    views[1].sig[3, 2] = 42.0
    assert af[lay[7, 0] + 3 * 8 + 2] == 42.0


def _controller(**kw):
    arm = PlanarArm((1.0, 1.0), (1.0, 1.0))
    nets = (make_network(2, 2, 2, layout="lhs", nodes=30, ranges=[[-3, 3]] * 2, seed=0),
            make_network(2, 2, 4, layout="lhs", nodes=40, ranges=[[-3, 3]] * 4, seed=1),
            make_network(2, 1, 2, layout="lhs", nodes=30, ranges=[[-3, 3]] * 2, seed=2))
    gains = {"K": 20.0, "Gamma": 5.0, "Q": 2.0, "N": 50.0}
    return RBFTaskSpaceController(arm, *nets, **{**gains, **kw})


@pytest.mark.parametrize("kw", [{}, {"sigma_mod": 0.3, "e_mod": 0.7}, {"dead_zone": 0.5}, {"adapt": False}],
                         ids=["plain", "sigma-e-mod", "dead-zone", "no-adaptation"])
def test_fused_step_equals_the_numpy_path_in_place_and_not(kw, rng):
    """The one-pass update (fast path: one gain per block) against the numpy law + Euler along 300 samples,
    by ``step`` (in place) and by ``advance`` into a second buffer; weights to 1e-12 of their scale
    (round-off of a reordered product over 300 steps), τ to 1e-11."""
    ctl = _controller(**kw)
    fast = RealtimeStepper(ctl, dt=1e-3)
    slow = RealtimeStepper(ctl, dt=1e-3, backend="numpy")
    assert fast.backend == "numba" and fast._packed.ipar[compiled.spec.IP_BLOCK_GAIN] == 1
    w_a = ctl.init_state() + 0.01 * rng.normal(size=ctl.n_weights)
    fast.reset(w_a)
    slow.reset(w_a)
    w_b, w_next = w_a.copy(), np.empty_like(w_a)
    for i in range(300):
        t = i * 1e-3
        q = np.array([0.1 + 0.2 * np.sin(3 * t), 1.4 + 0.1 * np.cos(2 * t)])
        qd = np.array([0.6 * np.cos(3 * t), -0.2 * np.sin(2 * t)])
        ref = (np.array([1.1, 0.95]) + 0.02 * np.sin(t), np.full(2, 0.02 * np.cos(t)), np.full(2, -0.02 * np.sin(t)))
        t1 = fast.step(q, qd, ref)
        t2 = slow.step(q, qd, ref)
        t3 = fast.advance(q, qd, ref, w_b, w_next)
        w_b, w_next = w_next, w_b
        np.testing.assert_allclose(t1, t2, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(t3, t1, rtol=1e-11, atol=1e-11)
    scale = max(1.0, float(np.abs(slow.weights).max()))
    np.testing.assert_allclose(fast.weights, slow.weights, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(w_b, slow.weights, rtol=0, atol=1e-12 * scale)
    if kw.get("adapt", True) and not kw.get("dead_zone"):
        assert np.abs(fast.weights - w_a).max() > 1e-6  # the weights did move


def test_per_weight_gains_take_the_two_pass_form_and_agree(rng):
    """Gains that differ inside a block (a diagonal Γ) clear the one-gain flag; the step then runs the law
    and the update in two passes, equal to the numpy path."""
    lay = _controller().D_net.layout
    ctl = _controller(Gamma=[np.linspace(1.0, 9.0, lay.row_length(k)) for k in range(2)])  # a diagonal per row
    fast = RealtimeStepper(ctl, dt=1e-3)
    slow = RealtimeStepper(ctl, dt=1e-3, backend="numpy")
    assert fast._packed.ipar[compiled.spec.IP_BLOCK_GAIN] == 0
    for i in range(100):
        q = np.array([0.1, 1.4]) + 0.05 * rng.normal(size=2)
        qd = rng.normal(size=2)
        ref = (np.array([1.1, 0.95]), rng.normal(size=2), rng.normal(size=2))
        np.testing.assert_allclose(fast.step(q, qd, ref), slow.step(q, qd, ref), rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(fast.weights, slow.weights, rtol=1e-12, atol=1e-14)
