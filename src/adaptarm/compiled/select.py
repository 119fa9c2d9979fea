"""The one backend decision: which path runs a loop, and why.

:func:`choose_backend` is a pure function of what is asked for and what the objects offer; the
continuous loop, the sampled loop and :class:`~adaptarm.controllers.RealtimeStepper` all call it
and none decides again. It reads capabilities, never types:

* a controller with a compiled form has ``compiled_obstacle()`` returning ``""`` (else why not);
* a plant or kinematics with a compiled form has ``chain_parameters()`` returning a dict (a
  planar chain: the paper's arm, :class:`~adaptarm.robots.PlanarArm`), or is a URDF arm (Pinocchio) or an
  MJCF arm (its MuJoCo model) of revolute and prismatic joints (:func:`adaptarm.compiled.chain_spatial.from_robot`);
* a reference with one has ``compiled_form()`` returning its arrays;
* an event with one has ``compiled = True`` (a payload change).

The whole-loop path (``loop=`` given: the continuous RK4 co-simulation) needs all of them; the
controller-only path (``loop=None``: the sampled loop and the real-time step) needs the
controller alone, with any kinematics; which compiled step it then runs (x and J in the kernel from a
planar or a spatial chain, or from Python) is :func:`choose_step_form`. Whether the sampled loop then runs whole periods in one
kernel (MuJoCo's ``mj_step`` inside it) is :func:`choose_sampled_loop`, with its reason recorded in
the result (``info["loop"]``, ``info["loop_note"]``).
"""

from __future__ import annotations

from typing import NamedTuple

from ..errors import ConfigError, MissingExtraError
from . import available, fallback

__all__ = ["BACKENDS", "Choice", "LoopNeeds", "StepForm", "choose_backend", "choose_sampled_loop", "choose_step_form",
           "enforce"]

BACKENDS = ("auto", "numpy", "numba")


class LoopNeeds(NamedTuple):
    """What a whole compiled loop would have to run besides the controller."""

    plant: object
    reference: object
    events: tuple = ()
    method: str = "rk4"
    faults: object = None
    ideal_weights: object = None


class Choice(NamedTuple):
    backend: str  # "numpy" or "numba"
    reason: str  # why the numpy path, when it was not asked for; "" otherwise


def _chain(obj) -> bool:
    fn = getattr(obj, "chain_parameters", None)
    return fn is not None and fn() is not None


def _spatial_obstacle(plant, kinematics) -> str:
    """Why a plant that is no planar chain has no compiled spatial chain either ("" if it has one)."""
    from .chain_spatial import from_robot

    ch, why = from_robot(plant)
    if ch is None:
        return f"plant {type(plant).__name__} has no compiled form" + (f" ({why})" if "Pinocchio" not in why else "")
    kin, _ = from_robot(kinematics)
    if kin is None or kin.jtype.size != ch.jtype.size or kin.fpar[1] != ch.fpar[1]:
        return "controller kinematics has no compiled form"
    return ""


def _obstacle(controller, loop: LoopNeeds | None) -> str:
    if not available():
        return "numba is not installed"
    probe = getattr(controller, "compiled_obstacle", None)
    if probe is None:
        return f"controller {type(controller).__name__} has no compiled form"
    why = probe()
    if why:
        return why
    if loop is None:
        return ""
    f = loop.faults
    if loop.method != "rk4":
        return f"solver {loop.method!r} runs on the numpy path (the compiled path is RK4)"
    if loop.ideal_weights is not None:
        return "recording V with ideal weights runs on the numpy path"
    if f is not None and (f.delay or f.has_ext_force or f.has_friction):
        return "delay, friction and external forces run on the numpy path"
    if _chain(loop.plant):
        if not _chain(controller.kinematics):
            return "controller kinematics has no compiled form"
    else:
        why = _spatial_obstacle(loop.plant, controller.kinematics)
        if why:
            return why
    ref = getattr(loop.reference, "compiled_form", None)
    if ref is None or ref() is None:
        return f"reference {type(loop.reference).__name__} has no compiled form"
    if not all(getattr(e, "compiled", False) for e in loop.events):
        return "only payload events have a compiled form"
    return ""


