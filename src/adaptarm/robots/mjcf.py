r"""MJCF arms through MuJoCo itself (extra ``mujoco``): ``robot.model = "mjcf"``.

:class:`MujocoArm` gives the :class:`RobotModel` interface for an arm that exists only as a MuJoCo
model: ``joints`` names the arm's hinge and slide joints (unset: every hinge and slide joint), every
other joint is held at its initial value (``hold``, default the model's ``qpos0``), and the task is
that of a ``frame`` — a site, or a body's origin. Everything comes from MuJoCo's own algorithms on the
same model the plant simulates:

* x from ``mj_kinematics`` (``site_xpos`` / ``xpos``), J from ``mj_jacSite`` / ``mj_jacBody``, J̇ from
  ``mj_jacDot`` (analytic, the arm's columns);
* :math:`D` from ``mj_crb`` / ``mj_fullM`` (the arm's block: with the held joints at rest that is
  the reduced arm's inertia exactly), the bias :math:`C\dot q + G` and :math:`G` from ``mj_rne``;
* :math:`C(q, \dot q)` from the Christoffel symbols of :math:`D`, its partial derivatives by central
  differences (step 1e-6: error ~1e-9 of D's scale), so that :math:`\dot D - 2C` is skew-symmetric and
  :math:`C\dot q` equals MuJoCo's bias minus gravity to that accuracy (tested).

Tasks as for URDF arms (:mod:`adaptarm.robots.pinocchio_robot`): ``"planar"`` (x, y), ``"position"``
(x, y, z) and ``"pose"`` (position and the rotation vector :math:`\log(R_0^TR)`, orientation rows
:math:`J_{\log}\,\omega_{\text{local}}`). Joint armature and damping in the MJCF are the plant's; the
model's D is the rigid-body inertia plus the armature (MuJoCo's ``qM`` includes it).

Payload: a point mass at the frame (and a rotational inertia I·1₃), added to the frame's body — its
mass, centre of mass and inertia re-diagonalised — in a copy of the model (``with_payload``).
"""

from __future__ import annotations

import copy
import os
import threading
from pathlib import Path

import numpy as np

from ..errors import ConfigError, MissingExtraError, ShapeError
from .base import TASK_ROWS, RobotModel

__all__ = ["MujocoArm", "joint_map", "merge_point_mass", "log3", "jlog3", "check_mjcf_files"]

TASKS = TASK_ROWS

#: the most an MJCF and every file it includes may hold together
MAX_MJCF_BYTES = 64 * 2**20
#: the most its asset files (meshes, textures, height fields, skins) may hold together
MAX_MJCF_ASSET_BYTES = 1024 * 2**20
#: the most elements an MJCF may expand to (``<replicate>`` copies, ``<composite>``/``<flexcomp>`` grids
#: counted): the largest shipped-with-MuJoCo arm scenes have a few thousand
MAX_MJCF_ELEMENTS = 200_000

#: asset elements and the attributes that name a file, with the compiler directory each is found in
_ASSET_FILES = {"mesh": ("meshdir", ("file",)), "skin": ("meshdir", ("file",)), "hfield": ("assetdir", ("file",)),
                "texture": ("texturedir", ("file", "fileright", "fileleft", "fileup", "filedown", "filefront",
                                           "fileback"))}


def _count(text: str | None, field: str, f, tag: str) -> int:
    """The product of a ``count`` attribute's integers (``"3"``, ``"4 4 1"``); non-numbers are MuJoCo's to refuse."""
    n = 1
    for v in (text or "1").split():
        try:
            n *= max(int(v), 1)
        except ValueError:
            return 1
        if n > MAX_MJCF_ELEMENTS:
            raise ConfigError(field, f"{f}: a <{tag}> expands to more than {MAX_MJCF_ELEMENTS} copies")
    return n


