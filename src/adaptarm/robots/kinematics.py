r"""What the paper's controller needs from an arm: its kinematics, and nothing else.

The controller (eq. 5.1–5.4) uses the task coordinates :math:`x(q)` and the Jacobian
:math:`J(q) = \partial x/\partial q` only — never the arm's masses or inertias. :class:`Kinematics`
states that contract as a ``typing.Protocol``: any object with these four members can be given to
:class:`~adaptarm.controllers.RBFTaskSpaceController` (a vision system's model, a calibrated
kinematic chain, a wrapper around a vendor SDK).

Kinematics-only constructors, for users who have no dynamic parameters:

* :class:`PlanarKinematics` — a planar chain from its link lengths (position or pose task); it
  also has the compiled form of the controller's kinematics;
* :func:`urdf_kinematics` — a URDF's frame through Pinocchio (inertial data need not be present).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._checks import finite_array
from ..errors import ShapeError
from ..protocols import Kinematics

__all__ = ["Kinematics", "PlanarKinematics", "urdf_kinematics"]


@dataclass(frozen=True, eq=False)
class PlanarKinematics:
    """A planar chain of revolute joints (relative angles, links along x, rotations about z).

    ``task = "position"``: the tip (x, y); ``"pose"``: tip position and absolute angle
    :math:`\\phi = \\sum_i q_i`.
    """

    lengths: tuple
    task: str = "position"
    n_joints: int = field(init=False)
    task_dim: int = field(init=False)

    def __post_init__(self):
        l = finite_array("lengths", self.lengths, (None,))
        if l.shape[0] < 1 or np.any(l <= 0):
            raise ShapeError("lengths: need at least one link, every length positive")
        if self.task not in ("position", "pose"):
            raise ShapeError(f"task: expected 'position' or 'pose', got {self.task!r}")
        object.__setattr__(self, "lengths", tuple(float(v) for v in l))
        object.__setattr__(self, "n_joints", int(l.shape[0]))
        object.__setattr__(self, "task_dim", 2 if self.task == "position" else 3)
        object.__setattr__(self, "_l", l)
        object.__setattr__(self, "_S", np.triu(np.ones((l.shape[0], l.shape[0]))))

    def _phi(self, q):
        return np.cumsum(np.asarray(q, dtype=float))

    def forward_kinematics(self, q):
        phi = self._phi(q)
        pos = np.array([self._l @ np.cos(phi), self._l @ np.sin(phi)])
        return np.append(pos, phi[-1]) if self.task == "pose" else pos

    def jacobian(self, q):
        phi = self._phi(q)
        J = np.vstack([-self._l * np.sin(phi), self._l * np.cos(phi)]) @ self._S.T
        return np.vstack([J, np.ones(self.n_joints)]) if self.task == "pose" else J

    def jacobian_dot(self, q, qd):
        phi = self._phi(q)
        phid = np.cumsum(qd)
        Jd = np.vstack([-self._l * np.cos(phi) * phid, -self._l * np.sin(phi) * phid]) @ self._S.T
        return np.vstack([Jd, np.zeros(self.n_joints)]) if self.task == "pose" else Jd

    @property
    def position_dims(self) -> int:
        return 2

    def chain_parameters(self) -> dict:
        """Lengths and task: what the compiled controller needs of a planar chain."""
        return {"lengths": self._l.copy(), "pose": self.task == "pose"}

    def with_payload(self, mass):  # kinematics do not change with a payload
        return self

    def with_lengths(self, lengths) -> "PlanarKinematics":
        return PlanarKinematics(tuple(lengths), self.task)


def urdf_kinematics(urdf, frame: str | None = None, *, task: str = "position", lock: dict | None = None):
    """The kinematics of a URDF frame through Pinocchio (extra ``robots``); ``urdf`` is the text or
    a path. Masses and inertias are not needed (links without ``<inertial>`` are fine)."""
    from pathlib import Path

    from ..errors import ConfigError
    from .pinocchio_robot import PinocchioRobot

    text = str(urdf)
    if "<" in text:  # URDF text (a path has no '<'): parsed as such, so a missing <robot> is named
        if "<robot" not in text:
            raise ConfigError("robot.path", "this text is not a URDF: it has no <robot> element")
    else:
        if len(text) > 4096 or "\n" in text:
            raise ConfigError("robot.path", "neither URDF text (no <robot> element) nor a file path")
        return PinocchioRobot.from_urdf_file(Path(text), frame, task=task, lock=lock)
    if frame is None:
        from .registry import default_frame

        frame = default_frame(text)
    return PinocchioRobot(text, frame, task=task, lock=lock)
