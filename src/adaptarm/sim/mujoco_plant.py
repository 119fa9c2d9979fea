r"""MuJoCo as the plant (extra ``mujoco``): a :class:`~adaptarm.sim.plant.Plant`.

:class:`MujocoPlant` wraps an ``MjModel`` — generated from the arm's URDF (meshes removed, locked
joints already fixed in the URDF, a welded payload body added at the end-effector), the paper's
arm as MJCF (:func:`ge1997_mjcf`), or a user's own MJCF — and plays the plant of the sampled-data
loop (:func:`~adaptarm.sim.plant.simulate_sampled`): ``reset``, ``advance(τ, T)`` (``T / timestep``
``mj_step`` calls with the torque held), ``state``.

* **Joint map**: the arm's joints are picked by name (``joints=[…]``; by default every hinge and
  slide joint of the model, which must then be exactly the arm's), so a model may hold more — a
  target's slide joints, an object — and those are left alone.
* **Actuators**: when the model has a motor-type actuator (fixed gain, no bias) on every arm
  joint, τ goes through them: ``ctrl = τ / gear``, clipped to ``ctrlrange``, and MuJoCo's own
  ``forcerange``; ``applied_torque`` reports what was applied, so the result counts saturated
  samples. Without actuators the torque goes to ``qfrc_applied``.
* **Shaping**: joint ``armature`` and ``damping`` (scalar or per joint) are set on the model;
  ``physics_dt`` and the integrator are the model's own unless given.

Payload changes set the mass (and inertia) of the body ``payload`` welded at the end-effector.

The paper's lumped 2-link arm as MJCF (:func:`ge1997_mjcf`): the paper's P is not a rigid-body
parameter set (a rigid link 2 needs :math:`p_3 = l_1 p_5`, but 0.63 ≠ 1.25), so the MJCF matches the
inertia exactly — :math:`m_2 = 1`, :math:`c_2 = 0.63`, :math:`I_2 = p_2 - m_2c_2^2`, :math:`m_1 = 1`,
:math:`c_1 = 0.5`, :math:`I_1 = p_1 - m_2l_1^2 - m_1c_1^2` — and reproduces the gravity terms
:math:`p_4, p_5` with extra constant weights at the links' centres of mass (MuJoCo ``xfrc_applied``,
a factor :math:`\kappa_i` of each link's weight; MuJoCo's ``gravcomp`` only lightens bodies):
:math:`(1+\kappa_2)m_2c_2 = p_5`, :math:`(1+\kappa_1)m_1c_1 + (1+\kappa_2)m_2l_1 = p_4`. The payload is
a point mass at the tip with true gravity, as :math:`M = P + p_lL`. The tests check MuJoCo's mass
matrix and bias forces against eq. 6.1.
"""

from __future__ import annotations

import copy
import os

import numpy as np

from ..errors import ConfigError, MissingExtraError
from ..robots.mjcf import MAX_MJCF_BYTES, check_mjcf_files, joint_map  # noqa: F401 (re-exported)
from .kinds import PlantKind, register_plant_kind, whole_steps

__all__ = ["MujocoPlant", "ge1997_mjcf", "joint_map", "motor_actuators"]


def _mj():
    try:
        import mujoco
    except ImportError:
        raise MissingExtraError("MuJoCo as the plant", "mujoco") from None
    return mujoco


_LOADED: list = []


def load_symbols(mujoco) -> None:
    """Put ``libmujoco``'s symbols in the process's table for compiled code (LLVM's
    ``load_library_permanently``: the library the bindings already loaded, now visible to the
    kernels that call ``mj_step`` by name). Once per process."""
    if _LOADED:
        return
    import glob

    from llvmlite import binding

    here = os.path.dirname(mujoco.__file__)
    libs = sorted(glob.glob(os.path.join(here, "libmujoco.so*")) + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                  + glob.glob(os.path.join(here, "mujoco*.dll")))
    if not libs:
        raise RuntimeError(f"no libmujoco next to the mujoco package ({here})")
    binding.load_library_permanently(libs[0])
    _LOADED.append(libs[0])


