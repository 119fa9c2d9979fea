"""Integrators, events, plants and the closed-loop simulators."""

from .events import Event, PayloadChange
from .integrators import rk4_step
from .plant import ModelPlant, Plant
from .simulate import SOLVERS, simulate, simulate_sampled


def __getattr__(name):  # optional plants, imported when asked for (they need extras)
    if name == "GymPlant":
        from .gym_plant import GymPlant

        return GymPlant
    if name == "MujocoPlant":
        from .mujoco_plant import MujocoPlant

        return MujocoPlant
    raise AttributeError(name)


__all__ = ["simulate", "simulate_sampled", "SOLVERS", "Event", "PayloadChange", "rk4_step", "Plant", "ModelPlant",
           "GymPlant", "MujocoPlant"]
