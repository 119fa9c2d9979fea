"""Plant kinds: each declares what the rest of the code would otherwise infer from its name.

A plant kind is the value of ``solver.plant``. Its :class:`PlantKind` says how it runs (sampled only,
at its own rate), what the pre-run checks read from it (the joint armature that shapes its inertia,
a task frame to compare with the robot model, the torque limits of its actuators), which extra it
needs, its builder ``build(solver, model, robot_path) -> plant`` (None: the robot model itself), and the
``solver`` fields only it reads (``own_fields``: the config refuses them with any other plant, through
:func:`foreign_field`).
:func:`run_mode`, :func:`control_period` and :func:`check_step` are the one decision of the mode
and the period, read by the scenario, the tuner and the margins alike.

A new plant is its module (with a :func:`plant_kind` declaration) and its tag in the config's
``solver.plant``; ``tests/test_kinds.py`` checks that the registered tags equal the config's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..errors import ConfigError

__all__ = ["PlantKind", "register_plant_kind", "plant_kind", "plant_kinds", "run_mode", "control_period", "compare_model",
           "check_step", "close_plant", "whole_steps", "foreign_field"]


@dataclass(frozen=True)
class PlantKind:
    """What a ``solver.plant`` kind declares (module docstring)."""

    tag: str
    summary: str
    #: runs under the sampled-data loop only (it advances itself; no co-simulation)
    sampled_only: bool = False
    #: imposes its own control period (``control_dt`` is the plant's, not the config's)
    own_rate: bool = False
    #: ``solver.armature`` shapes its joint-space inertia (the margins add it)
    armature: bool = False
    #: has a task frame to compare with the robot model before the run (``solver.consistency_check``)
    compares_model: bool = False
    #: can state its actuators' torque limits (``torque_limits``) when the config gives none
    actuator_limits: bool = False
    #: ``build(solver, model, robot_path) -> plant`` (None: the robot model itself, co-simulated or
    #: wrapped in :class:`~adaptarm.sim.plant.ModelPlant`)
    build: Callable | None = None
    #: the pip extra the kind needs
    extra: str | None = None
    #: its name in messages ("the MuJoCo plant")
    name: str = ""
    #: the ``solver`` fields that only this kind reads: set with another plant, each is a one-line error
    own_fields: tuple[str, ...] = ()


_KINDS: dict[str, PlantKind] = {}


def register_plant_kind(kind: PlantKind) -> PlantKind:
    if kind.tag in _KINDS:
        raise ValueError(f"plant kind {kind.tag!r} registered twice")
    _KINDS[kind.tag] = kind
    return kind


def _load() -> None:
    # the shipped kinds declare themselves in their own modules (which import their extras lazily)
    from . import drake_plant, gym_plant, mujoco_plant, plant, pybullet_plant  # noqa: F401


def plant_kinds() -> tuple[str, ...]:
    _load()
    return tuple(_KINDS)


def plant_kind(tag: str) -> PlantKind:
    _load()
    kind = _KINDS.get(tag)
    if kind is None:
        raise ConfigError("solver.plant", f"unknown plant {tag!r}; known: {', '.join(_KINDS)}")
    return kind


def foreign_field(solver) -> tuple[str, str] | None:
    """The first ``solver`` field set that belongs to another plant kind than ``solver.plant`` (its
    ``own_fields``), as ``(field, why)``, or None."""
    _load()
    for kind in _KINDS.values():
        if kind.tag == solver.plant:
            continue
        for f in kind.own_fields:
            if getattr(solver, f) is not None:
                return f"solver.{f}", f"applies to the {kind.name} plant only (solver.plant = \"{kind.tag}\")"
    return None


def run_mode(solver) -> str:
    """``solver.mode``, or the plant kind's default: sampled for a plant that runs sampled only."""
    return solver.mode or ("sampled" if plant_kind(solver.plant).sampled_only else "continuous")