def ge1997_mjcf(P=(1.66, 0.42, 0.63, 3.75, 1.25), l1: float = 1.0, l2: float = 1.0, g: float = 9.8):
    """``(MJCF, extra weights)`` of the paper's lumped 2-link arm (see the module docstring)."""
    p1, p2, p3, p4, p5 = P
    m2, m1, c1 = 1.0, 1.0, 0.5 * l1
    c2 = p3 / (m2 * l1)
    I2 = p2 - m2 * c2**2
    I1 = p1 - m2 * l1**2 - m1 * c1**2
    if I1 <= 0 or I2 <= 0:
        raise ConfigError("robot.P", "these lumped parameters have no MJCF equivalent with unit link masses")
    k2 = p5 / (m2 * c2) - 1.0
    k1 = (p4 - (1.0 + k2) * m2 * l1) / (m1 * c1) - 1.0
    return f"""<mujoco model="ge1997_two_link">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 {-g!r} 0" timestep="0.001" integrator="RK4"/>
  <worldbody>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 0 1" damping="0" armature="0"/>
      <inertial pos="{c1!r} 0 0" mass="{m1!r}" diaginertia="1e-6 {I1!r} {I1!r}"/>
      <body name="link2" pos="{l1!r} 0 0">
        <joint name="joint2" type="hinge" axis="0 0 1" damping="0" armature="0"/>
        <inertial pos="{c2!r} 0 0" mass="{m2!r}" diaginertia="1e-6 {I2!r} {I2!r}"/>
        <body name="payload" pos="{l2!r} 0 0">
          <inertial pos="0 0 0" mass="1e-12" diaginertia="1e-12 1e-12 1e-12"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
""", {"link1": k1, "link2": k2}


def motor_actuators(mj, model, joint_ids, names, field: str = "solver.joints"):
    """``(actuator ids, joint torque per unit ctrl, ctrl ranges)`` of the motors driving the arm's
    joints, or ``None`` when no actuator drives any of them (torques then go to ``qfrc_applied``).

    Every arm joint needs exactly one motor-type actuator (fixed gain, no bias, no dynamics):
    the joint receives ``gear · gain · ctrl``. Anything else is a one-line error naming ``field``.
    """
    by_joint: dict[int, list] = {}
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) == int(mj.mjtTrn.mjTRN_JOINT):
            by_joint.setdefault(int(model.actuator_trnid[a, 0]), []).append(a)
    mine = [by_joint.get(int(j), []) for j in joint_ids]
    if not any(mine):
        return None
    for name, acts in zip(names, mine):
        if len(acts) != 1:
            raise ConfigError(field, f"joint {name!r} has {len(acts)} actuators; every arm joint needs exactly one"
                              " (or none at all)")
    acts = np.array([a[0] for a in mine], dtype=int)
    for a, name in zip(acts, names):
        motor = (int(model.actuator_gaintype[a]) == int(mj.mjtGain.mjGAIN_FIXED)
                 and int(model.actuator_biastype[a]) == int(mj.mjtBias.mjBIAS_NONE)
                 and int(model.actuator_dyntype[a]) == int(mj.mjtDyn.mjDYN_NONE))
        if not motor:
            raise ConfigError(field, f"the actuator of joint {name!r} is not a motor (fixed gain, no bias): a torque"
                              " cannot be sent through it")
    gear = model.actuator_gear[acts, 0] * model.actuator_gainprm[acts, 0]
    if np.any(gear == 0):
        raise ConfigError(field, "an arm actuator has zero gear")
    lo = np.where(model.actuator_ctrllimited[acts] != 0, model.actuator_ctrlrange[acts, 0], -np.inf)
    hi = np.where(model.actuator_ctrllimited[acts] != 0, model.actuator_ctrlrange[acts, 1], np.inf)
    return acts, gear, np.stack([lo, hi], axis=1)


def _add_payload_body(spec, frame_body: str, offset) -> None:
    """The welded ``payload`` body at ``offset`` in ``frame_body``: a near-zero point mass whose centre
    of mass is the body origin (the task frame), set explicitly; payload events set its mass."""
    body = spec.body(frame_body)
    if body is None:
        raise ConfigError("robot.frame", f"MuJoCo has no body {frame_body!r} for the payload")
    child = body.add_body()
    child.name = "payload"
    child.pos = np.asarray(offset, dtype=float)
    child.ipos = np.zeros(3)
    child.iquat = np.array([1.0, 0.0, 0.0, 0.0])
    child.mass = 1e-12
    child.inertia = np.full(3, 1e-12)
    child.explicitinertial = True


