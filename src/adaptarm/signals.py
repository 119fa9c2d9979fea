"""The one table of recorded signals: name, shape, unit, meaning and when it is recorded.

Everything that knows about signals is derived from :data:`TABLE`: the result container's
documentation and its file checks (:mod:`adaptarm.results`), the size estimate of a run
(:mod:`adaptarm.limits`), the numpy recorder (:mod:`adaptarm.sim.recorder`) and the column
offsets of the compiled recorder (:func:`columns`, read by the kernels through named indices).
``tests/test_signals.py`` fails when one of them drifts from the table.

Shapes are symbolic: ``"n"`` a vector over the joints, ``"m"`` a vector over the task rows,
``"1"`` a scalar per sample. ``when``:

* ``"always"`` — every recorded sample;
* ``"analysis"`` — the plant's own task-space quantities (D_x, C_x, G_x, eq. 4.3–4.5, and V_r):
  every sample with ``record_analysis = true``, else at the final sample only (NaN before it);
* ``"ideal"`` — only when the plant's ideal network weights are given (the full Lyapunov function
  (5.9)); NaN otherwise, and never on the compiled path;
* ``"composite"`` — only with composite learning (its prediction error); NaN otherwise;
* ``"constraints"`` — only with ``controller.constraints`` (the task-error bound), numpy path; NaN
  otherwise and on unconstrained axes.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Signal", "TABLE", "SIGNALS", "NAMES", "VECTORS", "width", "shape", "columns", "sample_width"]


class Signal(NamedTuple):
    name: str
    shape: str  # "n", "m" or "1"
    unit: str
    description: str
    when: str = "always"  # "always", "analysis", "ideal", "composite" or "constraints"


#: The recorded signals, in the order of the compiled recorder's columns (after the time ``t``).
TABLE: tuple[Signal, ...] = (
    Signal("q", "n", "rad (m for a prismatic joint)", "joint positions"),
    Signal("qd", "n", "rad/s (m/s)", "joint velocities"),
    Signal("tau", "n", "N·m (N)", "joint torques applied"),
    Signal("x", "m", "m (rad for orientation rows)", "task position from the plant's kinematics"),
    Signal("xdot", "m", "m/s (rad/s)", "task velocity J q̇ from the plant's kinematics"),
    Signal("x_d", "m", "m (rad)", "desired task position"),
    Signal("xdot_d", "m", "m/s (rad/s)", "desired task velocity"),
    Signal("Fx", "m", "N (N·m)", "task-space force commanded (eq. 5.4)"),
    Signal("r", "m", "m/s (rad/s)", "filtered error r (eq. 5.3), controller's view"),
    Signal("e", "m", "m (rad)", "task position error x_d - x (eq. 5.1), true"),
    Signal("Gx_hat", "m", "N (N·m)", "network estimate Ĝ_x"),
    Signal("Gx", "m", "N (N·m)", "plant's G_x (eq. 4.5)", "analysis"),
    Signal("Dx_norm", "1", "kg (task-space inertia)", "Frobenius norm of the plant's D_x (eq. 4.3)", "analysis"),
    Signal("Dx_hat_norm", "1", "kg", "Frobenius norm of the network estimate D̂_x"),
    Signal("Cx_norm", "1", "kg/s", "Frobenius norm of the plant's C_x (eq. 4.4)", "analysis"),
    Signal("Cx_hat_norm", "1", "kg/s", "Frobenius norm of Ĉ_x"),
    Signal("Gx_norm", "1", "N", "Euclidean norm of the plant's G_x (eq. 4.5)", "analysis"),
    Signal("Gx_hat_norm", "1", "N", "Euclidean norm of Ĝ_x"),
    Signal("V_r", "1", "J", "r-part of the Lyapunov function, ½ rᵀ D_x r (eq. 5.9)", "analysis"),
    Signal("weight_norm", "1", "-", "Euclidean norm of the controller's weight vector"),
    Signal("payload", "1", "kg", "payload mass carried by the plant"),
    Signal("cond_J", "1", "-", "condition number of the plant's Jacobian"),
    Signal("Dx_err", "1", "kg", "learned-model error ‖D̂_x − D_x‖_F at the current state (D_x symmetrised)", "analysis"),
    Signal("Cx_err", "1", "kg/s", "learned-model error ‖Ĉ_x − C_x‖_F at the current state", "analysis"),
    Signal("Gx_err", "1", "N", "learned-model error ‖Ĝ_x − G_x‖ at the current state", "analysis"),
    Signal("Cxv_norm", "1", "N", "norm of the plant's Coriolis and centrifugal task force ‖C_x ẋ‖", "analysis"),
    Signal("Cxv_err", "1", "N", "learned Coriolis force error ‖(Ĉ_x − C_x)ẋ‖: the part of Ĉ_x forces identify", "analysis"),
    Signal("V", "1", "J", "full Lyapunov function (5.9) when ideal weights are given, else NaN", "ideal"),
    Signal("prediction_error", "m", "N (N·m)", "composite learning's prediction error ε = H[F_x] − ŵᵀφ_f", "composite"),
    Signal("bound", "m", "m (rad)", "the task-error bound per axis: the funnel ρ(t) or the barrier's k_b (NaN: free axis)",
           "constraints"),
)

#: the ``when`` kinds the compiled recorder never writes (their columns are left out of its matrix)
NOT_COMPILED = ("ideal", "constraints")

#: ``{name: description}`` of every signal (the documentation of :class:`~adaptarm.results.SimulationResult`).
SIGNALS: dict[str, str] = {s.name: s.description for s in TABLE}
NAMES: tuple[str, ...] = tuple(s.name for s in TABLE)
#: The signals with one column per joint or task row (2-D in a result), the rest are 1-D.
VECTORS: tuple[str, ...] = tuple(s.name for s in TABLE if s.shape != "1")
_BY_NAME = {s.name: s for s in TABLE}


def width(sig: Signal | str, n: int, m: int) -> int:
    """Columns of one signal for an arm of ``n`` joints and an ``m``-D task."""
    s = _BY_NAME[sig] if isinstance(sig, str) else sig
    return {"n": n, "m": m, "1": 1}[s.shape]


def shape(name: str, samples: int, n: int, m: int) -> tuple[int, ...]:
    """The array shape of a recorded signal with ``samples`` rows."""
    s = _BY_NAME[name]
    return (samples,) if s.shape == "1" else (samples, width(s, n, m))


def sample_width(n: int, m: int) -> int:
    """Numbers recorded per sample: the time and every signal."""
    return 1 + sum(width(s, n, m) for s in TABLE)


def columns(n: int, m: int, *, compiled: bool = False) -> dict[str, tuple[int, int]]:
    """``{name: (first column, width)}`` of a recording matrix whose column 0 is the time.

    ``compiled=True`` leaves out the ``"ideal"`` and ``"constraints"`` signals, which the compiled recorder never
    writes; the kernels read these offsets by the named indices of :mod:`adaptarm.compiled.spec`.
    """
    out = {"t": (0, 1)}
    c = 1
    for s in TABLE:
        if compiled and s.when in NOT_COMPILED:
            continue
        w = width(s, n, m)
        out[s.name] = (c, w)
        c += w
    out["_width"] = (c, 0)
    return out