def control_period(solver, plant=None) -> float:
    """The controller's period in sampled mode: the plant's own (``plant.control_dt``) for a kind
    with its own rate, else ``solver.control_dt``."""
    if plant is not None and plant_kind(solver.plant).own_rate:
        return float(plant.control_dt)
    return float(solver.control_dt)


def check_step(solver) -> float:
    """The step the pre-run margins use: the control period in sampled mode, the RK4 step in
    continuous mode (a kind with its own rate reports it only once built: ``control_dt`` before)."""
    return float(solver.control_dt) if run_mode(solver) == "sampled" else float(solver.dt)


def whole_steps(dt: float, step: float, engine: str) -> int:
    """The physics steps of ``step`` seconds in one control period ``dt`` of a plant that steps itself
    (``engine`` names it in the error); a period that is not a whole number of them is a one-line
    :class:`ConfigError` on ``solver.control_dt``."""
    n = int(round(dt / step))
    if n < 1 or abs(n * step - dt) > 1e-9 * dt:
        raise ConfigError("solver.control_dt", f"{dt:g} s must be a multiple of the {engine} {step:g} s")
    return n


def close_plant(plant) -> None:
    """Release what a built plant holds (an environment, a renderer), if it holds anything."""
    close = getattr(plant, "close", None)
    if callable(close):
        close()


def compare_model(model, plant, q0, *, frame=None, tolerance: float = 1e-3, count: int = 6, seed: int = 0) -> dict:
    """The robot model against a plant with its own task frame (``find_frame``, ``frame_kinematics``:
    MuJoCo, Gymnasium) before a run: at the start and ``count − 1`` configurations near it (±0.3 rad,
    inside the limits), the displacement of the task frame from the start and the position rows of J,
    model against plant — displacements, so a base offset between the two is no gap. A gap above
    ``tolerance`` (``solver.consistency_tolerance``) is a one-line :class:`ConfigError` naming the
    worst configuration and the gap; returns the gaps."""
    import numpy as np

    found = plant.find_frame([frame, getattr(model, "frame", None), "payload", "tip", "fingertip", "ee",
                              "end_effector"])
    if found is None:
        raise ConfigError("solver.frame", "the plant's model has no site or body named like the robot's task frame:"
                          " name it in solver.frame (or set solver.consistency_check = \"off\")")
    rows = min(model.position_dims, 3)
    n = model.n_joints
    lo, hi = model.joint_limits() if hasattr(model, "joint_limits") else (np.full(n, -np.inf), np.full(n, np.inf))
    rng = np.random.default_rng(seed)
    q0 = np.asarray(q0, dtype=float)
    qs = [q0] + [np.clip(q0 + rng.uniform(-0.3, 0.3, q0.size), lo, hi) for _ in range(count - 1)]
    x0m = model.forward_kinematics(q0)[:rows]
    x0p = plant.frame_kinematics(q0, found)[0][:rows]
    worst = (0.0, 0.0, q0)
    for q in qs:
        xm, Jm = model.forward_kinematics(q)[:rows], model.jacobian(q)[:rows]
        xp, Jp = plant.frame_kinematics(q, found)
        gx = float(np.max(np.abs((xm - x0m) - (xp[:rows] - x0p))))
        gj = float(np.max(np.abs(Jm - Jp[:rows])))
        if max(gx, gj) > max(worst[0], worst[1]):
            worst = (gx, gj, q)
    gx, gj, q = worst
    if max(gx, gj) > tolerance:
        raise ConfigError("solver.consistency_check", f"the robot model and the {getattr(plant, 'label', 'MuJoCo plant')} disagree: at q ="
                          f" {np.round(q, 3).tolist()} the task frame's displacement differs by {gx:.3g} m and J by"
                          f" {gj:.3g} m/rad (plant frame {found[2]!r}; tolerance {tolerance:g}): fix the robot model,"
                          " name the plant's frame in solver.frame, or set solver.consistency_check = \"off\"")
    return {"frame": found[2], "gap_x": gx, "gap_J": gj, "configurations": len(qs)}
