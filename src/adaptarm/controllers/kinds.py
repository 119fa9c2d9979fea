"""Controller kinds: each controller registers its builder under its config tag (``controller.type``).

A builder ``build(cfg, ctx) -> controller`` takes the kind's validated config table and a
:class:`ControllerContext` — what the scenario knows that a controller may use: the controller's
kinematics (no payload), the robot model (a model-based baseline's), the null-space term of a
redundant arm, and two services that read files or other tables (the networks of a layout, the
actuators' torque limits). A kind that cannot drive a redundant arm says so in one line
(``square_only``), before the null-space term is built.

A new numpy-path controller is its module (class and builder) and its config class in
``experiments/config.py``; ``tests/test_kinds.py`` checks that the registered tags equal the config's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..errors import ConfigError

__all__ = ["ControllerContext", "ControllerKind", "controller_kind", "controller_kinds", "controller_kind_of",
           "build_controller_kind"]


@dataclass(frozen=True)
class ControllerContext:
    """What a controller builder may use (module docstring)."""

    kinematics: object
    plant: object
    null_space: object = None
    #: ``network(name, rows, cols, input_dim)``: the networks of ``controller.networks.<name>``
    network: Callable | None = None
    #: ``torque_limits()``: the actuators' limits (``controller.tau_limits``, ``faults.tau_max`` or the plant's)
    torque_limits: Callable | None = None
    #: whether ``controller.kinematics_lengths`` changed the kinematics from the plant's
    own_lengths: bool = False
    #: the times of the scenario's ``[[events]]`` (a funnel that re-arms at a payload change reads them)
    event_times: tuple = ()


@dataclass(frozen=True)
class ControllerKind:
    tag: str
    build: Callable
    #: the one-line refusal for a redundant arm ("" if the kind drives one, with a null-space term)
    square_only: str = ""


_KINDS: dict[str, ControllerKind] = {}


def controller_kind(tag: str, *, square_only: str = ""):
    """Register ``builder(cfg, ctx) -> controller`` for ``controller.type = tag``."""

    def register(builder):
        if tag in _KINDS:
            raise ValueError(f"controller kind {tag!r} registered twice")
        _KINDS[tag] = ControllerKind(tag, builder, square_only)
        return builder

    return register


def controller_kinds() -> tuple[str, ...]:
    return tuple(_KINDS)


def controller_kind_of(tag: str) -> ControllerKind:
    kind = _KINDS.get(tag)
    if kind is None:
        raise ConfigError("controller.type", f"unknown controller {tag!r}; known: {', '.join(_KINDS)}")
    return kind


def build_controller_kind(cfg, ctx: ControllerContext):
    """The controller of a validated ``controller`` table, by its kind's builder."""
    return controller_kind_of(cfg.type).build(cfg, ctx)