class MujocoPlant:
    """A MuJoCo model as the plant of the sampled-data loop (see the module docstring)."""

    def __init__(self, xml, *, physics_dt: float | None = None, integrator: str | None = None,
                 payload_body: str = "payload", payload: float = 0.0, payload_inertia: float = 0.0,
                 extra_weight: dict | None = None, joints=None, armature=None, damping=None,
                 use_actuators: bool = True, payload_frame=None, hold_qpos=None):
        mujoco = _mj()
        if isinstance(xml, (str, os.PathLike)):
            try:
                # a path: includes and assets resolve relative to the file (no change of directory)
                self.model = (mujoco.MjModel.from_xml_path(os.fspath(xml)) if isinstance(xml, os.PathLike)
                              else mujoco.MjModel.from_xml_string(xml))
            except Exception as exc:  # MuJoCo reports XML problems as ValueError with a long message
                raise ConfigError("solver.mjcf", f"MuJoCo cannot load this model ({str(exc).splitlines()[0]})") from None
        else:
            self.model = xml
        model = self.model
        if physics_dt is not None:
            if not (np.isfinite(physics_dt) and physics_dt > 0):
                raise ConfigError("solver.physics_dt", f"must be > 0, got {physics_dt}")
            model.opt.timestep = float(physics_dt)
        if integrator is not None:
            model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
        self.physics_dt = float(model.opt.timestep)
        self._mj = mujoco
        self._map_joints(joints)
        self._shape("armature", armature, model.dof_armature)
        self._shape("damping", damping, model.dof_damping)
        self.data = mujoco.MjData(model)
        self._actuators(use_actuators)
        # a payload merged into a body at a point (an MJCF arm's frame), or carried by a "payload" body
        self.payload_frame = payload_frame
        self._base = copy.copy(model) if payload_frame is not None else None
        self.hold_qpos = None if hold_qpos is None else np.asarray(hold_qpos, dtype=float)
        self.pid = payload_frame[0] if payload_frame is not None else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                                                        payload_body)
        # constant extra weights (a factor of a body's own weight, applied at its centre of mass)
        self._xfrc = np.zeros((model.nbody, 6))
        for name, k in (extra_weight or {}).items():
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if bid < 0:
                raise ConfigError("robot", f"the MuJoCo model has no body {name!r}")
            self._xfrc[bid, :3] = k * model.body_mass[bid] * model.opt.gravity
        self.payload = float(payload)
        if self.pid >= 0:
            self.set_payload(payload, payload_inertia)
        elif payload:
            raise ConfigError("robot.payload", f"the MuJoCo model has no body {payload_body!r} to carry a payload")
        self.applied_torque = np.zeros(self.n_joints)

    # ------------------------------------------------------------ construction helpers
    def _map_joints(self, joints):
        (self.joint_names, self.joint_ids, self.qadr, self.dadr) = joint_map(self._mj, self.model, joints)
        self.n_joints = len(self.joint_ids)

    def _shape(self, what: str, value, target):
        if value is None:
            return
        v = np.broadcast_to(np.asarray(value, dtype=float), (self.n_joints,)) if np.ndim(value) == 0 else np.asarray(value, float)
        if v.shape != (self.n_joints,):
            raise ConfigError(f"solver.{what}", f"expected one value or {self.n_joints}, got {v.shape[0]}")
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ConfigError(f"solver.{what}", "must be finite and >= 0")
        target[self.dadr] = v

    def _actuators(self, use: bool):
        self.act_ids = None
        if use:
            found = motor_actuators(self._mj, self.model, self.joint_ids, self.joint_names)
            if found is not None:
                self.act_ids, self.gear, self.ctrl_range = found

    @property
    def torque_limits(self):
        """The largest torque each arm actuator can apply (``inf`` where unlimited), or ``None``."""
        if self.act_ids is None:
            return None
        return np.maximum(np.abs(self.ctrl_range[:, 0]), np.abs(self.ctrl_range[:, 1])) * np.abs(self.gear)

    @classmethod
    def from_urdf(cls, urdf: str, frame_body: str, offset, **kw) -> "MujocoPlant":
        """A URDF (meshes removed) with a payload body added to ``frame_body`` at ``offset``."""
        mujoco = _mj()
        from ..robots.urdf import strip_meshes

        spec = mujoco.MjSpec.from_string(strip_meshes(urdf))
        spec.compiler.fusestatic = False  # keep the welded payload body (and URDF fixed links) as bodies
        _add_payload_body(spec, frame_body, offset)
        try:
            model = spec.compile()
        except Exception as exc:
            first = str(exc).splitlines()[0]
            if "balanceinertia" not in first and "inertia must have positive eigenvalues" not in first:
                raise ConfigError("robot", f"MuJoCo cannot load this URDF ({first})") from None
            # link inertias Pinocchio accepts and MuJoCo does not (not positive definite, or past the
            # triangle inequality): repaired, and said, since the plant then differs a little
            from ..robots.urdf import repair_inertias

            fixed, links = repair_inertias(strip_meshes(urdf))
            return cls._from_repaired(fixed, frame_body, offset, first, links, **kw)
        kw.setdefault("integrator", "RK4")
        kw.setdefault("physics_dt", 1e-3)
        return cls(model, **kw)

    @classmethod
    def _from_repaired(cls, urdf: str, frame_body: str, offset, why: str, links, **kw) -> "MujocoPlant":
        import warnings

        mujoco = _mj()
        spec = mujoco.MjSpec.from_string(urdf)
        spec.compiler.fusestatic = False
        spec.compiler.balanceinertia = True
        _add_payload_body(spec, frame_body, offset)
        try:
            model = spec.compile()
        except Exception as exc:
            raise ConfigError("robot", f"MuJoCo cannot load this URDF ({str(exc).splitlines()[0]})") from None
        names = ", ".join(links[:4]) + (" …" if len(links) > 4 else "")
        warnings.warn(f"MuJoCo refused link inertias of this URDF ({why.split(':')[-1].strip()}); the MuJoCo plant"
                      f" uses them made valid ({names or 'balanced by MuJoCo'}), the robot model the URDF's",
                      UserWarning, stacklevel=3)
        kw.setdefault("integrator", "RK4")
        kw.setdefault("physics_dt", 1e-3)
        return cls(model, **kw)

    # ------------------------------------------------------------ the Plant protocol
    @classmethod
    def for_arm(cls, arm, path, **kw) -> "MujocoPlant":
        """The plant of an MJCF arm (:class:`~adaptarm.robots.mjcf.MujocoArm`) from its file: the arm's
        joints driven, every other hinge and slide joint held at the arm's hold values by a joint
        equality constraint, payloads merged into the frame's body as the model does."""
        mujoco = _mj()
        try:
            spec = mujoco.MjSpec.from_file(os.fspath(path))
        except Exception as exc:
            raise ConfigError("robot.path", f"MuJoCo cannot load this model ({str(exc).splitlines()[0]})") from None
        base = arm.base_model
        kinds = {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}
        for j in range(base.njnt):
            if j in set(int(i) for i in arm.joint_ids) or int(base.jnt_type[j]) not in kinds:
                continue
            name = mujoco.mj_id2name(base, mujoco.mjtObj.mjOBJ_JOINT, j)
            if not name:
                raise ConfigError("robot.joints", f"joint {j} of the MJCF has no name and cannot be held")
            eq = spec.add_equality()
            eq.type = mujoco.mjtEq.mjEQ_JOINT
            eq.name1 = name
            data = np.zeros(len(eq.data))
            data[0] = arm.hold_qpos[base.jnt_qposadr[j]]
            eq.data = data
        try:
            model = spec.compile()
        except Exception as exc:
            raise ConfigError("robot.path", f"MuJoCo cannot compile this model ({str(exc).splitlines()[0]})") from None
        return cls(model, joints=arm.joint_names, payload_frame=arm.frame_point, hold_qpos=arm.hold_qpos,
                   payload=arm.payload, payload_inertia=arm.payload_inertia, **kw)

    def set_payload(self, mass: float, inertia: float = 0.0):
        if self.payload_frame is not None:
            from ..robots.mjcf import merge_point_mass

            body, r = self.payload_frame
            merge_point_mass(self._mj, self.model, self._base, body, r, float(mass), float(inertia))
            self.payload = float(mass)
            return
        if self.pid < 0:
            raise ConfigError("events", "the MuJoCo model has no body 'payload' to carry a payload")
        self.model.body_mass[self.pid] = max(float(mass), 1e-12)
        self.model.body_inertia[self.pid] = max(float(inertia), 1e-12)
        self.payload = float(mass)

    def reset(self, q0, qd0):
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        if self.hold_qpos is not None:
            d.qpos[:] = self.hold_qpos
        d.qpos[self.qadr] = q0
        d.qvel[self.dadr] = qd0
        d.qfrc_applied[:] = 0.0
        d.xfrc_applied[:] = self._xfrc
        mj.mj_forward(self.model, d)

    def state(self):
        return self.data.qpos[self.qadr].copy(), self.data.qvel[self.dadr].copy()

    def check_period(self, dt: float) -> int:
        """The MuJoCo steps in one control period ``dt``; a period that is not a whole number of them is a
        one-line :class:`ConfigError` (checked before a run, and at every :meth:`advance`)."""
        return whole_steps(dt, self.physics_dt, "MuJoCo timestep")

    def advance(self, tau, dt: float):
        n_steps = self.check_period(dt)
        tau = np.asarray(tau, dtype=float)
        d = self.data
        if self.act_ids is None:
            d.qfrc_applied[self.dadr] = tau
            self.applied_torque = tau.copy()
        else:
            d.ctrl[self.act_ids] = np.clip(tau / self.gear, self.ctrl_range[:, 0], self.ctrl_range[:, 1])
        for _ in range(n_steps):
            self._mj.mj_step(self.model, d)
        if self.act_ids is not None:
            # the joint receives gear × actuator force (the force after MuJoCo's forcerange)
            self.applied_torque = d.actuator_force[self.act_ids] * self.model.actuator_gear[self.act_ids, 0]

    def step(self, tau, n_steps: int):
        """Hold ``tau`` for ``n_steps`` MuJoCo steps (as :meth:`advance`)."""
        self.advance(tau, n_steps * self.physics_dt)

    def compiled_io(self, control_dt: float):
        """What the compiled sampled loop drives this plant with (:class:`~adaptarm.compiled.loop_sampled.MujocoIO`):
        the model's and data's addresses, views of ``qpos``, ``qvel``, ``qfrc_applied``, ``ctrl`` and
        ``actuator_force``, the arm's addresses and actuators, as :meth:`advance` uses them. Makes
        ``mj_step`` callable from compiled code (:func:`load_symbols`)."""
        from ..compiled.loop_sampled import MujocoIO

        n_sub = self.check_period(control_dt)
        load_symbols(self._mj)
        m, d, n = self.model, self.data, self.n_joints
        idx = np.full((3, n), -1, dtype=np.int64)
        idx[0], idx[1] = self.qadr, self.dadr
        act = np.ones((5, n))
        act[4] = 0.0  # ctrl in double precision
        if self.act_ids is not None:
            idx[2] = self.act_ids
            act[0], act[1], act[2] = self.gear, self.ctrl_range[:, 0], self.ctrl_range[:, 1]
            act[3] = m.actuator_gear[self.act_ids, 0]
        return MujocoIO(np.array([m._address, d._address], dtype=np.int64), d.qpos, d.qvel, d.qfrc_applied, d.ctrl,
                        d.actuator_force, idx, act, n_sub)

    # ------------------------------------------------------------ the plant's own kinematics
    def find_frame(self, names) -> tuple[str, int, str] | None:
        """The first of ``names`` that is a site or a body of the model: ``(kind, id, name)``, or None."""
        mj = self._mj
        for name in names:
            if not name:
                continue
            sid = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_SITE, name)
            if sid >= 0:
                return "site", sid, name
            bid = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_BODY, name)
            if bid > 0:
                return "body", bid, name
        return None

    def frame_kinematics(self, q, frame) -> tuple[np.ndarray, np.ndarray]:
        """``(p, Jp)``: the world position of ``frame`` (from :meth:`find_frame`) and its position
        Jacobian over the arm's joints, at arm configuration ``q`` (scratch data: the run's state is untouched)."""
        mj, model = self._mj, self.model
        d = getattr(self, "_scratch", None)
        if d is None:
            d = self._scratch = mj.MjData(model)
        d.qpos[:] = model.qpos0 if self.hold_qpos is None else self.hold_qpos
        d.qpos[self.qadr] = np.asarray(q, dtype=float)
        mj.mj_kinematics(model, d)
        mj.mj_comPos(model, d)
        kind, i, _ = frame
        if kind == "site":
            p, body = d.site_xpos[i].copy(), int(model.site_bodyid[i])
        else:
            p, body = d.xpos[i].copy(), i
        jp = np.zeros((3, model.nv))
        mj.mj_jac(model, d, jp, None, p, body)
        return p, jp[:, self.dadr]

    # ------------------------------------------------------------ the model's dynamics, for tests
    def mass_matrix(self, q):
        d = self.data
        d.qpos[self.qadr] = q
        self._mj.mj_forward(self.model, d)
        M = np.zeros((self.model.nv, self.model.nv))
        self._mj.mj_fullM(self.model, d, M)
        return M[np.ix_(self.dadr, self.dadr)]

    def bias(self, q, qd):
        """C(q, q̇)q̇ + G(q) as MuJoCo's dynamics see it: ``qfrc_bias`` minus the generalised extra weights."""
        mj, d = self._mj, self.data
        d.qpos[self.qadr] = q
        d.qvel[self.dadr] = qd
        mj.mj_forward(self.model, d)
        extra = np.zeros(self.model.nv)
        for b in range(self.model.nbody):
            if np.any(self._xfrc[b]):
                mj.mj_applyFT(self.model, d, self._xfrc[b, :3], self._xfrc[b, 3:], d.xipos[b], b, extra)
        return (d.qfrc_bias.copy() - extra)[self.dadr]


