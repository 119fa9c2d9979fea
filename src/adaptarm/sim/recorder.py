"""The numpy loop's recorder: one preallocated row per recorded sample, columns from the signal table.

Both discretisations record through :class:`Recorder` (the compiled loop has its twin in
:mod:`adaptarm.compiled.loop`, with the same columns from :func:`adaptarm.signals.columns`). A
sample is recorded from what the loop has at that instant: the true joint state, the reference,
the torque the actuators applied, the controller's output (F_x, r, D̂_x, Ĉ_x, Ĝ_x) and its state.
The plant's own task-space quantities D_x, C_x, G_x (eq. 4.3–4.5) and V_r come from an *analysis
model* of the plant, when there is one, at every sample or (``analysis=False``) at the final one.
"""

from __future__ import annotations

import math

import numpy as np

from .. import signals
from ..taskspace import task_space_dynamics

__all__ = ["Recorder", "CompiledAnalysis"]



def _norm(a) -> float:
    """Euclidean (Frobenius) norm by one dot product: a fifth of ``np.linalg.norm``'s cost per sample."""
    return math.sqrt(float(np.vdot(a, a)))


class Recorder:
    """Preallocated signal arrays (:data:`adaptarm.signals.TABLE`), at most ``rows`` samples.

    ``cond`` computes the Jacobian's 2-norm condition number where the analysis does not (a
    compiled one on the compiled path; ``np.linalg.cond`` by default); ``lyapunov(w)`` the weight
    part of the full Lyapunov function (5.9) when the ideal weights are known.
    """

    def __init__(self, rows: int, n: int, m: int, *, n_weights=None, analysis: bool = True, cond=None,
                 lyapunov=None, compiled_analysis=None):
        self.sig = {name: np.full(signals.shape(name, rows, n, m), np.nan) for name in signals.NAMES}
        self.t = np.zeros(rows)
        self.i = 0
        self.analysis = analysis
        self.n_weights = n_weights  # the weight part of the controller state (None: all of it)
        self.cond = cond if cond is not None else (lambda J: float(np.linalg.cond(J)))
        self.lyapunov = lyapunov
        self.compiled_analysis = compiled_analysis  # a CompiledAnalysis, used for the models it covers

    def __call__(self, t, q, qd, ref, tau, out, w, *, kinematics, model=None, payload=np.nan, final=False):
        """Record one sample. ``kinematics`` gives x and J when there is no analysis ``model``."""
        i, S = self.i, self.sig
        full = self.analysis or final
        fast = None if (self.compiled_analysis is None or model is None) else \
            self.compiled_analysis(model, q, qd, out.r, full)
        if fast is not None:
            x, J, A = fast
        else:
            src = model if model is not None else kinematics
            x = src.forward_kinematics(q)
            J = src.jacobian(q)
        x_d, v_d, _ = ref
        r = out.r
        self.t[i] = t
        S["q"][i], S["qd"][i], S["tau"][i], S["x"][i], S["xdot"][i] = q, qd, tau, x, J @ qd
        S["x_d"][i], S["xdot_d"][i], S["Fx"][i], S["r"][i], S["e"][i] = x_d, v_d, out.Fx, r, x_d - x
        Gh = getattr(out, "Gx_hat", None)
        if Gh is not None:
            S["Gx_hat"][i] = Gh
            S["Gx_hat_norm"][i] = _norm(Gh)  # Euclidean; Frobenius for the matrices
            S["Dx_hat_norm"][i] = _norm(out.Dx_hat)
            S["Cx_hat_norm"][i] = _norm(out.Cx_hat)
        V_r = np.nan
        if fast is not None:
            S["cond_J"][i] = A[0]
            if full:
                S["Dx_norm"][i], S["Cx_norm"][i], S["Gx_norm"][i], V_r = A[1], A[2], A[3], A[4]
                S["Gx"][i] = A[5:]
                if math.isfinite(A[1]):
                    Dx, Cx = self.compiled_analysis.matrices()
                    S["Cxv_norm"][i] = _norm(Cx @ S["xdot"][i])
                    if Gh is not None:
                        self._model_errors(i, out, Dx, Cx, A[5:])
        elif model is not None and full:
            ts = task_space_dynamics(model, q, qd, on_singular="nan")
            S["Gx"][i] = ts.Gx
            S["Dx_norm"][i], S["Cx_norm"][i], S["Gx_norm"][i] = _norm(ts.Dx), _norm(ts.Cx), _norm(ts.Gx)
            V_r = 0.5 * float(r @ ts.Dx @ r)
            S["cond_J"][i] = ts.cond
            S["Cxv_norm"][i] = _norm(ts.Cx @ S["xdot"][i])
            if Gh is not None:
                self._model_errors(i, out, ts.Dx, ts.Cx, ts.Gx)
        else:
            S["cond_J"][i] = self.cond(J)
        S["V_r"][i] = V_r
        if self.lyapunov is not None:
            S["V"][i] = V_r + self.lyapunov(w)
        S["weight_norm"][i] = _norm(w[: self.n_weights])
        pe = getattr(out, "prediction_error", None)
        if pe is not None:
            S["prediction_error"][i] = pe
        bd = getattr(out, "bound", None)
        if bd is not None:
            S["bound"][i] = np.where(np.isinf(bd), np.nan, bd)
        S["payload"][i] = payload
        self.i = i + 1

    def _model_errors(self, i, out, Dx, Cx, Gx) -> None:
        """The learned model's errors at sample ``i``: ‖D̂_x − D_x‖_F (D_x symmetrised, as its norm),
        ‖Ĉ_x − C_x‖_F, ‖Ĝ_x − G_x‖, ‖(Ĉ_x − C_x)ẋ‖ (NaN where the analysis is, at a singular J)."""
        S = self.sig
        S["Dx_err"][i] = _norm(out.Dx_hat - 0.5 * (Dx + Dx.T))
        S["Cx_err"][i] = _norm(out.Cx_hat - Cx)
        S["Cxv_err"][i] = _norm((out.Cx_hat - Cx) @ S["xdot"][i])
        S["Gx_err"][i] = _norm(out.Gx_hat - Gx)

    def extend(self, block, cols: dict) -> None:
        """Append the rows of a compiled recording matrix (``cols`` from :func:`adaptarm.signals.columns` with
        ``compiled=True``; the signals it leaves out stay NaN)."""
        k, i = block.shape[0], self.i
        self.t[i: i + k] = block[:, 0]
        for name, (c, w) in cols.items():
            target = self.sig.get(name)
            if target is not None:
                target[i: i + k] = block[:, c: c + w] if name in signals.VECTORS else block[:, c]
        self.i = i + k

    @property
    def last_t(self) -> float:
        return float(self.t[self.i - 1]) if self.i else 0.0

    def times(self) -> np.ndarray:
        return self.t[: self.i].copy()

    def signals(self) -> dict:
        return {k: v[: self.i].copy() for k, v in self.sig.items()}