def check_mjcf_files(path, read_user_file=None, field: str = "solver.mjcf") -> None:
    """The checks on a user's MJCF before MuJoCo reads any of it.

    * the size cap (and a text check) on the MJCF and on every file it ``<include>`` s (or attaches as an
      asset ``<model>``), recursively, relative to the main file's folder as MuJoCo resolves them;
    * what the model *expands* to: every element counted as many times as the ``<replicate>`` copies around it
      (nested ones multiply, through includes too) and ``<composite>``/``<flexcomp>`` grids by their counts,
      at most :data:`MAX_MJCF_ELEMENTS` — a few hundred bytes of nested replicates make millions of bodies;
    * every asset file (mesh, texture, height field, skin) that exists must be a regular file (a FIFO or a
      device would block or never end MuJoCo's read) and all of them together under
      :data:`MAX_MJCF_ASSET_BYTES`; one that does not exist is left to MuJoCo's own message.
    """
    import stat
    import xml.etree.ElementTree as ET

    if read_user_file is None:
        from .._io import read_user_file
    path = Path(path)
    folder, total, seen, todo = path.parent, 0, set(), [(path, 1)]
    elements, dirs, assets = 0, {}, []
    while todo:
        f, mult = todo.pop()
        if f.resolve() in seen:
            continue  # MuJoCo refuses a repeated include itself, in one line
        seen.add(f.resolve())
        by = f" (included by {path.name})" if f != path else ""
        try:
            raw = read_user_file(f, "MJCF", MAX_MJCF_BYTES - total)
            text = raw.decode("utf-8")
            root = ET.fromstring(text)
        except ConfigError as exc:
            raise ConfigError(field, exc.message + by) from None
        except UnicodeDecodeError:
            raise ConfigError(field, f"{f}: not an MJCF file (not UTF-8 text)") from None
        except ET.ParseError as exc:
            raise ConfigError(field, f"{f}: not valid XML ({exc})") from None
        total += len(raw)
        stack = [(root, mult)]
        while stack:  # depth first, each element with the number of copies it stands for
            el, m = stack.pop()
            elements += m
            if elements > MAX_MJCF_ELEMENTS:
                raise ConfigError(field, f"{f}{by}: the model expands to more than {MAX_MJCF_ELEMENTS} elements"
                                  " (<replicate> copies counted); a robot arm needs far fewer")
            tag = el.tag if isinstance(el.tag, str) else ""
            if tag in ("replicate", "composite", "flexcomp"):
                m *= _count(el.get("count"), field, f, tag)
                if tag != "replicate":
                    elements += m
                if elements > MAX_MJCF_ELEMENTS or m > MAX_MJCF_ELEMENTS:
                    raise ConfigError(field, f"{f}{by}: the model expands to more than {MAX_MJCF_ELEMENTS} elements"
                                      f" (a <{tag}> of {m} copies); a robot arm needs far fewer")
            if tag == "compiler":
                dirs.update({k: el.get(k) for k in ("meshdir", "texturedir", "assetdir") if el.get(k)})
            elif tag in ("include", "model") and el.get("file"):
                todo.append((folder / el.get("file"), m))
            elif tag in _ASSET_FILES:
                d, attrs = _ASSET_FILES[tag]
                assets += [(tag, d, el.get(a)) for a in attrs if el.get(a)]
            stack.extend((c, m) for c in el)
    asset_bytes = 0
    for tag, d, name in assets:
        base = dirs.get(d) or dirs.get("assetdir") or ""
        p = folder / base / name
        try:
            st = os.stat(p)
        except (OSError, ValueError):
            continue  # missing: MuJoCo names it
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(field, f"{p}: the <{tag}> file is not a regular file (a device, pipe or socket)")
        asset_bytes += st.st_size
        if asset_bytes > MAX_MJCF_ASSET_BYTES:
            raise ConfigError(field, f"{p}: the model's asset files hold more than the {MAX_MJCF_ASSET_BYTES}"
                              " bytes allowed together")


def _mj():
    try:
        import mujoco
    except ImportError:
        raise MissingExtraError("MJCF arms", "mujoco") from None
    return mujoco