def choose_backend(requested: str, controller, loop: LoopNeeds | None = None) -> Choice:
    """``Choice(backend, reason)`` for ``requested`` in ``"auto"``, ``"numpy"``, ``"numba"``.

    ``"numpy"`` is always taken as asked; otherwise the compiled path is taken when everything
    the loop needs has a compiled form, and the numpy path with the first obstacle as the reason
    when not (:func:`enforce` turns that into an error for ``"numba"``).
    """
    if requested not in BACKENDS:
        raise ConfigError("solver.backend", f"expected 'auto', 'numpy' or 'numba', got {requested!r}")
    if requested == "numpy":
        return Choice("numpy", "")
    why = _obstacle(controller, loop)
    return Choice("numba", "") if not why else Choice("numpy", why)


class StepForm(NamedTuple):
    """Which compiled step a compiled controller runs (:func:`choose_step_form`)."""

    kernel: str  # "chain": a planar chain, x and J in the kernel; "spatial": a URDF arm's spatial chain; "xj": from Python
    spatial: object = None  # the ChainSpatial of the controller's kinematics for "spatial"


def choose_step_form(controller) -> StepForm:
    """The compiled step of a controller whose backend is numba: its kinematics a planar chain (``chain_parameters()``:
    the kernel computes x and J), a Pinocchio arm with a compiled spatial chain for the controller's task
    dimension (x and J from the chain inside the kernel; what :func:`choose_sampled_loop` embeds), or anything else
    (x and J from the kinematics object in Python, the law compiled)."""
    kin = controller.kinematics
    if _chain(kin):
        return StepForm("chain")
    from .chain_spatial import from_robot, task_rows

    spatial, _ = from_robot(kin)
    if spatial is not None and task_rows(spatial) == int(controller.m):
        return StepForm("spatial", spatial)
    return StepForm("xj")


def choose_sampled_loop(plant, step_parts, model, reference, ideal_weights=None) -> Choice:
    """Whether the sampled loop runs whole periods in one kernel (:mod:`adaptarm.compiled.loop_sampled`),
    for a run whose controller step is already compiled: ``Choice("numba", "")``, or ``"numpy"`` (the
    periods in Python, each one compiled controller step) with the reason in one line — what
    ``info["loop_note"]`` records. It needs a plant that steps itself in compiled code (``compiled_io``:
    MuJoCo's ``mj_step``, or the own plant's RK4 on its spatial chain), the controller's step on a compiled spatial chain (``step_parts``), an analysis
    model that is one too with the same task, a reference with a compiled form, and no ideal weights."""
    from .chain_spatial import from_robot

    if getattr(plant, "compiled_io", None) is None:
        return Choice("numpy", f"plant {type(plant).__name__} has no compiled stepping (MuJoCo's mj_step, the own"
                      " plant's spatial chain)")
    problem = getattr(plant, "compiled_problem", None)
    if callable(problem) and problem():
        return Choice("numpy", problem())
    if step_parts is None:
        return Choice("numpy", "the controller's step runs no compiled spatial chain")
    if ideal_weights is not None:
        return Choice("numpy", "recording V with ideal weights runs in Python")
    if model is None:
        return Choice("numpy", "no analysis model of the plant")
    ach, why = from_robot(model)
    if ach is None:
        return Choice("numpy", f"the analysis model has no compiled spatial chain ({why})" if why else
                      "the analysis model has no compiled spatial chain")
    if ach.fpar[1] != step_parts[2].fpar[1]:
        return Choice("numpy", "the analysis model's task differs from the controller's")
    form = getattr(reference, "compiled_form", None)
    if form is None or form() is None:
        return Choice("numpy", f"reference {type(reference).__name__} has no compiled form")
    return Choice("numba", "")


def enforce(requested: str, choice: Choice, *, field: str = "solver.backend") -> Choice:
    """Act on a :class:`Choice`: an explicit ``"numba"`` that cannot be had is an error (a missing
    extra, or the obstacle named), an ``"auto"`` that falls back says why once (FallbackWarning)."""
    if choice.backend == "numpy" and choice.reason:
        if requested == "numba":
            if choice.reason == "numba is not installed":
                raise MissingExtraError("the compiled backend", "fast")
            raise ConfigError(field, f"no compiled form: {choice.reason}")
        fallback(choice.reason)
    return choice
