r"""What every reference kind is and says: the :class:`Reference` base, its compiled form, and the
registry of kinds keyed by their config tag.

A reference gives :math:`x_d, \dot x_d, \ddot x_d` (the controller's eq. 5.1–5.4 need all three) and
declares what the rest of the code would otherwise infer by name:

* ``dim`` — its number of task coordinates;
* ``smoothness`` — how many times it is continuously differentiable (the controllers need ≥ 2);
* ``compiled_form()`` — the arrays of :class:`CompiledReference` the kernels evaluate, or ``None``;
* ``waypoints()`` — ``(times, points)`` a pre-run check names in its refusals (empty for a curve);
* ``describe()`` — a JSON-able description stored in results.

**One compiled form for all kinds.** The kernels (``compiled/loop.py``, ``ref_eval``) evaluate one
additive form,

.. math:: x_d(t) = c + \text{circle}(t) + \sum_j A_j \sin(\omega_j t + \varphi_j)\,\mathbf e_{a_j} + p(t),

where :math:`p` is a piecewise polynomial — breakpoints and power-basis coefficients in one table
— which covers splines and recorded files; unused parts are empty. Each kind fills only its own
parts, so the numpy ``evaluate`` and the kernel compute the same sums in the same order (pinned to
1e-12 by the tests).

**Kinds plug in.** A kind's module registers one builder with :func:`reference_kind`; the builder
takes the kind's validated config table and a :class:`ReferenceContext` (task size, the start pose,
the controller's kinematics, the config's folder) and returns the reference. A new kind is its
module here and its config class in ``experiments/config.py``; ``tests/test_kinds.py`` checks that the
registered tags equal the config's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError

__all__ = ["Reference", "CompiledReference", "compiled_reference", "ReferenceContext", "reference_kind",
           "build_reference", "reference_kinds", "anchor", "pp_evaluate", "pp_evaluate_many",
           "evaluate_along"]


class Reference:
    """Base class: ``evaluate(t) -> (x_d, ẋ_d, ẍ_d)``, each of length :attr:`dim`.

    ``smoothness`` is how many times the path is continuously differentiable; the controllers
    need ẍ_d, so the simulator refuses references with ``smoothness < 2``.
    """

    dim: int
    smoothness: int = 2

    def evaluate(self, t: float):  # pragma: no cover - interface
        raise NotImplementedError

    def evaluate_many(self, ts):
        """``(X_d, Ẋ_d, Ẍ_d)``, each ``(len(ts), dim)``: :meth:`evaluate` at every time of ``ts`` (a kind may
        compute them at once; the values are its :meth:`evaluate`'s)."""
        rows = [self.evaluate(float(t)) for t in np.asarray(ts, dtype=float).reshape(-1)]
        if not rows:
            return tuple(np.zeros((0, int(self.dim))) for _ in range(3))
        return tuple(np.array([np.asarray(r[j], float).reshape(-1) for r in rows]) for j in range(3))

    def compiled_form(self):
        """The :class:`CompiledReference` the kernels evaluate, or ``None`` (numpy path only)."""
        return None

    def waypoints(self):
        """``(times, points)`` of the points a user named (empty arrays for a curve)."""
        return np.zeros(0), np.zeros((0, self.dim))

    def describe(self) -> dict:
        return {"type": type(self).__name__}


class CompiledReference(NamedTuple):
    """The compiled reference (``compiled.spec.Reference``): one additive form for every kind.

    * ``refc`` (m,) — the constant part c;
    * ``refp`` [ρ, ω, φ, a₀, a₁] — a circle of radius ρ on axes a₀, a₁ (ρ = 0: none);
    * ``sines`` (S, 4) — rows [axis, A, ω, φ] of A sin(ωt + φ) on that axis;
    * ``knots`` (K + 1,) and ``coef`` (K, order, m) — a piecewise polynomial in the power basis of
      the local time s = t − knots[i], highest degree first (scipy's ``PPoly`` layout); K = 0: none;
    * ``ppar`` [periodic] — 1: t is wrapped into [knots[0], knots[K]); 0: held outside it.
    """

    refc: np.ndarray
    refp: np.ndarray
    sines: np.ndarray
    knots: np.ndarray
    coef: np.ndarray
    ppar: np.ndarray


def compiled_reference(m: int, *, center=None, circle=None, sines=None, knots=None, coef=None,
                       periodic: bool = False) -> CompiledReference:
    """A :class:`CompiledReference` with the parts given and the others empty (contiguous float arrays)."""
    f = lambda a, shape: np.ascontiguousarray(np.zeros(shape) if a is None else a, dtype=float)
    return CompiledReference(
        f(center, (m,)), f(circle, (5,)), f(sines, (0, 4)).reshape(-1, 4), f(knots, (0,)),
        f(coef, (0, 1, m)), np.array([1.0 if periodic else 0.0]),
    )


def pp_evaluate(knots: np.ndarray, coef: np.ndarray, periodic: bool, t: float):
    """Value, first and second derivative of a piecewise polynomial at ``t`` — the numpy twin of the
    kernel's ``pp_eval`` (same Horner order, same segment rule). Outside ``[knots[0], knots[-1]]``
    the polynomial is held at its end value with zero derivatives, or wrapped when ``periodic``."""
    K, order = coef.shape[0], coef.shape[1]
    t0, t1 = float(knots[0]), float(knots[K])
    tt = float(t)
    held = False
    if periodic:
        P = t1 - t0
        tt = tt - P * np.floor((tt - t0) / P)
    elif tt >= t1:
        tt, held = t1, True
    elif tt < t0:
        tt, held = t0, True
    i = int(np.searchsorted(knots, tt, side="right")) - 1
    i = min(max(i, 0), K - 1)
    s = tt - float(knots[i])
    c = coef[i]
    x = c[0].copy()
    for k in range(1, order):
        x = x * s + c[k]
    v = np.zeros(c.shape[1])
    a = np.zeros(c.shape[1])
    if not held:
        if order > 1:
            v = (order - 1) * c[0]
            for k in range(1, order - 1):
                v = v * s + (order - 1 - k) * c[k]
        if order > 2:
            a = (order - 1) * (order - 2) * c[0]
            for k in range(1, order - 2):
                a = a * s + (order - 1 - k) * (order - 2 - k) * c[k]
    return x, v, a


def evaluate_along(reference, ts):
    """``(X_d, Ẋ_d, Ẍ_d)`` of any reference at every time of ``ts`` (each ``(len(ts), dim)``): its own
    ``evaluate_many`` where it has one, else its ``evaluate`` time by time."""
    many = getattr(reference, "evaluate_many", None)
    return many(ts) if many is not None else Reference.evaluate_many(reference, ts)


def pp_evaluate_many(knots: np.ndarray, coef: np.ndarray, periodic: bool, ts):
    """:func:`pp_evaluate` at every time of ``ts`` at once: ``(X, V, A)``, each ``(len(ts), m)``, the same
    numbers (the same segment rule and the same Horner order, elementwise)."""
    K, order = coef.shape[0], coef.shape[1]
    t0, t1 = float(knots[0]), float(knots[K])
    tt = np.array(ts, dtype=float).reshape(-1)
    held = np.zeros(tt.shape, dtype=bool)
    if periodic:
        P = t1 - t0
        tt = tt - P * np.floor((tt - t0) / P)
    else:
        held = (tt >= t1) | (tt < t0)
        tt = np.where(tt >= t1, t1, np.where(tt < t0, t0, tt))
    i = np.clip(np.searchsorted(knots, tt, side="right") - 1, 0, K - 1)
    s = (tt - knots[i])[:, None]
    c = coef[i]  # (S, order, m)
    x = c[:, 0].copy()
    for k in range(1, order):
        x = x * s + c[:, k]
    v = np.zeros_like(x)
    a = np.zeros_like(x)
    if order > 1:
        v = (order - 1) * c[:, 0]
        for k in range(1, order - 1):
            v = v * s + (order - 1 - k) * c[:, k]
    if order > 2:
        a = (order - 1) * (order - 2) * c[:, 0]
        for k in range(1, order - 2):
            a = a * s + (order - 1 - k) * (order - 2 - k) * c[:, k]
    v[held] = 0.0
    a[held] = 0.0
    return x, v, a


@dataclass(frozen=True)
class ReferenceContext:
    """What a reference builder may know of the run: the task's size, the start pose ``x0 = x(q0)``,
    the task's position rows, the controller's kinematics (``forward_kinematics``; ``R0`` for a pose
    task's orientation coordinates) and the start ``q0``."""

    task_dim: int
    x0: np.ndarray
    position_dims: int
    kinematics: object = None
    q0: np.ndarray | None = None
    horizon: float | None = None


_KINDS: dict[str, Callable] = {}


def reference_kind(tag: str):
    """Register ``builder(cfg, ctx) -> Reference`` for the config tag ``reference.type = tag``."""

    def register(builder):
        if tag in _KINDS:
            raise ValueError(f"reference kind {tag!r} registered twice")
        _KINDS[tag] = builder
        return builder

    return register


def reference_kinds() -> tuple[str, ...]:
    """The registered tags, in registration order."""
    return tuple(_KINDS)


def build_reference(cfg, ctx: ReferenceContext) -> Reference:
    """The reference of a validated ``reference`` config table, by its kind's builder."""
    builder = _KINDS.get(cfg.type)
    if builder is None:
        raise ConfigError("reference.type", f"unknown reference kind {cfg.type!r}; known: {', '.join(_KINDS)}")
    return builder(cfg, ctx)


def anchor(value, offset, x0, m: int, field: str):
    """A reference point: a list of ``m`` coordinates, or ``"start"`` = x(q0) (+ ``offset``)."""
    if isinstance(value, str):  # "start"
        point = np.array(x0, dtype=float)
        if offset is not None:
            if len(offset) != m:
                raise ConfigError("reference.offset", f"the task is {m}-D, the offset has {len(offset)} entries")
            point = point + np.asarray(offset, dtype=float)
        return tuple(float(v) for v in point)
    if offset is not None:
        raise ConfigError("reference.offset", f"an offset needs {field} = \"start\"")
    if len(value) != m:
        raise ConfigError(f"reference.{field}", f"the task is {m}-D, the {field} has {len(value)} entries")
    return tuple(float(v) for v in value)