class CompiledAnalysis:
    """The recorder's x, J and task-space analysis of a Pinocchio arm from the compiled spatial chain
    (:func:`adaptarm.compiled.kernels.spatial_analysis`): one kernel call per sample instead of the
    Pinocchio calls and finite differences of :func:`~adaptarm.taskspace.task_space_dynamics`.
    Returns ``None`` for a model it does not cover (the recorder then takes the numpy path)."""

    def __init__(self, n: int, m: int, max_cond: float):
        from ..compiled import chain_spatial, kernels

        self._k, self._cs = kernels, chain_spatial
        M = max(n, m)
        self.max_cond = float(max_cond)
        self.chw = chain_spatial.work_arrays(n)
        self.pw, self.pm, self.dD = np.zeros((12, M)), np.zeros((12, M, M)), np.zeros((n, n, n))
        self.x, self.A = np.zeros(m), np.zeros(5 + m)
        from ..compiled.spec import M_J

        self.J = self.pm[M_J, :m, :n]  # where the kernel writes J

    def __call__(self, model, q, qd, r, full: bool):
        ch, _ = self._cs.from_robot(model)
        if ch is None or self._cs.task_rows(ch) != self.x.size:
            return None
        A = self.A
        self._k.spatial_analysis(ch, np.ascontiguousarray(q, float), np.ascontiguousarray(qd, float),
                                 np.ascontiguousarray(r, float), bool(full), self.max_cond, self.chw, self.pw, self.pm,
                                 self.dD, self.x, A[5:], A[:5])
        return self.x.copy(), self.J.copy(), A

    def matrices(self):
        """The plant's D_x and C_x of the last call (valid when its ‖D_x‖ is finite)."""
        from ..compiled.spec import M_CX, M_DX

        m = self.x.size
        return self.pm[M_DX, :m, :m].copy(), self.pm[M_CX, :m, :m].copy()