# ------------------------------------------------------------------ the plant kind: its builder


def urdf_source(model, engine: str) -> dict:
    """What a physics engine that builds its own model from the arm's URDF (PyBullet, Drake) needs of a robot
    model: ``urdf`` (the robot model's own text: a planar arm written as URDF, or a Pinocchio arm's meshes-free,
    locked URDF), its moving ``joints`` in the robot's order, the ``frame_link`` carrying the task frame with the
    frame's ``offset`` in it, and ``gravity``. Any other robot model is a one-line :class:`ConfigError` naming
    ``engine``."""
    from ..robots import PlanarArm
    from ..robots.urdf import planar_urdf

    if isinstance(model, PlanarArm):
        return {"urdf": planar_urdf(model), "joints": [f"joint{i + 1}" for i in range(model.n_joints)],
                "frame_link": f"link{model.n_joints}", "offset": (model.lengths[-1], 0.0, 0.0),
                "gravity": (0.0, -model.g, 0.0)}
    if hasattr(model, "model_urdf") and hasattr(model, "fid"):  # a URDF arm through Pinocchio
        link, offset = frame_body(model)
        return {"urdf": model.model_urdf, "joints": urdf_joints(model), "frame_link": link, "offset": offset,
                "gravity": tuple(model.gravity_vector)}
    raise ConfigError("solver.plant", f"the {engine} plant takes a URDF arm (robot.model = \"urdf\" or \"planar\"),"
                      f" not {type(model).__name__}")


