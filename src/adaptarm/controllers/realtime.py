r"""Running the paper's controller one sample at a time, at a fixed rate (a real-time loop).

Between samples the adaptation law (5.6)–(5.8) is discretised by forward Euler with the
sample period :math:`T`, the usual sample-and-hold implementation:

.. math:: \hat w_{k+1} = \hat w_k + T\,\dot{\hat w}(q_k, \dot q_k, x_d(t_k), \hat w_k),
          \qquad \tau_k = J^T(q_k) F_x(q_k, \dot q_k, \hat w_k)

(5.4), with :math:`\tau_k` held over the sample.

Two ways to call it:

* ``tau = stepper.step(q, qd, ref)`` — the weights live inside the stepper (``stepper.weights``,
  ``stepper.reset()``); ``ref`` is ``(x_d, ẋ_d, ẍ_d)``; ``step(q, qd, ref, out=buf)`` writes τ into
  ``buf`` instead of a new array (a real-time loop's form: no array allocated per sample). The stepper keeps its own time, k·dt after k
  steps since the last reset (``stepper.time``: what a funnel's ρ(t) reads).
* ``tau = stepper.advance(q, qd, ref, state, out, t)`` — state in, state out: reads the weights
  ``state``, writes the next ones into ``out`` (which may be ``state`` itself), at time ``t``
  (default 0). For a batch, a solver or a replay.

Inputs may be lists or any float dtype: each is converted to float64 once per call (no copy
when it already is one) and its shape checked, so a float32 array never triggers a recompile.
The returned τ is a fresh array, safe to keep. :meth:`last` gives the rest of the sample's
output (F_x, r, D̂_x, Ĉ_x, Ĝ_x) for logging.

Example::

    stepper = RealtimeStepper(controller, dt=1e-3)
    while running:
        q, qd = read_sensors()
        tau = stepper.step(q, qd, reference.evaluate(t))
        send_torques(tau)

With numba installed (extra ``fast``) each call runs one compiled kernel: with a planar-chain
kinematics the kernel computes x and J itself; with any other kinematics (e.g. Pinocchio) x and J
come from the kinematics object and the law runs compiled. Otherwise it falls back to
:meth:`RBFTaskSpaceController.evaluate`. Both give the same τ and weights to round-off (tested).
"""

from __future__ import annotations

import warnings

import numpy as np

from ..compiled.select import BACKENDS, choose_backend, choose_step_form, enforce
from ..errors import ConfigError, ShapeError
from .ge1997 import RBFTaskSpaceController
from .packed import controller_work

__all__ = ["RealtimeStepper", "StepOutput"]


class StepOutput:
    """The last sample's task-space output: ``Fx``, ``r``, ``Dx_hat``, ``Cx_hat``, ``Gx_hat`` (copies)."""

    __slots__ = ("Fx", "r", "Dx_hat", "Cx_hat", "Gx_hat")

    def __init__(self, Fx, r, Dx_hat, Cx_hat, Gx_hat):
        self.Fx, self.r, self.Dx_hat, self.Cx_hat, self.Gx_hat = Fx, r, Dx_hat, Cx_hat, Gx_hat


_F64 = np.dtype(np.float64)


def _vec(name: str, v, size: int) -> np.ndarray:
    if type(v) is np.ndarray and v.dtype is _F64 and v.shape == (size,):  # the usual case, at no cost
        return v
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (size,):
        raise ShapeError(f"{name}: expected {size} numbers, got shape {a.shape}")
    return a


