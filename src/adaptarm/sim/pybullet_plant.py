r"""PyBullet as the plant (extra ``pybullet``): ``solver.plant = "pybullet"``.

:class:`PyBulletPlant` loads a URDF arm into a headless PyBullet server (``DIRECT``: no window, one
server per plant) and plays the plant of the sampled-data loop: ``reset``, ``advance(τ, T)``
(``T / physics_dt`` ``stepSimulation`` calls with the torque held), ``state``. What users most often
get wrong with torque control in PyBullet is done here once:

* **the velocity motors are switched off**: PyBullet drives every joint by a velocity motor of
  target 0 by default, which fights any torque; they get a zero force limit (``VELOCITY_CONTROL``,
  ``forces = 0``), and the torque is set (``TORQUE_CONTROL``) before every physics step, because
  PyBullet clears applied torques after each ``stepSimulation``;
* **the inertias are the URDF's** (``URDF_USE_INERTIA_FROM_FILE``; without it PyBullet computes them
  from the collision shapes, which a mesh-free URDF does not have);
* **no hidden damping**: PyBullet's default link damping (0.04 linear and angular), joint damping and
  its 100 rad/s joint speed clamp are removed, so the plant is the rigid-body model the controller
  was written for (``solver.damping`` is MuJoCo's only; friction is ``faults`` on the numpy path).

The URDF is the robot model's own (meshes removed, locked joints fixed, continuous joints as revolute:
the text Pinocchio read), with a massless link ``adaptarm_payload`` fixed at the task frame; payload
events set its mass (and rotational inertia) with ``changeDynamics``, so the mass sits exactly at the
frame, as in the robot model. The physics step is ``solver.physics_dt`` (default 1 ms), with
``solver.substeps`` PyBullet sub-steps inside it (default 1).

``mass_matrix``, ``bias`` (PyBullet's ``calculateMassMatrix`` and ``calculateInverseDynamics``),
``find_frame`` and ``frame_kinematics`` (``getLinkState``, ``calculateJacobian``) give the model the
pre-run consistency check compares with the robot model, and the tests compare with Pinocchio.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np

from ..errors import ConfigError, MissingExtraError
from ..robots.urdf import _TINY_INERTIA, _TINY_MASS, PAYLOAD_LINK, with_payload_link
from .kinds import PlantKind, register_plant_kind, whole_steps

__all__ = ["PyBulletPlant", "build_pybullet_plant", "PAYLOAD_LINK"]



def _flush_c_stdout() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library to flush: the line may show
        pass


def _pb():
    import sys

    if "pybullet" in sys.modules and sys.modules["pybullet"] is not None:
        return sys.modules["pybullet"]
    # PyBullet's C code prints its build time on standard output when it is imported: not a line a
    # command's output (a --json report, a summary) may carry
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            try:
                import pybullet
            except ImportError:
                raise MissingExtraError("the PyBullet plant", "pybullet") from None
            finally:
                _flush_c_stdout()  # the line sits in C's buffer until flushed: flush it into the null device
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return pybullet


def with_inertials(urdf: str) -> str:
    """The URDF with a tiny inertial on every link that has none: PyBullet gives such a link 1 kg and a unit
    inertia (a massless tip or base link of the robot model would weigh 1 kg), where the robot model, Pinocchio
    and Drake take it as massless."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(urdf)
    bare = [ln for ln in root.iter("link") if ln.find("inertial") is None]
    for link in bare:
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "mass", value=repr(_TINY_MASS))
        ET.SubElement(inertial, "inertia", ixx=repr(_TINY_INERTIA), ixy="0", ixz="0", iyy=repr(_TINY_INERTIA),
                      iyz="0", izz=repr(_TINY_INERTIA))
    return ET.tostring(root, encoding="unicode") if bare else urdf


