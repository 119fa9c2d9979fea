"""Scheduled changes to the plant during a run.

An event has a time ``t`` and ``apply(plant) -> plant``. The simulator stops its
integration exactly at ``t`` (the step before is shortened, never straddles it),
swaps the plant, and continues; the state ``(q, q̇, weights)`` is continuous across
the event. Samples at ``t`` are recorded with the new plant (right-continuous).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ShapeError

__all__ = ["Event", "PayloadChange"]


class Event:
    t: float

    def apply(self, plant):  # pragma: no cover - interface
        raise NotImplementedError

    def describe(self) -> dict:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass(frozen=True)
class PayloadChange(Event):
    """At time ``t`` the plant's payload becomes ``mass`` kg (0 removes it)."""

    t: float
    mass: float
    #: the compiled loop runs it (one plant epoch per segment); a subclass that changes more sets False
    compiled = True

    def __post_init__(self):
        if not np.isfinite(self.t) or self.t < 0:
            raise ShapeError(f"event time must be finite and >= 0, got {self.t}")
        if not np.isfinite(self.mass) or self.mass < 0:
            raise ShapeError(f"payload mass must be finite and >= 0, got {self.mass}")

    def apply(self, plant):
        return plant.with_payload(self.mass)

    def describe(self):
        return {"type": "payload", "t": self.t, "mass": self.mass}
