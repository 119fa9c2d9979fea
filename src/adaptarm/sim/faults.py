"""Faults and disturbances of a scenario: what the plant and the sensors do that the controller
does not know. All random parts are seeded and so reproducible; the description of every fault
is stored in the result (``result.info["faults"]``).

* sensor noise on q and q̇ — zero-mean Gaussian, standard deviations ``noise_q``/``noise_qd``,
  sample-and-hold at ``noise_dt`` (so it is a fixed function of time and every RK4 stage of a
  step sees the same value), seed ``seed``;
* measurement delay ``delay`` — the controller sees q(t − d), q̇(t − d) (cubic Hermite
  interpolation of the integrator's past steps; the state before t = 0 is the initial rest);
* torque saturation ``tau_max`` (scalar or per joint) — applied torques are clipped;
* an external force at the end effector, ``F(t) = step·[t ≥ step_time] + amplitude·sin(ω t)``,
  entering the plant as ``Jᵀ F``;
* joint friction ``τ_f = −F_v q̇ − F_c tanh(q̇/ε)`` (viscous and smoothed Coulomb).

Payload added and removed is a pair of :class:`~adaptarm.sim.events.PayloadChange` events;
wrong link lengths in the controller's kinematics are a controller option (``kinematics_lengths``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._checks import finite_array
from ..errors import ShapeError

__all__ = ["Faults"]


@dataclass(frozen=True, eq=False)
class Faults:
    noise_q: float = 0.0
    noise_qd: float = 0.0
    noise_dt: float = 1e-3
    seed: int = 0
    delay: float = 0.0
    tau_max: float | tuple | None = None
    ext_force_step: tuple | None = None
    ext_force_step_time: float = 0.0
    ext_force_amplitude: tuple | None = None
    ext_force_omega: float = 0.0
    viscous: float | tuple = 0.0
    coulomb: float | tuple = 0.0
    coulomb_eps: float = 0.01
    _noise: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        for name in ("noise_q", "noise_qd", "delay", "coulomb_eps"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ShapeError(f"faults.{name}: must be finite and >= 0, got {v}")
        if not (np.isfinite(self.noise_dt) and self.noise_dt > 0):
            raise ShapeError(f"faults.noise_dt: must be finite and > 0, got {self.noise_dt}")
        if self.coulomb_eps <= 0:
            raise ShapeError("faults.coulomb_eps: must be > 0")

    # ------------------------------------------------------------ queries
    @property
    def active(self) -> bool:
        return bool(self.noise_q or self.noise_qd or self.delay or self.tau_max is not None or self.has_ext_force
                    or np.any(np.asarray(self.viscous)) or np.any(np.asarray(self.coulomb)))

    @property
    def has_ext_force(self) -> bool:
        return self.ext_force_step is not None or self.ext_force_amplitude is not None

    @property
    def has_friction(self) -> bool:
        return bool(np.any(np.asarray(self.viscous)) or np.any(np.asarray(self.coulomb)))

    @property
    def only_sensing_and_saturation(self) -> bool:
        """Only sensor noise and torque saturation: what a plant that advances itself supports."""
        return not (self.delay or self.has_ext_force or self.has_friction)

    @property
    def has_noise(self) -> bool:
        return bool(self.noise_q or self.noise_qd)

    def noise_table(self, n: int, t_final: float) -> np.ndarray:
        """Seeded noise samples, one row ``[δq, δq̇]`` per ``noise_dt`` over ``[0, t_final]``."""
        key = (n, round(t_final, 12))
        if key not in self._noise:
            from ..limits import check_noise_size

            check_noise_size(t_final, self.noise_dt, n)
            rows = int(np.ceil(t_final / self.noise_dt)) + 2
            rng = np.random.default_rng(self.seed)
            tab = rng.standard_normal((rows, 2 * n))
            tab[:, :n] *= self.noise_q
            tab[:, n:] *= self.noise_qd
            self._noise[key] = tab
        return self._noise[key]

    def compiled_noise(self, n: int, t_final: float) -> np.ndarray:
        """The noise as the compiled loops read it (``nz`` of :mod:`adaptarm.compiled.spec`): row 0
        ``[noise_dt, on]``, then :meth:`noise_table`'s rows; a two-row "off" table without noise."""
        if not self.has_noise:
            return np.zeros((2, max(2, 2 * n)))
        tab = self.noise_table(n, t_final)
        nz = np.zeros((tab.shape[0] + 1, 2 * n))
        nz[0, :2] = (self.noise_dt, 1.0)
        nz[1:] = tab
        return nz

    def noise_at(self, t: float, n: int, t_final: float) -> np.ndarray:
        tab = self.noise_table(n, t_final)
        return tab[min(int(t / self.noise_dt), tab.shape[0] - 1)]

    def vector(self, name: str, n: int) -> np.ndarray:
        v = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,))
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ShapeError(f"faults.{name}: must be finite and >= 0")
        return np.array(v)

    def saturation(self, n: int) -> np.ndarray:
        if self.tau_max is None:
            return np.full(n, np.inf)
        v = finite_array("faults.tau_max", np.broadcast_to(np.asarray(self.tau_max, float), (n,)))
        if np.any(v <= 0):
            raise ShapeError("faults.tau_max: must be > 0")
        return v

    def ext_force(self, t: float, m: int) -> np.ndarray:
        f = np.zeros(m)
        if self.ext_force_step is not None and t >= self.ext_force_step_time:
            f += finite_array("faults.ext_force_step", self.ext_force_step, (m,))
        if self.ext_force_amplitude is not None:
            f += finite_array("faults.ext_force_amplitude", self.ext_force_amplitude, (m,)) * np.sin(self.ext_force_omega * t)
        return f

    def plant_torque(self, plant, t, q, qd, tau_applied) -> np.ndarray:
        """Torque reaching the arm's dynamics: applied torque, friction and the external force."""
        n = q.size
        out = tau_applied
        fv, fc = self.vector("viscous", n), self.vector("coulomb", n)
        if np.any(fv) or np.any(fc):
            out = out - fv * qd - fc * np.tanh(qd / self.coulomb_eps)
        if self.has_ext_force:
            out = out + plant.jacobian(q).T @ self.ext_force(t, plant.task_dim)
        return out

    def describe(self) -> dict:
        d = {k: getattr(self, k) for k in ("noise_q", "noise_qd", "noise_dt", "seed", "delay", "tau_max",
                                           "ext_force_step", "ext_force_step_time", "ext_force_amplitude",
                                           "ext_force_omega", "viscous", "coulomb", "coulomb_eps")}
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}
