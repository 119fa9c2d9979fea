r"""The contracts between the parts: what a controller, a plant, a stepper and a reference must offer.

Each is a :class:`typing.Protocol` (``runtime_checkable``, so ``isinstance`` checks the members
exist); ``tests/test_protocols.py`` checks that every shipped implementation satisfies its
protocol, so a contract that was only readable in the code is now stated once, here.

* :class:`Kinematics` — what the paper's controller needs of an arm: x(q) and J(q) (Section IV).
* :class:`Controller` — ``init_state()`` and ``evaluate(t, q, q̇, (x_d, ẋ_d, ẍ_d), state) ->
  ControlOutput``: state in, state out (the state derivative is part of the output).
* :class:`ControlOutput` — everything one evaluation computes (τ, F_x, the weight derivative and
  the tracking signals of eq. 5.1–5.4), returned by every controller.
* :class:`Plant` — reset, advance one period under a held torque, report q and q̇.
* :class:`Stepper` — how the one loop (:mod:`adaptarm.sim.loop`) advances: the continuous
  co-simulation and the sampled-data zero-order hold implement it.
* :class:`TaskReference` — x_d(t) with its derivatives and its declarations (dimension,
  smoothness, compiled form).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = ["ControlOutput", "Kinematics", "Controller", "Plant", "Stepper", "TaskReference"]


class ControlOutput(NamedTuple):
    """Everything one evaluation of a controller computes."""

    tau: np.ndarray  # joint torques J^T F_x
    Fx: np.ndarray  # task-space force (5.4)
    dw: np.ndarray  # weight derivative (5.6)–(5.8), zero when adaptation is off
    x: np.ndarray  # task position from the controller's kinematics
    xdot: np.ndarray  # J q̇
    e: np.ndarray  # (5.1)
    r: np.ndarray  # (5.3)
    xr_dot: np.ndarray  # (5.2)
    xr_ddot: np.ndarray
    Dx_hat: np.ndarray
    Cx_hat: np.ndarray
    Gx_hat: np.ndarray
    prediction_error: np.ndarray | None = None  # composite learning's ε (m,), None without it
    bound: np.ndarray | None = None  # the task-error bound ρ(t) or k_b per axis (inf where free), None without constraints


@runtime_checkable
class Kinematics(Protocol):
    """The controller's view of an arm: ``n_joints``, ``task_dim``, ``x(q)`` and ``J(q)`` (also
    ``adaptarm.Kinematics``)."""

    n_joints: int
    task_dim: int

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """Task coordinates :math:`x(q)`, shape ``(task_dim,)``."""

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """:math:`J(q) = \\partial x/\\partial q`, shape ``(task_dim, n_joints)``."""


@runtime_checkable
class Controller(Protocol):
    """A task-space controller on ``n`` joints and ``m`` task rows."""

    n: int
    m: int
    kinematics: Kinematics

    def init_state(self) -> np.ndarray:
        """The controller's initial state (its weights; empty for a static law)."""

    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray, ref, state: np.ndarray) -> ControlOutput:
        """The torque and the state derivative at time ``t`` for the measured ``q, q̇``."""


@runtime_checkable
class Plant(Protocol):
    """What the sampled-data loop drives (optional: ``set_payload``, ``applied_torque``, ``control_dt``)."""

    n_joints: int

    def reset(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        """Put the plant at ``q0`` moving with ``qd0``."""

    def advance(self, tau: np.ndarray, dt: float) -> None:
        """Apply the joint torque ``tau``, held constant, for ``dt`` seconds."""

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The joint positions and velocities now (copies)."""


@runtime_checkable
class Stepper(Protocol):
    """How the one loop advances (:mod:`adaptarm.sim.steppers`): the checks, the compiled twin and the
    numpy path's segments. ``mode`` is ``"continuous"`` or ``"sampled"``; ``dt_field`` the config field
    its step is named by in errors; ``compiled_loop`` whether a whole-loop kernel exists."""

    mode: str
    dt_field: str
    compiled_loop: bool
    reports_last_sample: bool

    def check(self, p, n: int, m: int) -> None: ...

    def check_events(self, p, later) -> None: ...

    def loop_needs(self, p, later): ...

    def cond_function(self, m: int, n: int): ...

    def compiled_analysis(self, n: int, m: int): ...

    def begin(self, p, now, choice) -> None: ...

    def run_compiled(self, p, q0, qd0, later): ...

    def start(self, ctx, q0, qd0) -> None: ...

    def record_start(self, ctx) -> None: ...

    def segment(self, ctx, t0: float, t1: float, last: bool) -> None: ...

    def apply_event(self, ctx, ev) -> None: ...

    def segment_end(self, ctx, t1: float, last: bool) -> None: ...

    def final_state(self) -> np.ndarray: ...

    def info(self) -> dict: ...


@runtime_checkable
class TaskReference(Protocol):
    """A reference: ``evaluate(t) -> (x_d, ẋ_d, ẍ_d)`` and its declarations (:mod:`adaptarm.references`)."""

    dim: int
    smoothness: int

    def evaluate(self, t: float): ...

    def compiled_form(self): ...

    def waypoints(self): ...

    def describe(self) -> dict: ...
