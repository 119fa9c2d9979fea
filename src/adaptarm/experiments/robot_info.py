"""What an arm is, before a config is written: ``adaptarm robot NAME|FILE``.

:func:`robot_info` loads an arm by registry name or from a URDF (or MJCF) file and reports its
joints (names, types, limits), degrees of freedom, default and candidate end-effector frames, total
mass, which task dimensions it can take (square or redundant), and — at a given control period —
the largest feedback gain K the sampled-data margin allows (:mod:`adaptarm.stability`): one scalar
K for every row, and per task row the largest diagonal K_kk. The numbers are taken over
configurations near the start (the neutral configuration or ``q``), where a run begins; far from it
the task inertia changes and so do they.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ConfigError

__all__ = ["robot_info", "format_robot_info"]

from ..robots.base import TASK_ROWS

_TASKS = tuple(TASK_ROWS)


def _load(spec: str, frame: str | None, task: str, lock: dict | None):
    """An arm model from a registry name, a URDF file or an MJCF file."""
    p = Path(spec)
    if spec.endswith((".xml", ".mjcf")):
        from ..robots.mjcf import MujocoArm

        arm = MujocoArm.from_file(p, frame=frame, task=task)
        joints = _actuated(arm)
        unknown = [j for j in (lock or {}) if j not in joints]
        if unknown:
            raise ConfigError("--lock", f"the MJCF has no joint {unknown[0]!r} among its arm's joints"
                              f" ({', '.join(joints)})")
        joints = [j for j in joints if j not in (lock or {})]  # --lock holds joints as robot.hold does
        if tuple(joints) == tuple(arm.joint_names) and not lock and frame is not None:
            return arm
        return MujocoArm.from_file(p, frame=frame or _tip_of(arm, joints[-1]), task=task, joints=joints,
                                   hold=lock or None)
    from ..robots.pinocchio_robot import PinocchioRobot

    if spec.endswith(".urdf") or p.is_file():
        return PinocchioRobot.from_urdf_file(p, frame, task=task, lock=lock)
    return PinocchioRobot.from_example(spec, frame=frame, task=task, lock=lock)


def _actuated(arm) -> list[str]:
    """The arm's joints of an MJCF: those an actuator drives, when the model has actuators on joints (a goal's
    unactuated slides, a target's, are not the arm); else every hinge and slide joint."""
    import mujoco

    model = arm.base_model
    driven = {int(model.actuator_trnid[a, 0]) for a in range(model.nu)
              if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)}
    names = [n for n, j in zip(arm.joint_names, arm.joint_ids) if int(j) in driven]
    return names or list(arm.joint_names)


def _tip_of(arm, last_joint: str) -> str:
    """The default frame of an MJCF arm: the deepest body below the last arm joint's body (its first leaf),
    where a fingertip or a tool sits, rather than a goal body elsewhere in the scene."""
    import mujoco

    model = arm.base_model
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, last_joint)
    body = int(model.jnt_bodyid[j])
    while True:
        kids = [b for b in range(model.nbody) if b != body and int(model.body_parentid[b]) == body]
        if not kids:
            return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)
        body = kids[0]


def _joints(arm) -> list[dict]:
    lo, hi = arm.joint_limits()
    types = arm.joint_types() if hasattr(arm, "joint_types") else ["revolute"] * arm.n_joints
    return [{"name": n, "type": t, "lower": float(a), "upper": float(b)}
            for n, t, a, b in zip(arm.joint_names, types, lo, hi)]


def _near(arm, q0, count: int, rng) -> list[np.ndarray]:
    lo, hi = arm.joint_limits()
    qs = [q0]
    for _ in range(count):
        qs.append(np.clip(q0 + rng.uniform(-0.2, 0.2, q0.size), lo, hi))
    return qs


def _gains(arm, qs, h: float) -> dict:
    from ..stability import inverse_task_inertias, largest_passing_gains

    pairs = list(inverse_task_inertias(arm, qs))
    g = largest_passing_gains([Dx_inv for _, Dx_inv in pairs], h)
    return {"K_scalar": g["scalar"], "K_rows": g["rows"], "cond_J": max(float(np.linalg.cond(J)) for J, _ in pairs)}