def _hat(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def log3(R) -> np.ndarray:
    """The rotation vector φ with exp([φ]×) = R (|φ| < π)."""
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    th = float(np.arccos(c))
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-6:
        return w * (1.0 + th * th / 6.0)
    return w * (th / np.sin(th))


def jlog3(R) -> np.ndarray:
    """:math:`J_{\\log}(R)` with :math:`\\dot\\phi = J_{\\log}\\,\\omega_{\\text{local}}` (the inverse right Jacobian of SO(3))."""
    phi = log3(R)
    th = float(np.linalg.norm(phi))
    P = _hat(phi)
    if th < 1e-6:
        k = 1.0 / 12.0 + th * th / 720.0
    else:
        k = 1.0 / th ** 2 - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th))
    return np.eye(3) + 0.5 * P + k * (P @ P)


def joint_map(mj, model, joints, field: str = "solver.joints"):
    """``(names, joint ids, qpos addresses, dof addresses)`` of the arm's joints in a MuJoCo model.

    ``joints`` names them (hinge or slide joints, in the robot's order); ``None`` takes every hinge
    and slide joint and requires that the model has no other joints.
    """
    kinds = {int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE)}
    have = [mj.mj_id2name(model, mj.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
    if joints is None:
        ids = [j for j in range(model.njnt) if int(model.jnt_type[j]) in kinds]
        if model.njnt - len(ids):
            raise ConfigError(field, f"the MuJoCo model has {model.njnt - len(ids)} free or ball joints; name the"
                              " arm's joints")
        names = [have[j] for j in ids]
    else:
        names = [str(j) for j in joints]
        ids = []
        for name in names:
            j = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise ConfigError(field, f"the MuJoCo model has no joint {name!r}; it has {', '.join(map(str, have))}")
            if int(model.jnt_type[j]) not in kinds:
                raise ConfigError(field, f"joint {name!r} is not a hinge or slide joint")
            ids.append(j)
        if len(set(ids)) != len(ids):
            raise ConfigError(field, "a joint is named twice")
    if not ids:
        raise ConfigError(field, "the MuJoCo model has no hinge or slide joints")
    return (tuple(names), np.array(ids, dtype=int), np.array([model.jnt_qposadr[j] for j in ids], dtype=int),
            np.array([model.jnt_dofadr[j] for j in ids], dtype=int))


def merge_point_mass(mj, model, base, body: int, r, mass: float, inertia: float = 0.0) -> None:
    """Write into ``model`` the body ``body`` of ``base`` with a point mass ``mass`` at ``r`` (body
    coordinates) and a rotational inertia ``inertia``·1₃ added: mass, centre of mass and the inertia
    tensor by the parallel-axis theorem, re-diagonalised (principal axes into ``body_iquat``)."""
    b = body
    r = np.asarray(r, dtype=float)
    m0, c0 = float(base.body_mass[b]), np.array(base.body_ipos[b], dtype=float)
    Rq = np.zeros(9)
    mj.mju_quat2Mat(Rq, np.array(base.body_iquat[b], dtype=float))
    Rq = Rq.reshape(3, 3)
    I0 = Rq @ np.diag(base.body_inertia[b]) @ Rq.T  # about c0, in body coordinates
    m1 = m0 + float(mass)
    c1 = (m0 * c0 + mass * r) / m1 if m1 > 0 else c0
    par = lambda m, v: m * (float(v @ v) * np.eye(3) - np.outer(v, v))
    I1 = I0 + par(m0, c0 - c1) + par(float(mass), r - c1) + float(inertia) * np.eye(3)
    ev, V = np.linalg.eigh(0.5 * (I1 + I1.T))
    if np.linalg.det(V) < 0:
        V[:, 0] = -V[:, 0]
    quat = np.zeros(4)
    mj.mju_mat2Quat(quat, np.ascontiguousarray(V).ravel())
    model.body_mass[b] = m1
    model.body_ipos[b] = c1
    model.body_iquat[b] = quat
    model.body_inertia[b] = np.maximum(ev, 1e-12)


class MujocoArm(RobotModel):
    """An arm of a MuJoCo model (see the module docstring)."""

    def __init__(self, model, frame: str | None = None, *, joints=None, task: str = "position", hold: dict | None = None,
                 payload: float = 0.0, payload_inertia: float = 0.0, orientation_reference=None, name: str = "mjcf",
                 _base=None):
        mj = _mj()
        self._mj = mj
        if task not in TASKS:
            raise ConfigError("robot.task", f"expected one of {', '.join(TASKS)}, got {task!r}")
        self.task, self.name = task, name
        self.base_model = model if _base is None else _base
        names, ids, self.qadr, self.dadr = joint_map(mj, self.base_model, joints, field="robot.joints")
        self._joint_names = list(names)
        self.joint_ids = ids
        self.n_joints = len(ids)
        self.task_dim = TASKS[task]
        self.hold_qpos = np.array(self.base_model.qpos0, dtype=float)
        for jname, value in (hold or {}).items():
            j = mj.mj_name2id(self.base_model, mj.mjtObj.mjOBJ_JOINT, str(jname))
            if j < 0:
                raise ConfigError(f"robot.hold.{jname}", f"the MJCF has no joint {jname!r}")
            if j in ids:
                raise ConfigError(f"robot.hold.{jname}", "is one of the arm's joints (robot.joints), not a held one")
            if int(self.base_model.jnt_type[j]) not in (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE)):
                raise ConfigError(f"robot.hold.{jname}", "is a ball or free joint: only hinge and slide joints take a"
                                  " held value (a ball or free joint stays at the model's qpos0)")
            self.hold_qpos[self.base_model.jnt_qposadr[j]] = float(value)
        self.frame = self._resolve_frame(frame)
        if not (np.isfinite(payload) and payload >= 0 and np.isfinite(payload_inertia) and payload_inertia >= 0):
            raise ShapeError("payload: must be a non-negative finite mass (and inertia)")
        self.payload, self.payload_inertia = float(payload), float(payload_inertia)
        self.model = self._with_point_mass(self.base_model, payload, payload_inertia) if (payload or payload_inertia) \
            else self.base_model
        self._local = threading.local()
        self.note = ""
        self.path = None  # the MJCF file, when made from one (an animation renders it)
        self.R0 = np.eye(3) if orientation_reference is None else np.asarray(orientation_reference, dtype=float)
        if orientation_reference is None and task == "pose":
            self.R0 = self._rotation(self.neutral())

    # ------------------------------------------------------------ construction
    @classmethod
    def from_file(cls, path, frame: str | None = None, **kw) -> "MujocoArm":
        """An MJCF file (includes and assets relative to it)."""
        mj = _mj()
        p = Path(path)
        check_mjcf_files(p, field="robot.path")  # exists, a regular file, its includes and assets too
        try:
            model = mj.MjModel.from_xml_path(os.fspath(p))
        except Exception as exc:
            raise ConfigError("robot.path", f"MuJoCo cannot load this model ({str(exc).splitlines()[0]})") from None
        kw.setdefault("name", p.stem)
        arm = cls(model, frame, **kw)
        arm.path = p
        return arm

    def _resolve_frame(self, frame):
        mj, model = self._mj, self.base_model
        sites = [mj.mj_id2name(model, mj.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
        bodies = [mj.mj_id2name(model, mj.mjtObj.mjOBJ_BODY, i) for i in range(1, model.nbody)]
        if frame is None:  # the body of the last arm joint
            frame = bodies[int(model.jnt_bodyid[self.joint_ids[-1]]) - 1]
        sid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, frame)
        if sid >= 0:
            self._site, self._body = sid, int(model.site_bodyid[sid])
            return frame
        bid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_BODY, frame)
        if bid <= 0:
            raise ConfigError("robot.frame", f"the MJCF has no site or body {frame!r}; sites: "
                              f"{', '.join(s for s in sites if s) or 'none'}; bodies: {', '.join(b for b in bodies if b)}")
        self._site, self._body = -1, bid
        return frame

    @property
    def frame_site(self) -> tuple[int, int]:
        """``(site id or −1, body id)`` of the task frame in the model."""
        return self._site, self._body

    @property
    def frame_point(self) -> tuple[int, np.ndarray]:
        """``(body id, the frame's position in that body)``: where a payload is fixed."""
        r = np.array(self.base_model.site_pos[self._site], dtype=float) if self._site >= 0 else np.zeros(3)
        return self._body, r

    def _with_point_mass(self, base, mass: float, inertia: float):
        """A copy of the model with a point mass (and I·1₃) at the frame, merged into the frame's body."""
        model = copy.copy(base)
        body, r = self.frame_point
        merge_point_mass(self._mj, model, base, body, r, mass, inertia)
        return model

    def _clone(self, **changes):
        kw = dict(frame=self.frame, joints=self._joint_names, task=self.task, payload=self.payload,
                  payload_inertia=self.payload_inertia, orientation_reference=self.R0, name=self.name)
        kw.update(changes)
        frame = kw.pop("frame")
        out = MujocoArm(self.base_model, frame, _base=self.base_model, **kw)
        out.hold_qpos = self.hold_qpos.copy()
        out.note = self.note
        out.path = self.path
        return out

    def with_payload(self, mass: float) -> "MujocoArm":
        return self._clone(payload=float(mass))

    def with_orientation_reference(self, R0) -> "MujocoArm":
        return self._clone(orientation_reference=np.asarray(R0, dtype=float))

    # ------------------------------------------------------------ data per thread
    @property
    def data(self):
        d = getattr(self._local, "data", None)
        if d is None:
            d = self._mj.MjData(self.model)
            d.qpos[:] = self.hold_qpos
            self._local.data = d
        return d

    def _set(self, q, qd=None):
        d = self.data
        d.qpos[:] = self.hold_qpos
        d.qpos[self.qadr] = np.asarray(q, dtype=float)
        d.qvel[:] = 0.0
        if qd is not None:
            d.qvel[self.dadr] = np.asarray(qd, dtype=float)
        return d

    # ------------------------------------------------------------ description
    @property
    def joint_names(self) -> list[str]:
        return list(self._joint_names)

    def skeleton(self, q) -> np.ndarray:
        """World positions (m) of the base, the arm's joint anchors and the task frame at ``q``,
        shape ``(n + 2, 3)``: the polyline an animation draws."""
        mj, model = self._mj, self.model
        d = self._set(q)
        mj.mj_kinematics(model, d)
        base = d.xpos[int(model.jnt_bodyid[self.joint_ids[0]])].copy()
        pts = [base] + [d.xanchor[j].copy() for j in self.joint_ids] + [self._frame_pose(d)[0]]
        return np.array(pts)

    def joint_types(self) -> list[str]:
        hinge = int(self._mj.mjtJoint.mjJNT_HINGE)
        return ["revolute" if int(self.model.jnt_type[j]) == hinge else "prismatic" for j in self.joint_ids]

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        lim = np.asarray(self.model.jnt_limited[self.joint_ids], dtype=bool)
        rng = np.asarray(self.model.jnt_range[self.joint_ids], dtype=float)
        lo = np.where(lim, rng[:, 0], -np.inf)
        hi = np.where(lim, rng[:, 1], np.inf)
        return lo, hi

    def neutral(self) -> np.ndarray:
        return np.asarray(self.base_model.qpos0, dtype=float)[self.qadr].copy()

    def total_mass(self) -> float:
        return float(np.sum(self.model.body_mass[1:]))

    def candidate_frames(self) -> list[str]:
        mj, model = self._mj, self.model
        sites = [mj.mj_id2name(model, mj.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
        parents = set(int(p) for p in model.body_parentid[1:])
        leaves = [mj.mj_id2name(model, mj.mjtObj.mjOBJ_BODY, b) for b in range(1, model.nbody) if b not in parents]
        return [s for s in sites + leaves if s]

    @property
    def position_dims(self) -> int:
        return 3 if self.task == "pose" else self.task_dim

    # ------------------------------------------------------------ kinematics
    def _frame_pose(self, d):
        if self._site >= 0:
            return d.site_xpos[self._site].copy(), d.site_xmat[self._site].reshape(3, 3).copy()
        return d.xpos[self._body].copy(), d.xmat[self._body].reshape(3, 3).copy()

    def _point(self, d):
        return d.site_xpos[self._site] if self._site >= 0 else d.xpos[self._body]

    def rotation(self, q) -> np.ndarray:
        """The task frame's rotation matrix in the world frame at ``q`` (the pose task's R, before R₀)."""
        d = self._set(q)
        self._mj.mj_kinematics(self.model, d)
        return self._frame_pose(d)[1]

    _rotation = rotation

    def _task(self, p, R, jp, jr):
        if self.task == "planar":
            return p[:2], jp[:2]
        if self.task == "position":
            return p, jp
        Rrel = self.R0.T @ R
        return np.concatenate([p, log3(Rrel)]), np.vstack([jp, jlog3(Rrel) @ (R.T @ jr)])

    def _kinematics(self, q):
        mj, model = self._mj, self.model
        d = self._set(q)
        mj.mj_kinematics(model, d)
        mj.mj_comPos(model, d)
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mj.mj_jac(model, d, jp, jr, self._point(d).copy(), self._body)
        p, R = self._frame_pose(d)
        return self._task(p, R, jp[:, self.dadr], jr[:, self.dadr])

    def forward_kinematics(self, q):
        return self._kinematics(q)[0].copy()

    def jacobian(self, q):
        return self._kinematics(q)[1].copy()

    def jacobian_dot(self, q, qd):
        """:math:`\\dot J` by ``mj_jacDot`` (position rows); the pose's orientation rows by a central
        difference along q̇ (they hold J_log, whose rate MuJoCo does not give)."""
        mj, model = self._mj, self.model
        d = self._set(q, qd)
        mj.mj_kinematics(model, d)
        mj.mj_comPos(model, d)
        mj.mj_comVel(model, d)
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mj.mj_jacDot(model, d, jp, jr, self._point(d).copy(), self._body)
        Jdp = jp[:, self.dadr]
        if self.task == "planar":
            return Jdp[:2]
        if self.task == "position":
            return Jdp
        h = 1e-6
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        rows = (self._kinematics(q + h * qd)[1][3:] - self._kinematics(q - h * qd)[1][3:]) / (2 * h)
        return np.vstack([Jdp, rows])

    # ------------------------------------------------------------ dynamics
    def mass_matrix(self, q):
        mj, model = self._mj, self.model
        d = self._set(q)
        mj.mj_kinematics(model, d)
        mj.mj_comPos(model, d)
        mj.mj_crb(model, d)
        M = np.zeros((model.nv, model.nv))
        mj.mj_fullM(model, d, M)
        return M[np.ix_(self.dadr, self.dadr)]

    def bias(self, q, qd):
        """:math:`C(q,\\dot q)\\dot q + G(q)` by ``mj_rne``."""
        mj, model = self._mj, self.model
        d = self._set(q, qd)
        mj.mj_kinematics(model, d)
        mj.mj_comPos(model, d)
        mj.mj_comVel(model, d)
        out = np.zeros(model.nv)
        mj.mj_rne(model, d, 0, out)
        return out[self.dadr]

    def gravity(self, q):
        return self.bias(q, np.zeros(self.n_joints))

    def coriolis_matrix(self, q, qd, h: float = 1e-6):
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        n = self.n_joints
        dD = np.empty((n, n, n))  # dD[k] = ∂D/∂q_k
        for k in range(n):
            e = np.zeros(n)
            e[k] = h
            dD[k] = (self.mass_matrix(q + e) - self.mass_matrix(q - e)) / (2 * h)
        # C_ij = Σ_k ½(∂D_ij/∂q_k + ∂D_ik/∂q_j − ∂D_jk/∂q_i) q̇_k
        A = np.einsum("kij,k->ij", dD, qd)
        B = np.einsum("jik,k->ij", dD, qd)
        Cc = np.einsum("ijk,k->ij", dD, qd)
        return 0.5 * (A + B - Cc)

    def potential_energy(self, q):
        mj, model = self._mj, self.model
        d = self._set(q)
        mj.mj_kinematics(model, d)
        g = np.asarray(model.opt.gravity, dtype=float)
        return float(-np.sum(model.body_mass[1:, None] * d.xipos[1:] * g[None, :]))

    def forward_dynamics(self, q, qd, tau):
        return np.linalg.solve(self.mass_matrix(q), np.asarray(tau, float) - self.bias(q, qd))

    def describe(self):
        return {**super().describe(), "name": self.name, "frame": self.frame, "task": self.task,
                "joints": self.joint_names, "payload": self.payload}
