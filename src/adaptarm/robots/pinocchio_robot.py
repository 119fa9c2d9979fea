r"""URDF robots through Pinocchio (extra ``robots``: PyPI ``pin``, ``example-robot-data-loaders``).

:class:`PinocchioRobot` gives the :class:`RobotModel` interface for any URDF arm with revolute
or prismatic joints: :math:`D` by CRBA (``pinocchio.crba``, symmetrised from its upper
triangle), :math:`C` by ``computeCoriolisMatrix`` (the Christoffel-consistent factorisation, so
:math:`\dot D - 2C` is skew-symmetric), :math:`G` by ``computeGeneralizedGravity``, and the task
of a chosen frame:

* ``"planar"`` — the frame's (x, y) position (2-D);
* ``"position"`` — its position in the world (3-D), Jacobian rows of ``LOCAL_WORLD_ALIGNED``;
* ``"pose"`` — position and orientation (6-D). The orientation coordinates are the rotation vector
  :math:`\phi = \log_{SO(3)}(R_0^T R)` of the frame's rotation relative to a fixed reference
  rotation :math:`R_0` (the initial one by default), so that :math:`e = x_d - x`, :math:`\dot x = J\dot q`
  and :math:`r` are consistent: :math:`\dot\phi = J_{\log}(R_0^TR)\,\omega_{\text{local}}`, hence
  the orientation rows of :math:`J` are ``Jlog3 · J_local,angular``. The coordinates are regular
  for :math:`\|\phi\| < \pi`.

:math:`\dot J`: its position rows analytic (Pinocchio's frame Jacobian time variation), a pose's
orientation rows the central difference of :math:`J` along :math:`\dot q` (step 1e-6 rad: error
~1e-9); it is used only for the analysis quantities :math:`D_x, C_x`.

The paper's controller needs a square Jacobian. A redundant arm (Panda: 7 joints and 2 fingers)
is made square by locking joints at given values (``lock = {"panda_joint7": 0.0, …}``): the URDF
itself is rewritten with those joints fixed at their values (:func:`~adaptarm.robots.urdf.lock_joints`),
and that one text builds the Pinocchio model and, for the MuJoCo plant, the MuJoCo model — the
same reduced arm everywhere (tested against ``pinocchio.buildReducedModel``). Nothing is done
silently.

Payload: a point mass (optionally with a rotational inertia) rigidly fixed at the task frame,
added to the inertia of the frame's parent joint; ``with_payload`` returns a new model.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from ..errors import ConfigError, MissingExtraError, ShapeError
from .base import TASK_ROWS, RobotModel

__all__ = ["PinocchioRobot", "load_example", "example_urdf"]

TASKS = TASK_ROWS


def _pin():
    try:
        import pinocchio as pin
    except ImportError:
        raise MissingExtraError("URDF robots through Pinocchio", "robots") from None
    return pin


def example_urdf(name: str) -> tuple[str, str]:
    """``(urdf text, default end-effector frame)`` of an arm of the installed example-robot-data
    registry (see :mod:`adaptarm.robots.registry`)."""
    from .registry import default_frame, example_robot

    text = example_robot(name)
    return text, default_frame(text)


#: which frame a name means when a link, a joint and a site share it: the link (body) first
_FRAME_PREFERENCE = ("BODY", "OP_FRAME", "FIXED_JOINT", "JOINT", "SENSOR")


def frame_index(model, name: str) -> int:
    """The index of the frame called ``name``; a URDF may give a link and the joint above it one name (both are
    Pinocchio frames), and then the link is the frame meant."""
    found = [(i, str(f.type).rsplit(".", 1)[-1]) for i, f in enumerate(model.frames) if f.name == name]
    rank = {t: k for k, t in enumerate(_FRAME_PREFERENCE)}
    return min(found, key=lambda it: (rank.get(it[1], len(rank)), it[0]))[0]


class PinocchioRobot(RobotModel):
    """A URDF arm through Pinocchio, with the task of frame ``frame`` (see module docstring)."""

    def __init__(self, urdf: str, frame: str, *, task: str = "position", lock: dict | None = None,
                 payload: float = 0.0, payload_inertia: float = 0.0, gravity=(0.0, 0.0, -9.81),
                 orientation_reference=None, name: str = "urdf", _model=None, _kin_cache=None):
        pin = _pin()
        if task not in TASKS:
            raise ConfigError("robot.task", f"expected one of {', '.join(TASKS)}, got {task!r}")
        self.urdf, self.frame, self.task, self.name = urdf, frame, task, name
        self.lock = dict(lock or {})
        if _model is None:
            from .urdf import check_urdf_size, continuous_as_revolute, lock_joints, strip_meshes

            check_urdf_size(urdf)
            # the URDF of the arm that is simulated and controlled: locked joints made fixed,
            # continuous joints given one coordinate
            self.model_urdf = strip_meshes(continuous_as_revolute(lock_joints(urdf, self.lock)))
            try:
                model = pin.buildModelFromXML(self.model_urdf)
            except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError for bad URDF
                raise ConfigError("robot.path", f"Pinocchio cannot read this URDF ({str(exc).splitlines()[0]})") from None
            model.gravity.linear = np.asarray(gravity, dtype=float)
            self._base_model = model
        else:
            self._base_model, self.model_urdf = _model
        model = self._base_model
        if model.nq != model.nv:
            raise ConfigError("robot", "only revolute and prismatic joints are supported (nq must equal nv)")
        if not model.existFrame(frame):
            bodies = [f.name for f in model.frames if str(f.type) == "BODY"]
            raise ConfigError("robot.frame", f"no frame named {frame!r}; the arm's links are {', '.join(bodies[-12:])}")
        self.fid = frame_index(model, frame)
        self.n_joints = int(model.nv)
        self._lower = np.tril_indices(self.n_joints, -1)  # D's strictly lower triangle (mass_matrix)
        self.task_dim = TASKS[task]
        if not (np.isfinite(payload) and payload >= 0 and np.isfinite(payload_inertia) and payload_inertia >= 0):
            raise ShapeError("payload: must be a non-negative finite mass (and inertia)")
        self.payload, self.payload_inertia = float(payload), float(payload_inertia)
        self.gravity_vector = np.asarray(gravity, dtype=float)
        self.model = pin.Model(model)
        if payload > 0 or payload_inertia > 0:
            f = self.model.frames[self.fid]
            jid = f.parentJoint if hasattr(f, "parentJoint") else f.parent
            extra = pin.Inertia(payload, f.placement.translation.copy(), payload_inertia * np.eye(3))
            self.model.inertias[jid] = self.model.inertias[jid] + extra
        self._pin = pin
        # model apart from data (Pinocchio's Model/Data): the model is shared and never written after
        # this; each thread makes its own Data and its own one-entry kinematics cache, so threads
        # (Dask's threaded workers) never share a workspace. The cache's thread-local home is shared
        # by the payload variants of this arm (a payload changes the inertia, never the kinematics).
        self._local = threading.local()
        self._kin_local = threading.local() if _kin_cache is None else _kin_cache
        if orientation_reference is None:
            R0 = self._rotation(pin.neutral(self.model))
        else:
            R0 = np.asarray(orientation_reference, dtype=float)
        self.R0 = R0

    # ------------------------------------------------------------ construction
    @classmethod
    def from_example(cls, name: str, frame: str | None = None, **kw) -> "PinocchioRobot":
        """An arm of the installed example-robot-data registry by name, at its default
        end-effector frame unless ``frame`` is given."""
        from .registry import default_frame, example_robot, example_robots

        urdf = example_robot(name)
        arm = cls(urdf, frame or default_frame(urdf), name=name, **kw)
        arm.note = example_robots()[name].note  # a correction of the registry's own entry ("" for most)
        return arm

    @classmethod
    def from_urdf_file(cls, path, frame: str, **kw) -> "PinocchioRobot":
        from .._io import read_user_file

        p = Path(path)
        try:  # exists, a regular file (not a FIFO or a device), at most 64 MiB, then read
            text = read_user_file(p, "URDF", 64 * 2**20).decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError("robot.path", f"{p}: not a URDF (not UTF-8 text)") from None
        except ConfigError as exc:
            raise ConfigError("robot.path", exc.message) from None
        if frame is None:
            from .registry import default_frame
            from .urdf import check_urdf_size

            check_urdf_size(text)  # before the tree walks of default_frame
            frame = default_frame(text)
        return cls(text, frame, name=p.stem, **kw)

    def _clone(self, **changes) -> "PinocchioRobot":
        kw = dict(task=self.task, lock=self.lock, payload=self.payload, payload_inertia=self.payload_inertia,
                  gravity=self.gravity_vector, orientation_reference=self.R0, name=self.name)
        kw.update(changes)
        same_kinematics = set(changes) <= {"payload", "payload_inertia", "gravity"}
        return PinocchioRobot(self.urdf, self.frame, _model=(self._base_model, self.model_urdf),
                              _kin_cache=self._kin_local if same_kinematics else None, **kw)

    @property
    def data(self):
        """This thread's Pinocchio ``Data`` of the model (made on first use in each thread)."""
        d = getattr(self._local, "data", None)
        if d is None:
            d = self._local.data = self.model.createData()
        return d

    @property
    def _kin_cache(self) -> list:
        c = getattr(self._kin_local, "cache", None)
        if c is None:
            c = self._kin_local.cache = [None, None]
        return c

    def with_payload(self, mass: float) -> "PinocchioRobot":
        return self._clone(payload=float(mass))

    def with_orientation_reference(self, R0) -> "PinocchioRobot":
        return self._clone(orientation_reference=np.asarray(R0, dtype=float))

    # ------------------------------------------------------------ dynamics
    def mass_matrix(self, q):
        """D(q) by Pinocchio's CRBA, which fills the upper triangle: the lower one is mirrored from it."""
        M = self._pin.crba(self.model, self.data, np.asarray(q, dtype=float)).copy()
        low = self._lower
        M[low] = M.T[low]
        return M

    def coriolis_matrix(self, q, qd):
        return self._pin.computeCoriolisMatrix(self.model, self.data, np.asarray(q, float), np.asarray(qd, float)).copy()

    def gravity(self, q):
        return self._pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float)).copy()

    def potential_energy(self, q):
        return float(self._pin.computePotentialEnergy(self.model, self.data, np.asarray(q, dtype=float)))

    def forward_dynamics(self, q, qd, tau):
        return self._pin.aba(self.model, self.data, np.asarray(q, float), np.asarray(qd, float),
                             np.asarray(tau, float)).copy()

    # ------------------------------------------------------------ kinematics
    def _placement(self, q):
        pin = self._pin
        data = self.data
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        return data.oMf[self.fid]

    def rotation(self, q) -> np.ndarray:
        """The task frame's rotation matrix in the base frame at ``q`` (the pose task's R, before R₀)."""
        return self._placement(q).rotation.copy()

    _rotation = rotation

    def _kinematics_at(self, q, keep: bool = True):
        """``(x, J)`` at ``q`` from one pass of ``computeJointJacobians`` (forward kinematics included),
        the frame's placement and its LOCAL Jacobian. The last result is kept (``keep``) in a cache
        shared by the payload variants of this arm (a payload changes the inertia, never the
        kinematics): the controller, the recorder and the analysis ask for the same configuration
        several times per sample. LOCAL_WORLD_ALIGNED linear rows are ``R · J_local,linear``."""
        q = np.ascontiguousarray(q, dtype=float)
        key = q.tobytes()
        cache = self._kin_cache
        if key == cache[0]:
            return cache[1]
        pin, data = self._pin, self.data
        pin.computeJointJacobians(self.model, data, q)
        M = pin.updateFramePlacement(self.model, data, self.fid)
        Jl = pin.getFrameJacobian(self.model, data, self.fid, pin.ReferenceFrame.LOCAL)
        R = M.rotation
        p = M.translation.copy()
        Jv = R @ Jl[:3]
        if self.task == "planar":
            x, J = p[:2], Jv[:2]
        elif self.task == "position":
            x, J = p, Jv
        else:
            Rrel = self.R0.T @ R
            x = np.concatenate([p, pin.log3(Rrel)])
            J = np.vstack([Jv, pin.Jlog3(Rrel) @ Jl[3:]])
        x.setflags(write=False)
        J.setflags(write=False)
        if keep:
            cache[0], cache[1] = key, (x, J)
        return x, J

    def forward_kinematics(self, q):
        return self._kinematics_at(q)[0].copy()

    def jacobian(self, q):
        return self._kinematics_at(q)[1].copy()

    def jacobian_dot(self, q, qd, h: float = 1e-6):
        """:math:`\\dot J`: the position rows analytic (``getFrameJacobianTimeVariation``, the time
        derivative of the LOCAL_WORLD_ALIGNED linear rows); a pose task's orientation rows, which
        hold J_log, by a central difference along q̇ (step ``h``)."""
        pin = self._pin
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        data = self.data
        pin.computeJointJacobiansTimeVariation(self.model, data, q, qd)
        pin.updateFramePlacements(self.model, data)
        dJ = pin.getFrameJacobianTimeVariation(self.model, data, self.fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        if self.task == "planar":
            return dJ[:2].copy()
        if self.task == "position":
            return dJ[:3].copy()
        # the two nearby configurations are not kept: they would evict q itself from the cache
        rows = (self._kinematics_at(q + h * qd, keep=False)[1][3:] - self._kinematics_at(q - h * qd, keep=False)[1][3:]) / (2 * h)
        return np.vstack([dJ[:3], rows])

    @property
    def position_dims(self) -> int:
        return 3 if self.task == "pose" else self.task_dim

    def neutral(self) -> np.ndarray:
        return self._pin.neutral(self.model)

    @property
    def joint_names(self) -> list[str]:
        """The moving joints, in the order of q."""
        return [self.model.names[j] for j in range(1, self.model.njoints)]

    def skeleton(self, q) -> np.ndarray:
        """World positions (m) of the base, every moving joint and the task frame at ``q``: the
        polyline an animation draws, shape ``(njoints + 1, 3)`` (a tree is drawn joint by joint in
        Pinocchio's order)."""
        pin = self._pin
        data = self.data
        q = np.asarray(q, dtype=float)
        pin.forwardKinematics(self.model, data, q)
        pin.updateFramePlacement(self.model, data, self.fid)
        pts = [np.zeros(3)] + [data.oMi[j].translation.copy() for j in range(1, self.model.njoints)]
        pts.append(data.oMf[self.fid].translation.copy())
        return np.array(pts)

    def joint_types(self) -> list[str]:
        """``"revolute"`` or ``"prismatic"`` per moving joint (continuous joints are revolute here)."""
        return ["prismatic" if "P" in self.model.joints[j].shortname().replace("JointModel", "")[:1] else "revolute"
                for j in range(1, self.model.njoints)]

    def total_mass(self) -> float:
        """[kg] The arm's mass (every moving body, payload included)."""
        return float(sum(self.model.inertias[j].mass for j in range(1, self.model.njoints)))

    def candidate_frames(self) -> list[str]:
        """Links that end a chain of the URDF or carry a tool-like name: the frames worth a ``robot.frame``."""
        import xml.etree.ElementTree as ET

        root = ET.fromstring(self.model_urdf)
        parents = {j.find("parent").get("link") for j in root.findall("joint") if j.find("parent") is not None}
        tool = ("tool", "tcp", "ee", "flange", "tip", "hand", "gripper", "end")
        return [link.get("name") for link in root.findall("link")
                if link.get("name") not in parents or any(k in link.get("name").lower() for k in tool)]

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` position limits of q from the URDF (±inf where a joint has none)."""
        lo = np.asarray(self.model.lowerPositionLimit, dtype=float).copy()
        hi = np.asarray(self.model.upperPositionLimit, dtype=float).copy()
        none = ~(np.isfinite(lo) & np.isfinite(hi)) | (lo >= hi)  # URDF continuous joints give 0 = 0 or ±max
        lo[none], hi[none] = -np.inf, np.inf
        big = (np.abs(lo) > 1e300) | (np.abs(hi) > 1e300)
        lo[big], hi[big] = -np.inf, np.inf
        return lo, hi

    def velocity_limits(self) -> np.ndarray:
        """Joint speed limits from the URDF's ``<limit velocity>`` (inf where a joint gives none or 0)."""
        v = np.abs(np.asarray(self.model.velocityLimit, dtype=float)).copy()
        v[~np.isfinite(v) | (v <= 0) | (v > 1e300)] = np.inf
        return v

    def inverse_kinematics(self, x, q_guess, iters: int = 200, tol: float = 1e-10) -> np.ndarray:
        """Damped least-squares IK for the task coordinates ``x`` from ``q_guess``."""
        q = np.asarray(q_guess, dtype=float).copy()
        for _ in range(iters):
            err = np.asarray(x, float) - self.forward_kinematics(q)
            if np.linalg.norm(err) < tol:
                return q
            J = self.jacobian(q)
            q += J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(J.shape[0]), err)
        raise ShapeError(f"inverse kinematics did not converge (residual {np.linalg.norm(err):.2e})")

    def describe(self):
        return {**super().describe(), "name": self.name, "frame": self.frame, "task": self.task,
                "lock": self.lock, "payload": self.payload}


def load_example(name: str, **kw) -> PinocchioRobot:
    return PinocchioRobot.from_example(name, **kw)