class RealtimeStepper:
    """Fixed-rate stepping of an :class:`RBFTaskSpaceController` (see the module docstring)."""

    def __init__(self, controller: RBFTaskSpaceController, dt: float, backend: str = "auto", warm: bool = True):
        """``warm``: compile (or load) the step's kernel now, not in the first control period (a real-time
        loop's choice); ``False`` leaves it to the first step, for a caller that may never step this
        object (a compiled loop that embeds the step through :attr:`compiled_parts`)."""
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError("dt", f"sample period must be finite and > 0, got {dt}")
        if backend not in BACKENDS:
            raise ConfigError("backend", f"expected 'auto', 'numpy' or 'numba', got {backend!r}")
        if not isinstance(controller, RBFTaskSpaceController):
            raise ConfigError("controller", f"the real-time stepper runs the paper's controller, not"
                              f" {type(controller).__name__}")
        self.controller = controller
        self.dt = float(dt)
        self.n, self.m, self.n_weights = controller.n, controller.m, controller.n_weights
        self.n_state = controller.init_state().size  # the weights, then ε with saturation = "augmented"
        self.backend = "numpy"
        self.fallback_reason = ""
        self._last = None
        self._chain = False  # True: the compiled kernel computes x and J itself
        self.step_form = None  # the compiled step's form (compiled.select.StepForm), None on numpy
        choice = enforce(backend, choose_backend(backend, controller), field="solver.backend")
        self.fallback_reason = choice.reason
        if choice.backend == "numba":
            from ..compiled import arena, chain_spatial, kernels, note_compile

            self._k = kernels
            self.step_form = choose_step_form(controller)  # x and J in the kernel (a planar or spatial chain) or from Python
            self._chain = self.step_form.kernel != "xj"
            parts = [controller.compiled_form(), controller_work(controller)]
            self._kernel = {"chain": kernels.realtime_step, "spatial": kernels.realtime_step_spatial,
                            "xj": kernels.realtime_step_xj}[self.step_form.kernel]
            if self.step_form.kernel == "spatial":
                parts += [self.step_form.spatial, chain_spatial.work_arrays(self.n)]
            # the structures in one float and one integer buffer: three arrays across the call, not 12–34
            # (see kernels.realtime_step); the work's views are where Python reads what the kernel wrote
            af, ai, lay, views = arena.pack(*parts)
            self._args = (af, ai, lay)
            self._packed, self._work = views[0], views[1]
            self._views = tuple(views) if self.step_form.kernel == "spatial" else None
            self._tau = self._work.sig[kernels.SIG_TAU, : self.n]
            self.backend = "numba"
            if warm:  # compile (or load from cache) now, not in the first control period
                note_compile(self._kernel)
                w = controller.init_state()
                zn, zm = np.zeros(self.n), np.zeros(self.m)
                self._advance(zn, zn, (zm, zm, zm), w, w.copy(), 0.0)
        self._w = controller.init_state()
        self._clock = 0.0  # step()'s time: k·dt after k steps since the last reset (a funnel's ρ(t))

    @property
    def compiled_parts(self):
        """``(Controller, ControllerWork, ChainSpatial, ChainSpatialWork)`` of the compiled step when it runs
        the spatial chain of a URDF arm (views of its arena), else ``None``: for a compiled loop that
        embeds this step (:mod:`adaptarm.compiled.loop_sampled`)."""
        return getattr(self, "_views", None)

    # ------------------------------------------------------------ state
    def init_state(self) -> np.ndarray:
        """A fresh copy of the controller's initial weights."""
        return self.controller.init_state()

    @property
    def weights(self) -> np.ndarray:
        """A copy of the weights held by :meth:`step`."""
        return self._w.copy()

    def reset(self, weights=None) -> None:
        """Start :meth:`step` again from the initial weights (or from ``weights``)."""
        self._w = self.init_state() if weights is None else _vec("weights", weights, self.n_state).copy()
        self._clock = 0.0

    # ------------------------------------------------------------ stepping
    def step(self, q, qd, ref, *legacy, out=None) -> np.ndarray:
        """τ for this sample, advancing the stepper's own weights by one period.

        ``out``: a float64 array of n numbers that receives τ and is returned — a loop that passes its own
        buffer (and float64 inputs) allocates no array per sample; without it τ is a fresh copy.

        The 0.1.0 form ``step(q, qd, x_d, ẋ_d, ẍ_d, state, out)`` (state in, next state written into
        ``out``) is still accepted for one minor version, with a ``DeprecationWarning``: it is
        :meth:`advance` with ``ref = (x_d, ẋ_d, ẍ_d)``.
        """
        if legacy:
            if len(legacy) != 4:
                raise TypeError("RealtimeStepper.step takes (q, qd, ref) — or the 0.1.0 form (q, qd, x_d, xd_d,"
                                f" xdd_d, state, out) — but got {3 + len(legacy)} arguments")
            warnings.warn("RealtimeStepper.step(q, qd, x_d, xd_d, xdd_d, state, out) is the 0.1.0 form; use"
                          " step(q, qd, (x_d, xd_d, xdd_d)) or advance(q, qd, ref, state, out) (CHANGELOG.md)",
                          DeprecationWarning, stacklevel=2)
            xdd_d, state, out = legacy[1], legacy[2], legacy[3]
            return self.advance(q, qd, (ref, legacy[0], xdd_d), state, out)
        n, m = self.n, self.m
        try:
            xd, vd, ad = ref
        except (TypeError, ValueError):
            raise ShapeError("ref: expected (x_d, ẋ_d, ẍ_d)") from None
        # the usual inputs (float64 vectors of the right length) pass these checks without a call; anything
        # else is converted or refused by _vec, as in advance. The stepper's own weights need no check.
        sn, sm, nd, f8 = (n,), (m,), np.ndarray, _F64
        if not (type(q) is nd and q.dtype is f8 and q.shape == sn):
            q = _vec("q", q, n)
        if not (type(qd) is nd and qd.dtype is f8 and qd.shape == sn):
            qd = _vec("qd", qd, n)
        if not (type(xd) is nd and xd.dtype is f8 and xd.shape == sm):
            xd = _vec("x_d", xd, m)
        if not (type(vd) is nd and vd.dtype is f8 and vd.shape == sm):
            vd = _vec("xd_d", vd, m)
        if not (type(ad) is nd and ad.dtype is f8 and ad.shape == sm):
            ad = _vec("xdd_d", ad, m)
        if out is not None and not (type(out) is nd and out.dtype is f8 and out.shape == sn):
            raise ShapeError(f"out: expected a float64 array of {n} numbers (τ), got"
                             f" {getattr(out, 'dtype', type(out).__name__)} {getattr(out, 'shape', '')}")
        w = self._w
        t = self._clock
        self._clock = t + self.dt
        if self._chain:  # x and J inside the kernel: one call, nothing else (the weights updated in place)
            self._work.sig[self._k.SIG_CLK, 0] = t
            self._kernel(q, qd, xd, vd, ad, w, w, self.dt, *self._args)
            if out is None:
                return self._tau.copy()
            np.copyto(out, self._tau)
            return out
        tau = self._advance(q, qd, (xd, vd, ad), w, w, t)
        if out is None:
            return tau
        np.copyto(out, tau)
        return out

    @property
    def time(self) -> float:
        """The time :meth:`step` evaluates its next sample at: k·dt after k steps since the last :meth:`reset`."""
        return self._clock

    def advance(self, q, qd, ref, state, out, t: float = 0.0) -> np.ndarray:
        """τ for this sample at time ``t`` (what a time-varying law, a funnel's ρ(t), reads); the next
        weights are written into ``out`` (may be ``state``)."""
        n, m = self.n, self.m
        q, qd = _vec("q", q, n), _vec("qd", qd, n)
        if len(ref) != 3:
            raise ShapeError("ref: expected (x_d, ẋ_d, ẍ_d)")
        ref = (_vec("x_d", ref[0], m), _vec("xd_d", ref[1], m), _vec("xdd_d", ref[2], m))
        state = np.asarray(state)
        if state.shape != (self.n_state,) or state.dtype != np.float64:
            raise ShapeError(f"state: expected a float64 array of {self.n_state} numbers (the controller state),"
                             f" got {state.dtype} {state.shape}")
        if not isinstance(out, np.ndarray) or out.shape != (self.n_state,) or out.dtype != np.float64:
            raise ShapeError(f"out: expected a float64 array of {self.n_state} numbers (the controller state)")
        if not np.isfinite(t):
            raise ShapeError(f"t: must be finite, got {t}")
        return self._advance(q, qd, ref, state, out, float(t))

    def _advance(self, q, qd, ref, state, out, t) -> np.ndarray:
        if self.backend == "numba":
            sig, J = self._work.sig, self._work.J
            sig[self._k.SIG_CLK, 0] = t
            if not self._chain:
                kin = self.controller.kinematics
                sig[0, : self.m] = kin.forward_kinematics(q)
                J[:, :] = kin.jacobian(q)
            self._kernel(q, qd, ref[0], ref[1], ref[2], state, out, self.dt, *self._args)
            return sig[self._k.SIG_TAU, : self.n].copy()
        res = self.controller.evaluate(t, q, qd, ref, state)
        np.add(state, self.dt * res.dw, out=out)
        self._last = res
        return np.array(res.tau, dtype=float)

    def last(self) -> StepOutput:
        """F_x, r, D̂_x, Ĉ_x, Ĝ_x of the last sample (copies)."""
        if self.backend == "numba":
            k = self._k
            sig, H = self._work.sig, self._work.H
            m = self.m
            return StepOutput(sig[k.SIG_F, :m].copy(), sig[k.SIG_R, :m].copy(), H[0].copy(), H[1].copy(),
                              H[2, :, 0].copy())
        r = self._last
        if r is None:
            raise ShapeError("no sample has been computed yet")
        return StepOutput(r.Fx.copy(), r.r.copy(), r.Dx_hat.copy(), r.Cx_hat.copy(), r.Gx_hat.copy())

    def check_inputs(self, q, qd, ref, state=None) -> None:
        """Finiteness checks of one sample's inputs (shapes are checked on every call anyway)."""
        for name, v in (("q", q), ("qd", qd), ("x_d", ref[0]), ("xd_d", ref[1]), ("xdd_d", ref[2]),
                        ("state", self._w if state is None else state)):
            if not np.all(np.isfinite(np.asarray(v, dtype=float))):
                raise ShapeError(f"{name}: contains NaN or inf")