def urdf_joints(model) -> list[str]:
    """A URDF robot's moving joints in its own (Pinocchio) order."""
    return [model.model.names[j] for j in range(1, model.model.njoints)]


def frame_body(model):
    """The URDF link (a MuJoCo body) carrying a Pinocchio robot's end-effector frame, and the frame's
    offset in it."""
    pm = model.model
    f = pm.frames[model.fid]
    jid = f.parentJoint if hasattr(f, "parentJoint") else f.parent
    body = pm.names[jid]
    link = next((fr.name for fr in pm.frames if fr.name != pm.names[jid] and
                 (fr.parentJoint if hasattr(fr, "parentJoint") else fr.parent) == jid and str(fr.type) == "BODY"), body)
    placement = pm.frames[model.fid].placement
    from ..robots.pinocchio_robot import frame_index

    link_frame = pm.frames[frame_index(pm, link)].placement
    return link, (link_frame.inverse() * placement).translation


def _user_mjcf(solver, model, shape: dict):
    """``solver.mjcf``: the user's MuJoCo model; its arm joints (``solver.joints`` or the robot's
    joint names) must match the robot's, in number and order."""
    from pathlib import Path

    s = solver
    check_mjcf_files(Path(s.mjcf))
    n = model.n_joints
    if s.joints is not None:
        joints = s.joints
        if len(joints) != n:
            raise ConfigError("solver.joints", f"names {len(joints)} joints, the robot has {n}")
    elif hasattr(model, "model") and hasattr(model.model, "names"):
        joints = urdf_joints(model)
    else:
        joints = None
    try:
        # loaded from its path: MJCF includes and assets resolve relative to the file
        mj = MujocoPlant(Path(s.mjcf), physics_dt=s.physics_dt, payload=getattr(model, "payload", 0.0), joints=joints,
                         **shape)
    except ConfigError as exc:
        if exc.field == "solver.joints" and s.joints is None:
            raise ConfigError("solver.mjcf", f"the MJCF's joints do not match the robot's: {exc.message}") from None
        raise
    if mj.n_joints != n:
        raise ConfigError("solver.mjcf", f"the MJCF's arm has {mj.n_joints} joints, the robot has {n}; name them in"
                          " solver.joints")
    return mj