def robot_info(spec: str, *, frame: str | None = None, control_dt: float = 1e-3, q=None, lock: dict | None = None,
               samples: int = 20, seed: int = 0) -> dict:
    """A description of the arm ``spec`` (registry name, URDF or MJCF file) as a dict (see the module docstring)."""
    if not (np.isfinite(control_dt) and control_dt > 0):
        raise ConfigError("--control-dt", f"must be a positive number of seconds, got {control_dt}")
    base = _load(spec, frame, "position", lock)
    n = base.n_joints
    lo, hi = base.joint_limits()
    if q is None:  # the neutral configuration; a joint whose neutral value is not inside its limits: their middle
        q0 = np.asarray(base.neutral(), dtype=float).copy()
        bad = ~((q0 > lo) & (q0 < hi))
        q0[bad] = 0.5 * (lo[bad] + hi[bad])
    else:
        q0 = np.asarray(q, dtype=float)
        if q0.shape != (n,):
            raise ConfigError("--q", f"expected {n} joint values, got {q0.size}")
        out = np.flatnonzero((q0 < lo) | (q0 > hi))
        if out.size:
            i = int(out[0])
            raise ConfigError("--q", f"{base.joint_names[i]} = {q0[i]:.6g} is outside its limits [{lo[i]:.6g}, {hi[i]:.6g}]")
    info = {"robot": spec, "frame": base.frame, "dof": n, "joints": _joints(base),
            "mass": float(base.total_mass()) if hasattr(base, "total_mass") else None,
            "frames": base.candidate_frames() if hasattr(base, "candidate_frames") else [base.frame],
            "control_dt": control_dt, "q": q0.tolist(), "tasks": {}}
    if getattr(base, "note", ""):
        info["note"] = base.note
    rng = np.random.default_rng(seed)
    qs = None
    for task in _TASKS:
        m = TASK_ROWS[task]
        if m > n:
            info["tasks"][task] = {"rows": m, "possible": False,
                                   "why": f"{m} task rows on {n} joints (at most {n})"}
            continue
        arm = base if task == "position" else _load(spec, base.frame, task, lock)
        qs = qs if qs is not None else _near(base, q0, samples, rng)
        entry = {"rows": m, "possible": True, "kind": "square" if m == n else f"redundant ({n - m} null-space"
                 f" dimension{'s' if n - m > 1 else ''})"}
        entry.update(_gains(arm, qs, control_dt))
        if entry["cond_J"] > _SINGULAR:  # also report where the task is well conditioned
            q1 = _well_conditioned(arm, np.random.default_rng(seed))
            entry["well_conditioned"] = {"q": q1.tolist(), **_gains(arm, _near(arm, q1, samples, rng), control_dt)}
        info["tasks"][task] = entry
    return info


#: cond J above which a task is reported singular near a configuration
_SINGULAR = 1e8


def _well_conditioned(arm, rng, count: int = 200) -> np.ndarray:
    """The best-conditioned of ``count`` seeded configurations drawn within the joint limits (within ±π for
    joints with wider or no limits): where a task's margins mean something when the given q is singular."""
    lo, hi = arm.joint_limits()
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    best, best_cond = None, np.inf
    for _ in range(count):
        q = rng.uniform(lo, hi)
        c = float(np.linalg.cond(arm.jacobian(q)))
        if c < best_cond:
            best, best_cond = q, c
    return best


def format_robot_info(info: dict) -> str:
    """The report of :func:`robot_info` as text."""
    lines = [f"{info['robot']}: {info['dof']} moving joints, end-effector frame {info['frame']!r}"
             + (f", mass {info['mass']:.3g} kg" if info.get("mass") is not None else "")]
    if info.get("note"):
        lines.append(f"  note: {info['note']}")
    lines.append("  joints:")
    for j in info["joints"]:
        lim = ("no limits" if not np.isfinite(j["lower"]) else f"[{j['lower']:.4g}, {j['upper']:.4g}]")
        lines.append(f"    {j['name']:<32} {j['type']:<10} {lim}")
    lines.append(f"  frames (robot.frame): {', '.join(info['frames'])}")
    lines.append(f"  tasks (robot.task), largest K passing the margin at control_dt = {info['control_dt']:g} s"
                 f" near q = {np.round(info['q'], 3).tolist()}:")
    for task, t in info["tasks"].items():
        if not t["possible"]:
            lines.append(f"    {task:<9} not possible: {t['why']}")
            continue
        if t["cond_J"] > _SINGULAR:
            lines.append(f"    {task:<9} {t['rows']}-D, {t['kind']}; J is singular near this q (cond {t['cond_J']:.3g})")
            w = t.get("well_conditioned")
            if w is not None:
                rows = ", ".join(f"{v:.4g}" for v in w["K_rows"])
                lines.append(f"    {'':<9} near q = {np.round(w['q'], 3).tolist()} (the best conditioned of 200 seeded"
                             f" draws; give your own with --q): K ≤ {w['K_scalar']:.4g} for every row (per row alone:"
                             f" [{rows}]); cond J ≤ {w['cond_J']:.3g}")
            continue
        rows = ", ".join(f"{v:.4g}" for v in t["K_rows"])
        lines.append(f"    {task:<9} {t['rows']}-D, {t['kind']}; K ≤ {t['K_scalar']:.4g} for every row"
                     f" (per row alone: [{rows}]); cond J ≤ {t['cond_J']:.3g}")
    return "\n".join(lines)
