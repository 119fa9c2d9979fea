r"""Closed-loop simulation: the two entry points of :func:`adaptarm.sim.loop.run`.

:func:`simulate` runs a robot model in the paper's continuous co-simulation (``mode =
"continuous"``, :class:`~adaptarm.sim.steppers.CoSimRK4`: the ODE state ``y = [q, q̇, s]``, ``s``
the controller's state, RK4 or one of scipy's solvers) or, with ``mode = "sampled"``, any
:class:`~adaptarm.sim.plant.Plant` under a zero-order hold (:class:`~adaptarm.sim.steppers.ZOH`);
:func:`simulate_sampled` is the second directly. Event times split the integration, so a payload
change takes effect exactly at its time and never inside a step.

A run whose state becomes non-finite, leaves ``|q|, |q̇| ≤ state_bound``, or whose plant or
controller fails numerically stops with a status (:class:`~adaptarm.status.Status`:
``"nonfinite"``, ``"diverged"``, ``"failed"``) and a message; what was recorded up to then is kept.
"""

from __future__ import annotations

from typing import Callable

from ..errors import ConfigError, ShapeError
from ..results import SimulationResult
from .loop import Problem, run
from .plant import ModelPlant, Plant, is_robot_model
from .steppers import SOLVERS, ZOH, CoSimRK4

__all__ = ["simulate", "simulate_sampled", "SOLVERS"]


def simulate(
    plant,
    controller,
    reference,
    *,
    q0,
    qd0=None,
    t_final: float,
    dt: float = 1e-3,
    method: str = "rk4",
    events=(),
    record_every: int = 1,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    state_bound: float = 1e4,
    ideal_weights=None,
    progress: Callable[[float, float], None] | None = None,
    config: dict | None = None,
    backend: str = "auto",
    faults=None,
    mode: str | None = None,
    control_dt: float | None = None,
    analysis_model=None,
    record_analysis: bool = True,
) -> SimulationResult:
    """Simulate the closed loop from rest (or ``qd0``) at ``q0`` for ``t_final`` seconds.

    ``events`` are :class:`~adaptarm.sim.events.Event` objects; ``record_every`` keeps
    every k-th RK4 step (the scipy solvers record on the grid ``k·dt``);
    ``ideal_weights`` (if the plant's ideal network weights are known) lets the
    full Lyapunov function (5.9) be recorded; ``progress(t, t_final)`` is called
    as the run advances; ``config`` is embedded in the result; ``faults`` is a
    :class:`~adaptarm.sim.faults.Faults` (noise, delay, saturation, friction, external force).

    ``backend``: ``"numpy"`` is the readable reference path; ``"numba"`` the compiled
    twin; ``"auto"`` (default) takes the compiled path when everything the loop needs has a
    compiled form (:func:`adaptarm.compiled.select.choose_backend`, which says why not), else
    numpy. Both give the same result to round-off (tested).

    ``mode``: ``"continuous"`` (default for a robot model) is the paper's co-simulation;
    ``"sampled"`` runs the controller every ``control_dt`` under a zero-order hold with
    forward-Euler adaptation. ``plant`` may then be any :class:`~adaptarm.sim.plant.Plant` — MuJoCo,
    a Gymnasium environment, your own — and a robot model is wrapped in
    :class:`~adaptarm.sim.plant.ModelPlant` (RK4 sub-steps of ``dt``). A plant that is not a
    robot model implies ``mode="sampled"``.

    ``record_analysis=False`` records the plant's own task-space quantities (D_x, C_x, G_x, their
    norms, V_r) at the final sample only and leaves them NaN before it: they are most of the cost
    of recording, and a sweep's metrics need only the final Ĝ_x error.
    """
    is_model = is_robot_model(plant)
    if mode not in (None, "continuous", "sampled"):
        raise ConfigError("solver.mode", f"expected 'continuous' or 'sampled', got {mode!r}")
    if not is_model and not isinstance(plant, Plant):
        raise ShapeError(f"plant: {type(plant).__name__} is neither a robot model nor a plant (reset, advance, state)")
    if mode == "sampled" or not is_model:
        if mode == "continuous":
            raise ConfigError("solver.mode", f"{type(plant).__name__} is not a robot model: it runs sampled only")
        if method != "rk4":
            raise ConfigError("solver.method", "the sampled-data mode integrates the model plant with RK4")
        sampled_plant = ModelPlant(plant, physics_dt=dt) if is_model else plant
        return simulate_sampled(
            sampled_plant, controller, reference, q0=q0, qd0=qd0, t_final=t_final, control_dt=control_dt,
            analysis_model=analysis_model if analysis_model is not None else (plant if is_model else None),
            events=events, faults=faults, state_bound=state_bound, config=config, progress=progress,
            backend=backend, record_every=record_every, record_analysis=record_analysis)
    problem = Problem(plant, controller, reference, q0=q0, qd0=qd0, t_final=t_final, events=tuple(events), faults=faults,
                      state_bound=state_bound, record_every=record_every, record_analysis=record_analysis,
                      ideal_weights=ideal_weights, config=config, progress=progress, backend=backend)
    return run(problem, CoSimRK4(dt, method, rtol, atol))


def simulate_sampled(plant, controller, reference, *, q0, qd0=None, t_final: float, control_dt: float | None = None,
                     analysis_model=None, events=(), faults=None, state_bound: float = 1e4, config=None,
                     progress=None, backend: str = "auto", record_every: int = 1, record_analysis: bool = True):
    """The sampled-data loop on any :class:`Plant`: :func:`adaptarm.sim.simulate` with ``mode =
    "sampled"`` (kept as its own name; the loop is :func:`adaptarm.sim.loop.run` with
    :class:`~adaptarm.sim.steppers.ZOH`). ``analysis_model`` supplies the recorded x, ẋ, D_x,
    C_x, G_x; ``record_analysis=False`` computes the last three at the final sample only."""
    problem = Problem(plant, controller, reference, q0=q0, qd0=qd0, t_final=t_final, events=tuple(events),
                      faults=faults, state_bound=state_bound, record_every=record_every,
                      record_analysis=record_analysis, config=config, progress=progress, backend=backend)
    return run(problem, ZOH(control_dt, analysis_model=analysis_model))