def build_mujoco_plant(solver, model, robot_path=None) -> MujocoPlant:
    """The MuJoCo plant of an arm: ``solver.mjcf`` if given, an MJCF arm's own file, else the paper's
    arm as MJCF or the robot's URDF (locked joints fixed) with a payload body at the end-effector;
    ``solver.armature``, ``damping`` and ``physics_dt`` applied."""
    from ..robots import Ge1997TwoLink, PlanarArm
    from ..robots.mjcf import MujocoArm
    from ..robots.urdf import planar_urdf

    s = solver
    shape = dict(armature=s.armature, damping=s.damping)
    if isinstance(model, MujocoArm):
        if s.mjcf is not None or s.joints is not None:
            raise ConfigError("solver.mjcf" if s.mjcf is not None else "solver.joints",
                              "an MJCF robot (robot.model = \"mjcf\") is its own plant: its file and robot.joints say it")
        return MujocoPlant.for_arm(model, robot_path, physics_dt=s.physics_dt, **shape)
    if s.mjcf is not None:
        return _user_mjcf(s, model, shape)
    if s.joints is not None:
        raise ConfigError("solver.joints", "a joint map is for a user MJCF (solver.mjcf); the generated model has"
                          " exactly the robot's joints")
    dt = s.physics_dt if s.physics_dt is not None else 1e-3
    if isinstance(model, Ge1997TwoLink):
        xml, extra = ge1997_mjcf(model.P, model.l1, model.l2, model.g)
        return MujocoPlant(xml, physics_dt=dt, integrator="RK4", payload=model.payload, extra_weight=extra, **shape)
    if isinstance(model, PlanarArm):
        mj = MujocoPlant.from_urdf(planar_urdf(model), f"link{model.n_joints}", (model.lengths[-1], 0.0, 0.0),
                                   physics_dt=dt, payload=model.payload, payload_inertia=model.payload_inertia, **shape)
        mj.model.opt.gravity[:] = (0.0, -model.g, 0.0)
        return mj
    if hasattr(model, "model_urdf") and hasattr(model, "fid"):  # a URDF arm through Pinocchio
        link, offset = frame_body(model)
        mj = MujocoPlant.from_urdf(model.model_urdf, link, offset, physics_dt=dt, payload=model.payload,
                                   payload_inertia=model.payload_inertia, joints=urdf_joints(model), **shape)
        mj.model.opt.gravity[:] = model.gravity_vector
        return mj
    raise ConfigError("solver.plant", f"no MuJoCo model for {type(model).__name__}")


register_plant_kind(PlantKind(
    "mujoco", "MuJoCo physics: the arm's URDF (or MJCF, or solver.mjcf) as an MjModel, stepped under a held torque",
    sampled_only=True, armature=True, compares_model=True, actuator_limits=True, build=build_mujoco_plant,
    extra="mujoco", name="MuJoCo", own_fields=("mjcf", "joints", "armature", "damping")))