class PyBulletPlant:
    """A URDF arm in a headless PyBullet server as the plant of the sampled-data loop (module docstring)."""

    label = "PyBullet plant"

    def __init__(self, urdf: str, *, joints, frame_link: str, offset=(0.0, 0.0, 0.0), physics_dt: float = 1e-3,
                 substeps: int = 1, gravity=(0.0, 0.0, -9.81), payload: float = 0.0, payload_inertia: float = 0.0):
        p = _pb()
        if not (np.isfinite(physics_dt) and physics_dt > 0):
            raise ConfigError("solver.physics_dt", f"must be > 0, got {physics_dt}")
        if not (isinstance(substeps, int) and 1 <= substeps <= 100):
            raise ConfigError("solver.substeps", f"must be an integer from 1 to 100, got {substeps}")
        self._p = p
        self.physics_dt, self.substeps = float(physics_dt), int(substeps)
        self.cid = p.connect(p.DIRECT)
        try:
            self._load(with_inertials(with_payload_link(urdf, frame_link, offset)), list(joints), gravity)
        except BaseException:
            self.close()
            raise
        self.payload = 0.0
        self.set_payload(payload, payload_inertia)
        self.applied_torque = np.zeros(self.n_joints)

    def _load(self, urdf: str, joints: list[str], gravity) -> None:
        p, cid = self._p, self.cid
        p.setGravity(*(float(g) for g in gravity), physicsClientId=cid)
        p.setPhysicsEngineParameter(fixedTimeStep=self.physics_dt / self.substeps, numSubSteps=0,
                                    physicsClientId=cid)
        with tempfile.TemporaryDirectory() as folder:  # PyBullet reads a URDF from a file only
            path = os.path.join(folder, "arm.urdf")
            with open(path, "w") as fh:
                fh.write(urdf)
            try:
                self.body = p.loadURDF(path, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                                       physicsClientId=cid)
            except p.error as exc:
                raise ConfigError("robot.path", f"PyBullet cannot load this URDF ({str(exc).splitlines()[0]})") \
                    from None
        infos = [p.getJointInfo(self.body, i, physicsClientId=cid) for i in range(p.getNumJoints(self.body,
                                                                                                  physicsClientId=cid))]
        by_name = {info[1].decode(): info for info in infos}
        missing = [j for j in joints if j not in by_name]
        if missing:
            raise ConfigError("solver.plant", f"PyBullet's model has no joint {missing[0]!r}")
        moving = (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)
        fixed_arm = [j for j in joints if by_name[j][2] not in moving]
        if fixed_arm:
            raise ConfigError("solver.plant", f"joint {fixed_arm[0]!r} is not a revolute or prismatic joint in PyBullet")
        self.joint_names = list(joints)
        self.joint_ids = [int(by_name[j][0]) for j in joints]
        self.n_joints = len(joints)
        # PyBullet's dynamics calls take every moving joint, in its own order
        self._dof_ids = [int(info[0]) for info in infos if info[2] in moving]
        extra = [i for i in self._dof_ids if i not in self.joint_ids]
        if extra:
            raise ConfigError("solver.plant", f"PyBullet's model moves joint {infos[extra[0]][1].decode()!r}, which is"
                              " not one of the robot's")
        self._perm = [self._dof_ids.index(i) for i in self.joint_ids]
        self.links = {info[12].decode(): int(info[0]) for info in infos}
        self.payload_link = self.links[PAYLOAD_LINK]
        p.setJointMotorControlArray(self.body, self._dof_ids, p.VELOCITY_CONTROL, forces=[0.0] * len(self._dof_ids),
                                    physicsClientId=cid)
        for link in [-1, *range(len(infos))]:
            p.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             maxJointVelocity=1e4, physicsClientId=cid)

    # ------------------------------------------------------------ the plant protocol
    def set_payload(self, mass: float, inertia: float = 0.0) -> None:
        m, i = float(mass), float(inertia)
        if not (np.isfinite(m) and m >= 0 and np.isfinite(i) and i >= 0):
            raise ConfigError("events", f"a payload needs a finite mass and inertia >= 0, got {mass}, {inertia}")
        self._p.changeDynamics(self.body, self.payload_link, mass=max(m, _TINY_MASS),
                               localInertiaDiagonal=[max(i, _TINY_INERTIA)] * 3, physicsClientId=self.cid)
        self.payload = m

    def reset(self, q0, qd0) -> None:
        p = self._p
        for j, q, qd in zip(self.joint_ids, np.asarray(q0, float), np.asarray(qd0, float)):
            p.resetJointState(self.body, j, float(q), float(qd), physicsClientId=self.cid)

    def state(self):
        s = self._p.getJointStates(self.body, self.joint_ids, physicsClientId=self.cid)
        return np.array([v[0] for v in s]), np.array([v[1] for v in s])

    def check_period(self, dt: float) -> int:
        """The physics steps in one control period ``dt``; a period that is not a whole number of them is a
        one-line :class:`ConfigError` (checked before a run, and at every :meth:`advance`)."""
        return whole_steps(dt, self.physics_dt, "PyBullet physics step (solver.physics_dt)")

    def advance(self, tau, dt: float) -> None:
        p, cid = self._p, self.cid
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n_joints,):
            raise ConfigError("tau", f"expected {self.n_joints} joint torques, got shape {tau.shape}")
        forces = tau.tolist()
        for _ in range(self.check_period(dt) * self.substeps):
            p.setJointMotorControlArray(self.body, self.joint_ids, p.TORQUE_CONTROL, forces=forces, physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
        self.applied_torque = tau.copy()

    def close(self) -> None:
        cid = getattr(self, "cid", None)
        if cid is not None:
            try:
                self._p.disconnect(physicsClientId=cid)
            except self._p.error:
                pass
            self.cid = None

    def __del__(self):  # a server left connected holds memory until the process ends
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------ its model (consistency check, tests)
    def _dofs(self, q) -> list[float]:
        full = np.zeros(len(self._dof_ids))
        full[self._perm] = np.asarray(q, dtype=float)
        return full.tolist()

    def mass_matrix(self, q) -> np.ndarray:
        """PyBullet's joint-space inertia at ``q`` (``calculateMassMatrix``), in the robot's joint order."""
        M = np.array(self._p.calculateMassMatrix(self.body, self._dofs(q), physicsClientId=self.cid))
        return M[np.ix_(self._perm, self._perm)]

    def bias(self, q, qd) -> np.ndarray:
        """C(q, q̇)q̇ + G(q): PyBullet's inverse dynamics at zero acceleration."""
        zero = [0.0] * len(self._dof_ids)
        tau = np.array(self._p.calculateInverseDynamics(self.body, self._dofs(q), self._dofs(qd), zero,
                                                        physicsClientId=self.cid))
        return tau[self._perm]

    def find_frame(self, names) -> tuple[str, int, str] | None:
        """The payload link (at the robot's task frame) for the robot's frame name, or a URDF link by name."""
        for name in names:
            if not name:
                continue
            if name in self.links:
                return "link", self.links[name], name
        return "link", self.payload_link, PAYLOAD_LINK

    def frame_kinematics(self, q, frame) -> tuple[np.ndarray, np.ndarray]:
        """``(p, Jp)``: the world position of the link ``frame`` (from :meth:`find_frame`) and its position
        Jacobian over the arm's joints at ``q``; the run's state is put back afterwards."""
        p, cid, link = self._p, self.cid, frame[1]
        saved = self.state()
        try:
            self.reset(q, np.zeros(self.n_joints))
            ls = p.getLinkState(self.body, link, computeForwardKinematics=True, physicsClientId=cid)
            com_pos, com_orn, frame_pos = np.array(ls[0]), ls[1], np.array(ls[4])
            # calculateJacobian takes the point in the link's centre-of-mass frame
            R = np.array(p.getMatrixFromQuaternion(com_orn)).reshape(3, 3)
            local = R.T @ (frame_pos - com_pos)
            zero = [0.0] * len(self._dof_ids)
            lin, _ = p.calculateJacobian(self.body, link, local.tolist(), self._dofs(q), zero, zero,
                                         physicsClientId=cid)
        finally:
            self.reset(*saved)
        return frame_pos, np.array(lin)[:, self._perm]


# ------------------------------------------------------------------ the plant kind: its builder


def build_pybullet_plant(solver, model, robot_path=None) -> PyBulletPlant:
    """The PyBullet plant of a URDF arm (robot.model = "urdf", or a planar arm written as URDF): the robot
    model's own URDF text with the payload link at its task frame."""
    from .mujoco_plant import urdf_source

    return PyBulletPlant(**urdf_source(model, "PyBullet"), physics_dt=solver.physics_dt if solver.physics_dt is not None
                         else 1e-3, substeps=solver.substeps if solver.substeps is not None else 1,
                         payload=model.payload, payload_inertia=getattr(model, "payload_inertia", 0.0))


register_plant_kind(PlantKind(
    "pybullet", "PyBullet physics: the arm's URDF in a headless server, velocity motors off, torque held each step",
    sampled_only=True, compares_model=True, build=build_pybullet_plant, extra="pybullet",
    name="PyBullet", own_fields=("substeps",)))
