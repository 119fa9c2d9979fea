r"""Planar n-link revolute arm built from physical link parameters.

Link :math:`i` (0-based) has length :math:`l_i`, mass :math:`m_i`, centre of mass at
distance :math:`c_i` from its joint along the link and inertia :math:`I_i` about its
centre of mass. Joint angles are relative; the absolute angle of link :math:`i` is
:math:`\phi_i = \sum_{h \le i} q_h` (so :math:`\phi = S^T q` with
:math:`S_{jk} = [j \le k]`), measured from the x axis; gravity acts along −y.

Every mass (links and the tip payload) is a body on link :math:`i` at distance
:math:`d` with lever vector :math:`c_k = l_k` (k < i), :math:`c_i = d`, 0 beyond.
Summing :math:`m\,J_v^T J_v + I\,J_\omega^T J_\omega` over bodies gives the closed form

.. math:: D(q) = S\,(M_c \circ \cos(\phi_k - \phi_{k'}))\,S^T + I_c,

with constant :math:`M_c = \sum_b m_b c_b c_b^T` and :math:`I_c = \sum_b I_b s_b s_b^T`
(:math:`s_b` = joints that move body b). :math:`\partial D/\partial q` follows in the same
form and :math:`C` is built from the Christoffel symbols
:math:`c_{ijk} = \tfrac12(\partial_{q_i} D_{kj} + \partial_{q_j} D_{ki} - \partial_{q_k} D_{ij})`
(Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*, §7.3), so
:math:`\dot D - 2C` is skew-symmetric. Potential :math:`U = g\sum_k w_k \sin\phi_k`,
:math:`w = \sum_b m_b c_b`.

Tasks: ``"position"`` — tip position (2-D); ``"pose"`` — tip position and the tip's
absolute angle :math:`\phi_{n-1}` (3-D). The payload is a point mass at the tip
(optionally with its own inertia ``payload_inertia``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .._checks import finite_array
from ..errors import ShapeError
from .base import RobotModel

__all__ = ["PlanarArm"]


@dataclass(frozen=True, eq=False)
class PlanarArm(RobotModel):
    """Planar n-link arm; per-link ``lengths``, ``masses``, ``com`` (distance from joint), ``inertias``."""

    lengths: tuple
    masses: tuple
    com: tuple | None = None
    inertias: tuple | None = None
    payload: float = 0.0
    payload_inertia: float = 0.0
    g: float = 9.81
    task: str = "position"
    limits: tuple | None = None  # one (lower, upper) per joint [rad], or None: no limits
    n_joints: int = field(init=False)
    task_dim: int = field(init=False)

    def __post_init__(self):
        l = finite_array("lengths", self.lengths, (None,))
        n = l.shape[0]
        if n < 1 or np.any(l <= 0):
            raise ShapeError("lengths: need at least one link, every length positive")
        m = finite_array("masses", self.masses, (n,))
        if np.any(m <= 0):
            raise ShapeError("masses: every link mass must be positive")
        c = l / 2 if self.com is None else finite_array("com", self.com, (n,))
        inertia = m * l**2 / 12 if self.inertias is None else finite_array("inertias", self.inertias, (n,))
        if np.any(inertia < 0):
            raise ShapeError("inertias: must be non-negative")
        if not (np.isfinite(self.payload) and self.payload >= 0):
            raise ShapeError("payload: must be a non-negative finite mass")
        if not (np.isfinite(self.payload_inertia) and self.payload_inertia >= 0):
            raise ShapeError("payload_inertia: must be non-negative and finite")
        if self.task not in ("position", "pose"):
            raise ShapeError(f"task: expected 'position' or 'pose', got {self.task!r}")
        if self.limits is not None:
            lim = np.asarray(self.limits, dtype=float)
            if lim.shape != (n, 2) or np.any(np.isnan(lim)) or np.any(lim[:, 1] <= lim[:, 0]):
                raise ShapeError(f"limits: expected one [lower, upper] per joint ({n}), lower < upper, got"
                                 f" {np.asarray(self.limits).tolist()}")
            object.__setattr__(self, "limits", tuple((float(a), float(b)) for a, b in lim))
        for name, arr in (("lengths", l), ("masses", m), ("com", c), ("inertias", inertia)):
            object.__setattr__(self, name, tuple(float(v) for v in arr))
        object.__setattr__(self, "n_joints", n)
        object.__setattr__(self, "task_dim", 2 if self.task == "position" else 3)
        from .kinematics import PlanarKinematics

        object.__setattr__(self, "_kin", PlanarKinematics(self.lengths, self.task))

        # constant body sums (see module docstring)
        S = np.triu(np.ones((n, n)))
        Mc = np.zeros((n, n))
        Ic = np.zeros((n, n))
        w = np.zeros(n)
        bodies = [(i, c[i], m[i], inertia[i]) for i in range(n)]
        if self.payload > 0 or self.payload_inertia > 0:
            bodies.append((n - 1, l[n - 1], self.payload, self.payload_inertia))
        for i, d, mass, I in bodies:
            lever = np.where(np.arange(n) < i, l, 0.0)
            lever[i] = d
            Mc += mass * np.outer(lever, lever)
            s = (np.arange(n) <= i).astype(float)
            Ic += I * np.outer(s, s)
            w += mass * lever
        # [l <= k] indicator used by dD/dq: ind[l, k]
        ind = (np.arange(n)[:, None] <= np.arange(n)[None, :]).astype(float)
        object.__setattr__(self, "_S", S)
        object.__setattr__(self, "_Mc", Mc)
        object.__setattr__(self, "_Ic", Ic)
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_ind", ind)
        object.__setattr__(self, "_l", l)

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` per joint (±inf without ``limits``)."""
        if self.limits is None:
            return np.full(self.n_joints, -np.inf), np.full(self.n_joints, np.inf)
        lim = np.asarray(self.limits, dtype=float)
        return lim[:, 0].copy(), lim[:, 1].copy()

    # ------------------------------------------------------------ dynamics
    def _phi(self, q):
        return np.cumsum(q)

    def mass_matrix(self, q):
        phi = self._phi(q)
        dphi = phi[:, None] - phi[None, :]
        return self._S @ (self._Mc * np.cos(dphi)) @ self._S.T + self._Ic

    def mass_matrix_derivatives(self, q) -> np.ndarray:
        """``dD[l] = ∂D/∂q_l`` as an ``n × n × n`` array."""
        phi = self._phi(q)
        dphi = phi[:, None] - phi[None, :]
        base = -self._Mc * np.sin(dphi)  # (k, k')
        # d(phi_k - phi_k')/dq_l = [l<=k] - [l<=k']
        sel = self._ind[:, :, None] - self._ind[:, None, :]  # (l, k, k')
        inner = base[None, :, :] * sel
        return np.einsum("jk,lkm,hm->ljh", self._S, inner, self._S)

    def coriolis_matrix(self, q, qd):
        dD = self.mass_matrix_derivatives(q)  # dD[i, k, j] = d D_kj / d q_i
        t1 = np.einsum("ikj,i->kj", dD, qd)
        t2 = np.einsum("jki,i->kj", dD, qd)
        t3 = np.einsum("kij,i->kj", dD, qd)
        return 0.5 * (t1 + t2 - t3)

    def gravity(self, q):
        phi = self._phi(q)
        return self.g * (self._S @ (self._w * np.cos(phi)))

    def potential_energy(self, q):
        return float(self.g * self._w @ np.sin(self._phi(q)))

    # ------------------------------------------------------------ kinematics
    def forward_kinematics(self, q):
        return self._kin.forward_kinematics(q)

    def jacobian(self, q):
        return self._kin.jacobian(q)

    def jacobian_dot(self, q, qd):
        return self._kin.jacobian_dot(q, qd)

    @property
    def position_dims(self) -> int:
        return 2

    def chain_parameters(self) -> dict:
        """Constant sums :math:`M_c, I_c, w` with lengths, g and task (used by the compiled path)."""
        return {"Mc": self._Mc.copy(), "Ic": self._Ic.copy(), "w": self._w.copy(), "lengths": self._l.copy(),
                "g": float(self.g), "pose": self.task == "pose"}

    # ------------------------------------------------------------ payload
    def with_payload(self, mass):
        return replace(self, payload=float(mass))

    def with_task(self, task: str) -> "PlanarArm":
        return replace(self, task=task)

    def with_lengths(self, lengths) -> "PlanarArm":
        return replace(self, lengths=tuple(lengths))

    def describe(self):
        return {
            **super().describe(),
            "lengths": list(self.lengths),
            "masses": list(self.masses),
            "com": list(self.com),
            "inertias": list(self.inertias),
            "payload": self.payload,
            "payload_inertia": self.payload_inertia,
            "g": self.g,
            "task": self.task,
        }
