"""Plant kinds: each declares what the rest of the code would otherwise infer from its name.

A plant kind is the value of ``solver.plant``. Its :class:`PlantKind` says how it runs (sampled only,
at its own rate), what the pre-run checks read from it (the joint armature that shapes its inertia,
a task frame to compare with the robot model, the torque limits of its actuators), which extra it
needs, and its builder ``build(solver, model, robot_path) -> plant`` (None: the robot model itself).
:func:`run_mode`, :func:`control_period` and :func:`check_step` are the one decision of the mode
and the period, read by the scenario, the tuner and the margins alike.

A new plant is its module (with a :func:`plant_kind` declaration) and its tag in the config's
``solver.plant``; ``tests/test_kinds.py`` checks that the registered tags equal the config's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..errors import ConfigError

__all__ = ["PlantKind", "register_plant_kind", "plant_kind", "plant_kinds", "run_mode", "control_period",
           "check_step", "close_plant"]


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


_KINDS: dict[str, PlantKind] = {}


def register_plant_kind(kind: PlantKind) -> PlantKind:
    if kind.tag in _KINDS:
        raise ValueError(f"plant kind {kind.tag!r} registered twice")
    _KINDS[kind.tag] = kind
    return kind


def _load() -> None:
    # the shipped kinds declare themselves in their own modules (which import their extras lazily)
    from . import gym_plant, mujoco_plant, plant  # noqa: F401


def plant_kinds() -> tuple[str, ...]:
    _load()
    return tuple(_KINDS)


def plant_kind(tag: str) -> PlantKind:
    _load()
    kind = _KINDS.get(tag)
    if kind is None:
        raise ConfigError("solver.plant", f"unknown plant {tag!r}; known: {', '.join(_KINDS)}")
    return kind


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


def close_plant(plant) -> None:
    """Release what a built plant holds (an environment, a renderer), if it holds anything."""
    close = getattr(plant, "close", None)
    if callable(close):
        close()
