"""Integrators, events and the closed-loop simulator."""

from .events import Event, PayloadChange
from .integrators import rk4_step
from .simulate import SOLVERS, simulate

__all__ = ["simulate", "SOLVERS", "Event", "PayloadChange", "rk4_step"]
