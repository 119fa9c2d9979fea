"""Scenario configuration: a typed, validated schema (pydantic) read from TOML (tomllib).

A scenario file has the tables ``robot``, ``initial``, ``reference``, ``controller``
(with ``controller.networks.D/C/G``), ``solver``, ``metrics`` and an array of
``events``. Unknown keys, wrong types, NaN/inf, negative gains, ``dt ≤ 0`` and
non-positive horizons fail when the file is loaded; sizes and definiteness of the
gain matrices are checked when the scenario is built (they depend on the robot).
Every failure is a :class:`~adaptarm.errors.ConfigError` naming the field.
"""

from __future__ import annotations

import difflib
import functools
import math
import tomllib
import types
from pathlib import Path
from typing import Annotated, Literal, Union, get_args, get_origin

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    NonNegativeFloat,
    PositiveFloat,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)

from .._io import read_user_file
from ..errors import ConfigError
from ..limits import MAX_CONFIG_BYTES, MAX_NAME_CHARS, MAX_TOML_DEPTH
from ..rbf import LAYOUTS
from ..sim.kinds import foreign_field, plant_kind

__all__ = ["ScenarioConfig", "load_config", "parse_config", "replace_fields", "format_validation_error", "SafeName",
           "PathText", "FilePath", "resolve_paths"]


class StrictModel(BaseModel):
    """Every config table: unknown keys refused, frozen, no inf or NaN, field docstrings kept, and
    strict types — no string to number (``K = "10"``) or number to bool (``adapt = 0``) coercion
    (an integer is still a valid float)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, use_attribute_docstrings=True,
                              strict=True)


def _no_control(v: str) -> str:
    bad = next((c for c in v if (ord(c) < 32 and c not in "\t") or 0x7F <= ord(c) < 0xA0), None)
    if bad is not None:
        raise ValueError(f"contains the control character {bad!r}; use printable text")
    return v


def _no_control_multiline(v: str) -> str:
    return _no_control(v.replace("\n", " "))


#: A name shown on the terminal and in figures: 1–128 printable characters.
SafeName = Annotated[str, Field(min_length=1, max_length=MAX_NAME_CHARS), AfterValidator(_no_control)]
#: Free text (descriptions): up to 4,000 printable characters and newlines.
SafeText = Annotated[str, Field(max_length=4000), AfterValidator(_no_control_multiline)]
#: A robot, frame or joint name: printable, at most 256 characters.
Identifier = Annotated[str, Field(min_length=1, max_length=256), AfterValidator(_no_control)]


class FieldRule(Exception):
    """A cross-field rule of the schema broken, raised from a model validator: pydantic passes it
    through (it is not a ValueError) and :func:`validate` turns it into a :class:`ConfigError`
    naming the field — a model validator alone could name only its model."""

    def __init__(self, field: str, message: str):
        self.field, self.message = field, message
        super().__init__(f"{field}: {message}")


class FilePath:
    """Marks a config field that names a file: :func:`resolve_paths` takes it relative to the folder
    of the file that holds it (every such field, found from the schema: no list to keep)."""

    __slots__ = ()

    def __repr__(self) -> str:
        return "FilePath()"


#: A file path in a config: printable, at most 4,096 characters, relative to the config's folder.
PathText = Annotated[str, Field(min_length=1, max_length=4096), AfterValidator(_no_control), FilePath()]


PositiveGain = Annotated[float, Field(gt=0)]
#: ``[a, b]``: a pair as TOML writes it (an array; every config table is strict, and a strict tuple
#: would refuse TOML's arrays)
FloatPair = Annotated[list[float], Field(min_length=2, max_length=2)]
TimePair = Annotated[list[NonNegativeFloat], Field(min_length=2, max_length=2)]
IndexPair = Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=2, max_length=2)]
def _check_gain(v):
    """A gain K or Λ: a scalar > 0, a diagonal of values > 0, or a square symmetric positive definite
    matrix (its size is checked against the robot's task when the scenario is built)."""
    if isinstance(v, (int, float)):
        if not v > 0:
            raise ValueError(f"must be > 0, got {v:g}")
        return v
    if v and isinstance(v[0], list):
        k = len(v)
        if any(len(row) != k for row in v):
            raise ValueError(f"a full gain matrix must be square, got rows of {sorted({len(r) for r in v})} values"
                             f" for {k} rows")
        import numpy as np

        a = np.asarray(v, dtype=float)
        if not np.allclose(a, a.T, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(a).max()))):
            raise ValueError("a full gain matrix must be symmetric")
        low = float(np.linalg.eigvalsh(0.5 * (a + a.T))[0])
        if not low > 0:
            raise ValueError(f"a full gain matrix must be positive definite (smallest eigenvalue {low:.3g})")
        return v
    if not v:
        raise ValueError("give one value, one per task row, or a full matrix")
    bad = [x for x in v if not x > 0]
    if bad:
        raise ValueError(f"every diagonal value must be > 0, got {bad[0]:g}")
    return v


# scalar, diagonal, or full SPD matrix; the size is checked against the robot later
GainSpec = Annotated[Union[float, list[float], list[list[float]]], AfterValidator(_check_gain)]
# adaptation gains: one scalar for all rows or one positive scalar per row
RowGainSpec = Union[PositiveGain, list[PositiveGain]]


class TwoLinkRobotConfig(StrictModel):
    """The paper's lumped 2-link arm (Section VI)."""

    model: Literal["ge1997_two_link"]
    """Selects this robot: the paper's lumped 2-link arm in the vertical plane."""
    P: Annotated[list[float], Field(min_length=5, max_length=5)] = [1.66, 0.42, 0.63, 3.75, 1.25]
    """[kg·m², kg·m², kg·m², kg·m, kg·m] Lumped parameters p1…p5 of Section VI; D(q) ≻ 0 needs p2 > 0 and p1·p2 > p3²."""
    l1: PositiveFloat = 1.0
    """[m] Length of link 1."""
    l2: PositiveFloat = 1.0
    """[m] Length of link 2."""
    g: float = 9.8
    """[m/s²] Gravity in the arm's plane."""
    payload: NonNegativeFloat = 0.0
    """[kg] Point mass at the end effector at t = 0 (events change it later)."""

    @model_validator(mode="after")
    def _definite(self):
        from ..robots.two_link import check_lumped_parameters

        problem = check_lumped_parameters(self.P)
        if problem:
            raise ValueError(problem)
        return self


class PlanarRobotConfig(StrictModel):
    """A planar n-link arm from physical link parameters."""

    model: Literal["planar"]
    """Selects this robot: a planar n-link arm (vertical plane, gravity along −y)."""
    lengths: Annotated[list[PositiveFloat], Field(min_length=1)]
    """[m] Link lengths, base to tip; their number is the number of joints."""
    masses: Annotated[list[PositiveFloat], Field(min_length=1)]
    """[kg] Link masses, one per link."""
    com: list[float] | None = None
    """[m] Distance of each link's centre of mass from its joint; unset: mid-link."""
    inertias: list[NonNegativeFloat] | None = None
    """[kg·m²] Each link's inertia about its centre of mass; unset: a uniform rod, m·l²/12."""
    payload: NonNegativeFloat = 0.0
    """[kg] Point mass at the end effector at t = 0."""
    payload_inertia: NonNegativeFloat = 0.0
    """[kg·m²] Inertia of the payload about its own centre."""
    g: float = 9.81
    """[m/s²] Gravity."""
    task: Literal["position", "pose"] = "position"
    """Task coordinates: "position" (x, y of the tip) or "pose" (x, y and the angle φ)."""
    limits: list[FloatPair] | None = None
    """[rad] Joint position limits, one [lower, upper] per joint (unset: none)."""


class UrdfRobotConfig(StrictModel):
    """A URDF arm through Pinocchio: an example-robot-data ``name`` or a URDF ``path``."""

    model: Literal["urdf"]
    """Selects this robot: a URDF arm through Pinocchio (extra "urdf")."""
    name: Identifier | None = None
    """An example-robot-data arm by name (ur5, panda, kinova, …; an unknown name lists them). Give this or path."""
    path: PathText | None = None
    """A URDF file, relative to the config file's folder. Give this or name."""
    frame: Identifier | None = None
    """The end-effector frame; unset: read off the URDF tree (the end of the moving chain)."""
    task: Literal["planar", "position", "pose"] = "position"
    """Task coordinates: "position" (x, y, z), "pose" (position and rotation vector) or "planar" (x, y)."""
    lock: dict[Identifier, float] = {}
    """[rad or m] Joints held fixed, by name, at these values (the URDF is rewritten with them fixed)."""
    payload: NonNegativeFloat = 0.0
    """[kg] Point mass at the end-effector frame at t = 0."""
    payload_inertia: NonNegativeFloat = 0.0
    """[kg·m²] Rotational inertia of the payload about each axis (I·1₃ at the frame)."""
    gravity: Annotated[list[float], Field(min_length=3, max_length=3)] = [0.0, 0.0, -9.81]
    """[m/s²] Gravity vector in the base frame."""


class MjcfRobotConfig(StrictModel):
    """An arm that exists as a MuJoCo model (MJCF): kinematics and dynamics from MuJoCo itself (extra "mujoco")."""

    model: Literal["mjcf"]
    """Selects this robot: an arm of a MuJoCo model, x, J, J̇, D and the bias forces from MuJoCo (adaptarm.robots.mjcf)."""
    path: PathText | None = None
    """The MJCF file, relative to the config file's folder (includes and assets relative to it); unset with solver.plant = "gym": the environment's own model."""
    frame: Identifier | None = None
    """The task frame: a site, or a body's origin; unset: the body of the last arm joint."""
    joints: Annotated[list[Identifier], Field(min_length=1)] | None = None
    """The arm's hinge and slide joints, in order; unset: every hinge and slide joint of the model."""
    hold: dict[Identifier, float] = {}
    """[rad or m] Values of the other joints, held fixed (by an equality constraint in the plant); unset: the model's qpos0."""
    task: Literal["planar", "position", "pose"] = "position"
    """Task coordinates: "position" (x, y, z), "pose" (position and rotation vector) or "planar" (x, y)."""
    payload: NonNegativeFloat = 0.0
    """[kg] Point mass at the frame at t = 0 (merged into the frame's body; events change it)."""
    payload_inertia: NonNegativeFloat = 0.0
    """[kg·m²] Rotational inertia of the payload about each axis."""


RobotConfig = Annotated[Union[TwoLinkRobotConfig, PlanarRobotConfig, UrdfRobotConfig, MjcfRobotConfig],
                        Field(discriminator="model")]


class InitialConfig(StrictModel):
    """Initial state: joint angles ``q``, or a task position ``x`` with the elbow branch (2-link)."""

    q: list[float] | None = None
    """[rad or m] Initial joint positions, one per joint; unset: from x (2-link), else the robot's zero (its neutral configuration)."""
    x: list[float] | None = None
    """[m] Initial task position of the 2-link arm (inverse kinematics on the elbow branch); not with q."""
    elbow: Literal["positive", "negative"] = "positive"
    """Elbow branch for x: the sign of q2 ("positive": q(0) = (0, π/2) at x = (1, 1))."""
    qd: list[float] | None = None
    """[rad/s or m/s] Initial joint velocities; unset: at rest."""


class _ReferenceBase(StrictModel):
    check_reach: bool = True
    """Check before the run that the whole path is reachable and away from singularities (cond J ≤ 1e4)."""


class CircleConfig(_ReferenceBase):
    """A circle on two task axes; ``center = "start"`` puts it at x(q0) + ``offset``."""

    type: Literal["circle"]
    """Selects this reference: x_d = c + ρ(cos(ωt + φ₀), sin(ωt + φ₀)) on two task axes."""
    center: Union[Annotated[list[float], Field(min_length=2)], Literal["start"]]
    """[m] Centre c, all task coordinates (the others are held there); "start": x(q0) + offset."""
    offset: list[float] | None = None
    """[m] Added to the start pose when center = "start"."""
    radius: NonNegativeFloat
    """[m] Radius ρ."""
    omega: float
    """[rad/s] Angular rate ω (the paper: π)."""
    phase: float = 0.0
    """[rad] Phase φ₀ at t = 0."""
    axes: IndexPair = [0, 1]
    """The two task axes (0-based) the circle lies on."""


class SetpointConfig(_ReferenceBase):
    """A fixed target; ``target = "start"`` holds x(q0) + ``offset``."""

    type: Literal["setpoint"]
    """Selects this reference: a fixed target x_d (ẋ_d = ẍ_d = 0)."""
    target: Union[Annotated[list[float], Field(min_length=1)], Literal["start"]]
    """[m, rad] Target in task coordinates; "start": x(q0) + offset."""
    offset: list[float] | None = None
    """[m, rad] Added to the start pose when target = "start"."""


class PolylineConfig(_ReferenceBase):
    """Straight segments through waypoints — not twice differentiable (refused by the controllers)."""

    type: Literal["polyline"]
    """Selects this reference: straight segments through waypoints (not twice differentiable)."""
    times: Annotated[list[float], Field(min_length=2)]
    """[s] Increasing waypoint times."""
    points: Annotated[list[list[float]], Field(min_length=2)]
    """[m, rad] One waypoint (all task coordinates) per time."""


class SineTermConfig(StrictModel):
    """One term A·sin(ωt + φ) on one task axis."""

    axis: Annotated[int, Field(ge=0)]
    """The task axis (0-based) the term moves."""
    amplitude: NonNegativeFloat
    """[m or rad] Amplitude A."""
    omega: Annotated[float, Field(ge=0, le=1e4)]
    """[rad/s] Angular frequency ω."""
    phase: float = 0.0
    """[rad] Phase φ."""


class SinesConfig(_ReferenceBase):
    """A sum of sinusoids per task axis about a centre: the persistently exciting reference (adaptarm.references.sines)."""

    type: Literal["sines"]
    """Selects this reference: x_d = c + Σ A_j sin(ω_j t + φ_j) on each term's axis."""
    center: Union[Annotated[list[float], Field(min_length=1)], Literal["start"]]
    """[m, rad] Centre c, all task coordinates; "start": x(q0) + offset."""
    offset: list[float] | None = None
    """[m, rad] Added to the start pose when center = "start"."""
    terms: Annotated[list[SineTermConfig], Field(min_length=1, max_length=256)]
    """The sinusoids, each on one axis ([[reference.terms]] tables)."""


class SplineConfig(_ReferenceBase):
    """A C² path through waypoints: quintic with zero end velocity and acceleration, holds, time scaling, orientation (adaptarm.references.spline)."""

    type: Literal["spline"]
    """Selects this reference: the quintic spline through the waypoints (C², at rest at its ends and holds)."""
    points: Annotated[list[list[float]], Field(min_length=1, max_length=10_000)]
    """[m, rad] The waypoints, each in task coordinates (a pose task: position, then the rotation vector relative to the start rotation; with quaternions: positions only)."""
    times: Annotated[list[NonNegativeFloat], Field(min_length=1, max_length=10_001)] | None = None
    """[s] Arrival time at each waypoint, strictly increasing (periodic: one more, the return to the first); unset: from duration or the limits."""
    hold: list[NonNegativeFloat] | None = None
    """[s] Time to stay at each waypoint on arrival (one per waypoint, 0 = pass through)."""
    periodic: bool = False
    """Close the path back to its first waypoint and repeat it (C⁴ across the seam)."""
    origin: Literal["base", "start"] = "base"
    """"base": waypoints as given; "start": each waypoint is an offset from the start pose x(q0)."""
    quaternions: list[Annotated[list[float], Field(min_length=4, max_length=4)]] | None = None
    """Orientation of each waypoint as a unit quaternion [w, x, y, z] in the base frame (pose tasks)."""
    duration: PositiveFloat | None = None
    """[s] Total time when times are unset: segments in proportion to their length."""
    max_velocity: PositiveFloat | None = None
    """[m/s] Largest ‖ṗ_d‖ of the position rows: times are scaled to meet it (or the given times checked)."""
    max_acceleration: PositiveFloat | None = None
    """[m/s²] Largest ‖p̈_d‖ of the position rows."""
    max_angular_velocity: PositiveFloat | None = None
    """[rad/s] Largest ‖φ̇_d‖ of the orientation rows (pose tasks)."""
    max_angular_acceleration: PositiveFloat | None = None
    """[rad/s²] Largest ‖φ̈_d‖ of the orientation rows (pose tasks)."""


class FileReferenceConfig(_ReferenceBase):
    """A recorded or planned trajectory from a CSV or .npz file (adaptarm.references.file)."""

    type: Literal["file"]
    """Selects this reference: the trajectory in a file (t, then the coordinates; optional ẋ, ẍ columns)."""
    path: PathText
    """The CSV or .npz file, relative to the config file's folder."""
    space: Literal["task", "joint"] = "task"
    """"task": the columns are task coordinates; "joint": joint positions, mapped through the forward kinematics."""
    smoothing: Union[Literal["gcv"], NonNegativeFloat] = "gcv"
    """Without ẋ, ẍ columns: the smoothing spline's λ ("gcv": chosen by generalized cross-validation; 0: interpolate)."""
    origin: Literal["file", "start"] = "file"
    """"file": coordinates as recorded; "start": the path moved so that its first sample is the start pose x(q0)."""


ReferenceConfig = Annotated[Union[CircleConfig, SetpointConfig, PolylineConfig, SinesConfig, SplineConfig,
                                  FileReferenceConfig], Field(discriminator="type")]


class EventConfig(StrictModel):
    """A payload change: at time ``t`` the payload becomes ``payload`` kg."""

    type: Literal["payload"] = "payload"
    """The kind of event (payload changes are the only kind)."""
    t: NonNegativeFloat
    """[s] When the event happens."""
    payload: NonNegativeFloat
    """[kg] The end-effector payload from t on (0 removes it)."""


class NetworkConfig(StrictModel):
    """Centre layout and size of the element networks of one matrix (see :mod:`adaptarm.rbf`)."""

    layout: Literal[LAYOUTS] = "paper"
    """Centre layout: "paper" (every μ = 0, as published), "lattice", "random", "lhs" (Latin hypercube) or "kmeans"."""
    nodes: Union[Annotated[int, Field(ge=0)], list[list[Annotated[int, Field(ge=0)]]]] = 100
    """Gaussian nodes per element network: one count, or a rows × cols table (0 leaves an element out). Default 100 for D and G, 200 for C (the paper's)."""
    sigma2: PositiveFloat = 10.0
    """[input units²] Variance σ² of every Gaussian (eq. 3.2)."""
    bias: bool = False
    """Add a constant node to every element network."""
    ranges: list[FloatPair] | None = None
    """[rad, rad/s] One [low, high] per network input (q, or q and q̇ for C); needed by lattice, random and lhs."""
    points: Union[Annotated[int, Field(ge=1)], list[Annotated[int, Field(ge=1)]], None] = None
    """Lattice points per input axis (one count or one per axis); the node count is their product."""
    seed: int = 0
    """Seed of the random, lhs and kmeans layouts."""
    per_element: bool = False
    """Each element draws its own random/lhs/kmeans centres (seed + element index) instead of sharing one set."""
    samples_from: PathText | None = None
    """A recorded result (.npz) whose q (and q̇) samples the kmeans layout clusters; relative to the config file."""


class NetworksConfig(StrictModel):
    """The three matrices' networks: D̂_x(q), Ĉ_x(q, q̇) and Ĝ_x(q) (eq. 5.5)."""

    D: NetworkConfig = NetworkConfig(nodes=100)
    """Networks of D̂_x, input q."""
    C: NetworkConfig = NetworkConfig(nodes=200)
    """Networks of Ĉ_x, input z = [q; q̇]."""
    G: NetworkConfig = NetworkConfig(nodes=100)
    """Networks of Ĝ_x, input q."""
    initial: PathText | None = None
    """A warm start: a recorded result (.npz) of the same layout, robot and task whose final weights start this run; relative to the config file (unset: zero weights)."""


class NullSpaceConfig(StrictModel):
    """The posture task of a redundant arm (more joints than task rows): τ = Jᵀ F_x + Nᵀτ₀ (adaptarm.controllers.null_space)."""

    projector: Literal["kinematic", "dynamic", "none"] = "kinematic"
    """Nᵀ = I − Jᵀ J̄ᵀ with J̄ the pseudo-inverse J⁺ ("kinematic", needs J only) or the inverse dynamically consistent with an inertia estimate ("dynamic"); "none" leaves the self-motion undriven and undamped."""
    inertia: Union[Literal["model"], Annotated[list[PositiveFloat], Field(min_length=1)], list[list[float]]] = "model"
    """[kg·m²] The inertia estimate of the "dynamic" projector: "model" (the robot model's D(q) without payload), n diagonal values or an n×n SPD matrix."""
    posture: list[float] | None = None
    """[rad or m] Rest posture q₀ of τ₀ = −K₀(q − q₀) − B₀q̇, one value per joint, inside the joint limits; unset: the initial q."""
    stiffness: Union[NonNegativeFloat, list[NonNegativeFloat], None] = None
    """[N·m/rad] Posture stiffness K₀ (one value or one per joint); unset: scaled to the arm, K₀ = 25·D_ii(q₀) (with the damping's default, a critically damped 5 rad/s posture loop per joint; both scaled down where coupled light joints would make the loop use more than a quarter of the step's margin)."""
    damping: Union[NonNegativeFloat, list[NonNegativeFloat], None] = None
    """[N·m·s/rad] Posture damping B₀ (one value or one per joint), what keeps the self-motion bounded; unset: B₀ = 10·D_ii(q₀)."""


class CompositeConfig(StrictModel):
    """Composite learning's prediction-error term (adaptarm.controllers.ge1997): ŵ̇_k = Γ_k(φ_k r_k + κ φ_f,k ε_k)."""

    gain: PositiveFloat = 1.0
    """[s/kg] κ, the weight of the prediction error ε = H[F_x] − ŵᵀφ_f against the tracking term."""
    filter_bandwidth: PositiveFloat = 10.0
    """[1/s] λ_f of the filter H(s) = λ_f/(s + λ_f) of F_x and the regressors."""
    memory: bool = False
    """The memory form: ε_k = N_k − Θ_k ŵ_k from the accumulated Θ_k = ∫ e^{−λ_m(t−s)} φ_f φ_fᵀ ds (and N_k), so past excitation keeps acting (interval excitation; Pan & Yu 2018). Keeps a p×p matrix per task row (p its weights, at most 1000)."""
    forgetting: NonNegativeFloat = 0.1
    """[1/s] λ_m, the memory's forgetting rate (0: remember everything)."""


PerAxis = Union[PositiveFloat, Annotated[list[PositiveFloat], Field(min_length=1)]]


class _ConstraintBase(StrictModel):
    axes: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=1)] | None = None
    """Task axes (0-based rows of the task) the bound applies to; unset: every axis."""
    enforce: bool = True
    """false: the paper's law, with the bound only recorded and its violations counted (the unconstrained comparison)."""


class FunnelConfig(_ConstraintBase):
    """Prescribed-performance funnel |e_i(t)| < ρ_i(t) = (ρ₀ − ρ∞)e^{−ℓt} + ρ∞ (Bechlioulis & Rovithakis 2008; adaptarm.controllers.constraints)."""

    kind: Literal["funnel"]
    """Selects the funnel."""
    rho_0: PerAxis
    """[m (rad)] ρ₀, the funnel's width at the start (one value or one per constrained axis); the start's error must be inside."""
    rho_inf: PerAxis
    """[m (rad)] ρ∞ < ρ₀, the width it narrows to."""
    rate: PerAxis = 1.0
    """[1/s] ℓ, the rate it narrows at."""
    rearm: bool = False
    """Re-open the funnel to ρ₀ at each [[events]] time (a payload change), then narrow again."""

    @model_validator(mode="after")
    def _narrows(self):
        a = self.rho_0 if isinstance(self.rho_0, list) else None
        b = self.rho_inf if isinstance(self.rho_inf, list) else None
        k = len(a) if a is not None else (len(b) if b is not None else 1)
        if a is not None and b is not None and len(a) != len(b):
            raise FieldRule("controller.constraints.rho_inf", f"has {len(b)} values, rho_0 has {len(a)}")
        r0 = a if a is not None else [self.rho_0] * k
        ri = b if b is not None else [self.rho_inf] * k
        for i, (x0, xi) in enumerate(zip(r0, ri)):
            if not xi < x0:
                where = f" (value {i})" if k > 1 else ""
                raise FieldRule("controller.constraints.rho_inf", f"ρ∞ = {xi:g} must be below ρ₀ = {x0:g}{where}: the"
                                " funnel narrows (a constant bound is kind = \"barrier\")")
        return self


class BarrierConfig(_ConstraintBase):
    """Log barrier Lyapunov bound |e_i| < k_b,i (Tee, Ge & Tay 2009; adaptarm.controllers.constraints)."""

    kind: Literal["barrier"]
    """Selects the barrier."""
    k_b: PerAxis
    """[m (rad)] The bound k_b (one value or one per constrained axis); the start's error must be inside."""
    gain: PositiveFloat = 1.0
    """[J] c of V_b = Σ (c/2) ln(k_b²/(k_b² − e²)); F_x gains c·e/(k_b² − e²)."""


def _constraint_tag(v):
    return v.get("kind") if isinstance(v, dict) else getattr(v, "kind", None)


AnyConstraint = Annotated[
    Union[Annotated[FunnelConfig, Tag("funnel")], Annotated[BarrierConfig, Tag("barrier")]],
    Discriminator(_constraint_tag),
]


class JointLimitsConfig(StrictModel):
    """The robot file's joint-position limits, kept with a margin (adaptarm.controllers.null_space)."""

    margin: NonNegativeFloat = 0.05
    """[rad or m] The kept range is each limited joint's [lower + margin, upper − margin]: the start must be inside it (refused otherwise), and a square arm's path is checked against it before the run."""
    gain: NonNegativeFloat = 0.0
    """[N·m] k_l of a redundant arm's null-space barrier τ₀ −= k_l∇φ(q), φ the log barrier on the kept range (0: only checked and recorded; a square arm has no self-motion, so only 0)."""


class _ControllerBase(StrictModel):
    kinematics_lengths: Annotated[list[PositiveFloat], Field(min_length=1)] | None = None
    """[m] Link lengths of the controller's kinematics (planar arms): unset uses the arm's own (set: a wrong-model fault)."""
    null_space: NullSpaceConfig = NullSpaceConfig()
    """A redundant arm's posture task in the null space of J (ignored when the task has as many rows as the arm has joints)."""
    constraints: AnyConstraint | None = None
    """A bound on the task error the controller keeps by design: kind = "funnel" or "barrier" (the paper's controller only; unset: none)."""
    joint_limits: JointLimitsConfig | None = None
    """Keep the joints inside the robot file's limits less a margin: the start and a square arm's path checked, a redundant arm's null space pushed away from them (unset: the start only warned about)."""


class ControllerConfig(_ControllerBase):
    """The paper's controller (eq. 5.4, 5.6–5.8), with optional robust adaptation."""

    type: Literal["ge1997"] = "ge1997"
    """Selects the paper's controller (the default)."""
    adapt: bool = True
    """Run the adaptation laws (5.6)–(5.8); false keeps the initial weights (the paper's Case 1)."""
    K: GainSpec = 10.0
    """[N·s/m per task row] Feedback gain K of eq. (5.4): a scalar, a diagonal list, or a full SPD matrix."""
    Lambda: GainSpec = 5.0
    """[1/s] Error gain Λ of ẋ_r = ẋ_d + Λe (eq. 5.2): scalar, diagonal list or full SPD matrix."""
    ks: NonNegativeFloat = 0.0
    """[N] Robust gain k_s of the switching term k_s·s(r) in eq. (5.4)."""
    switching: Literal["sign", "sat", "tanh"] = "sign"
    """The switching function s(r): "sign" (the paper), "sat" or "tanh" with boundary_layer."""
    boundary_layer: NonNegativeFloat = 0.0
    """[m/s] Width of the sat/tanh boundary layer (> 0 with those)."""
    Gamma: RowGainSpec = 0.02
    """Adaptation gain Γ_k of θ̂_k, eq. (5.6): one value, or one per task row."""
    Q: RowGainSpec = 0.1
    """Adaptation gain Q_k of α̂_k, eq. (5.7): one value, or one per task row."""
    N: RowGainSpec = 5.0
    """Adaptation gain N_k of β̂_k, eq. (5.8): one value, or one per task row."""
    networks: NetworksConfig = NetworksConfig()
    """Layouts of the D, C and G networks."""
    sigma_mod: NonNegativeFloat = 0.0
    """[1/s] σ-modification leak: ŵ̇ −= σ·Γŵ (0: off)."""
    e_mod: NonNegativeFloat = 0.0
    """[s/m] e-modification leak: ŵ̇ −= κ‖r‖·Γŵ (0: off)."""
    projection_radius: PositiveFloat | None = None
    """Projection: on the sphere ‖ŵ‖ = R the update's outward part is removed (unset: off)."""
    dead_zone: NonNegativeFloat = 0.0
    """[m/s] No adaptation while ‖r‖ is below this (0: off)."""
    saturation: Literal["none", "conditional", "augmented"] = "none"
    """Saturation-aware adaptation: "conditional" stops a row's laws while it drives a saturated joint further past its limit; "augmented" is the error augmentation of Karason & Annaswamy (1994); "none": the paper's laws."""
    tau_limits: Union[PositiveFloat, list[PositiveFloat], None] = None
    """[N·m] The actuators' torque limits the saturation-aware laws assume (one or one per joint); unset: faults.tau_max, else the MuJoCo model's actuator limits."""
    augmentation_bandwidth: PositiveFloat = 10.0
    """[1/s] Bandwidth λ_a of the augmentation filter ε̇ = λ_a(K⁻¹ΔF − ε)."""
    learning: Literal["gradient", "composite"] = "gradient"
    """Adaptation: "gradient", the paper's laws (5.6)–(5.8), or "composite", which adds the filtered prediction error of the learned model (Slotine & Li 1989; Pan & Yu 2018) so the networks learn D_x, C_x, G_x."""
    composite: CompositeConfig = CompositeConfig()
    """Gains of composite learning (used with learning = "composite")."""


class PDConfig(_ControllerBase):
    """Task-space PD, F_x = K r (the paper's Case 1)."""

    type: Literal["pd"]
    """Selects task-space PD."""
    K: GainSpec = 10.0
    """[N·s/m per task row] Gain K of F_x = K r, r = ė + Λe: scalar, diagonal list or SPD matrix."""
    Lambda: GainSpec = 5.0
    """[1/s] Error gain Λ."""


class ComputedTorqueConfig(_ControllerBase):
    """Computed torque with the arm's model (payload ``model_payload``), using J⁻¹."""

    type: Literal["computed_torque"]
    """Selects computed torque with the arm's own model."""
    Kp: GainSpec = 100.0
    """[1/s²] Position gain of ë + K_d ė + K_p e = 0."""
    Kd: GainSpec = 20.0
    """[1/s] Velocity gain."""
    model_payload: NonNegativeFloat = 0.0
    """[kg] The payload the controller's model assumes (a payload event it does not know is a model error)."""


class SlotineLiConfig(_ControllerBase):
    """Slotine–Li adaptive control with the 2-link regressor."""

    type: Literal["slotine_li"]
    """Selects Slotine–Li adaptive control in task space (the 2-link arm only; uses J⁻¹)."""
    K: GainSpec = 10.0
    """[N·s/m per task row] Feedback gain K of Jᵀ K r."""
    Lambda: GainSpec = 5.0
    """[1/s] Error gain Λ of the sliding variable."""
    Gamma: Union[PositiveGain, Annotated[list[PositiveGain], Field(min_length=5, max_length=5)]] = 1.0
    """Adaptation gain of the five lumped parameters: one value or five."""
    initial_params: Annotated[list[float], Field(min_length=5, max_length=5)] | None = None
    """[as P] Initial estimate of the five lumped parameters; unset: zeros (like the paper's P̂ = 0)."""


class LewisNNConfig(_ControllerBase):
    """One RBF network for the whole dynamics, e-modification (Lewis et al. 1995)."""

    type: Literal["lewis_nn"]
    """Selects one RBF network for the whole task-space dynamics (Lewis et al. 1995)."""
    K: GainSpec = 10.0
    """[N·s/m per task row] Feedback gain K of F_x = Ŵᵀφ(z) + K r."""
    Lambda: GainSpec = 5.0
    """[1/s] Error gain Λ of ẋ_r = ẋ_d + Λe."""
    nodes: Annotated[int, Field(ge=1)] = 100
    """Gaussian nodes of the network (input z = [q; q̇; ẋ_r; ẍ_r])."""
    sigma2: PositiveFloat = 20.0
    """[input units²] Gaussian variance."""
    F: PositiveFloat = 50.0
    """Adaptation gain F of Ŵ̇ = Fφ(z)rᵀ − κF‖r‖Ŵ."""
    kappa: NonNegativeFloat = 0.01
    """[s/m] e-modification gain κ."""
    seed: int = 0
    """Seed of the Latin-hypercube centres."""
    ranges: list[FloatPair] | None = None
    """One [low, high] per input of z; unset: [−π, π] for q, [−3, 3] for q̇ and ẋ_r, [−10, 10] for ẍ_r."""


def _controller_tag(v):
    return (v.get("type", "ge1997") if isinstance(v, dict) else getattr(v, "type", "ge1997"))


AnyController = Annotated[
    Union[
        Annotated[ControllerConfig, Tag("ge1997")],
        Annotated[PDConfig, Tag("pd")],
        Annotated[ComputedTorqueConfig, Tag("computed_torque")],
        Annotated[SlotineLiConfig, Tag("slotine_li")],
        Annotated[LewisNNConfig, Tag("lewis_nn")],
    ],
    Discriminator(_controller_tag),
]


class FaultsConfig(StrictModel):
    """Faults and disturbances (see :mod:`adaptarm.sim.faults`)."""

    noise_q: NonNegativeFloat = 0.0
    """[rad] Standard deviation of Gaussian noise on the measured q."""
    noise_qd: NonNegativeFloat = 0.0
    """[rad/s] Standard deviation of Gaussian noise on the measured q̇."""
    noise_dt: PositiveFloat = 1e-3
    """[s] The noise is sampled and held at this period."""
    seed: int = 0
    """Seed of the noise."""
    delay: NonNegativeFloat = 0.0
    """[s] Measurement delay: the controller sees q(t − d), q̇(t − d)."""
    tau_max: Union[PositiveFloat, list[PositiveFloat], None] = None
    """[N·m] Torque limit (one value or one per joint): applied torques are clipped (unset: none)."""
    ext_force_step: list[float] | None = None
    """[N] A constant force at the end effector (task coordinates) from ext_force_step_time on."""
    ext_force_step_time: NonNegativeFloat = 0.0
    """[s] When the step force starts."""
    ext_force_amplitude: list[float] | None = None
    """[N] Amplitude of a sinusoidal end-effector force, amplitude·sin(ωt)."""
    ext_force_omega: float = 0.0
    """[rad/s] Its angular frequency ω."""
    viscous: Union[NonNegativeFloat, list[NonNegativeFloat]] = 0.0
    """[N·m·s/rad] Viscous joint friction F_v (one value or one per joint)."""
    coulomb: Union[NonNegativeFloat, list[NonNegativeFloat]] = 0.0
    """[N·m] Coulomb joint friction F_c, smoothed as F_c·tanh(q̇/ε)."""
    coulomb_eps: PositiveFloat = 0.01
    """[rad/s] The smoothing velocity ε of the Coulomb friction."""


JointValues = Union[NonNegativeFloat, list[NonNegativeFloat], None]


#: gymnasium.make keywords that open a window or render: refused (a run is headless)
_WINDOW_KWARGS = ("render_mode", "width", "height", "camera_id", "camera_name", "default_camera_config",
                  "visual_options", "render_fps", "max_geom")


class SolverConfig(StrictModel):
    """How the closed loop is simulated: plant, mode, code path, steps and horizon."""

    plant: Literal["internal", "mujoco", "gym", "pybullet", "drake"] = "internal"
    """The plant: "internal" (the robot model itself), "mujoco" (MuJoCo physics; extra "mujoco"), "gym" (a Gymnasium MuJoCo environment, solver.env, at its own control rate; extra "gym"), "pybullet" (PyBullet physics from the robot's URDF, headless; extra "pybullet") or "drake" (Drake's MultibodyPlant from the robot's URDF; extra "drake")."""
    env: Identifier | None = None
    """solver.plant = "gym": the environment id (e.g. "Pusher-v5"); its episode is made long enough for t_final."""
    env_kwargs: dict[Identifier, Union[bool, int, float, str]] = {}
    """solver.plant = "gym": keyword arguments of gymnasium.make (e.g. frame_skip = 1 for a faster control rate): numbers and true/false only — a run is headless (no render_mode, camera or window keys) and the model comes from the environment or robot.path, never from xml_file; frame_skip is 1…1000."""

    @field_validator("env_kwargs", mode="before")
    @classmethod
    def _headless(cls, v):
        for key, value in (v.items() if isinstance(v, dict) else ()):
            if key in _WINDOW_KWARGS:
                raise ValueError(f"{key}: a run is headless (rendering is adaptarm animate's); leave it out")
            if key == "xml_file":
                raise ValueError("xml_file: give the model as robot.path (model = \"mjcf\"), read and checked like"
                                 " every MJCF file, relative to the config file")
            if isinstance(value, str):
                raise ValueError(f"{key}: a headless run takes numbers and true/false here, got the text {value[:40]!r}")
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"{key}: must be finite, got {value}")
            if key == "frame_skip" and (isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1000):
                raise ValueError(f"frame_skip: must be a whole number from 1 to 1000, got {value!r}")
        return v
    mode: Literal["continuous", "sampled"] | None = None
    """"continuous": the paper's co-simulation (weights in the ODE state, one integrator); "sampled": the controller every control_dt under a zero-order hold, forward-Euler adaptation. Unset: continuous for the internal plant, sampled for MuJoCo (its only mode)."""
    backend: Literal["auto", "numpy", "numba"] = "auto"
    """The controller's code path: "auto" compiled where it can (else numpy, and says why), "numpy", or "numba" (an error where there is no compiled form)."""
    control_dt: PositiveFloat = 1e-3
    """[s] Control period of the sampled mode."""
    physics_dt: PositiveFloat | None = None
    """[s] Plant sub-step of the sampled mode; unset: min(dt, control_dt) for the internal plant, 1 ms for a MuJoCo model generated from the URDF, for PyBullet or for Drake (its discrete time step; the continuous plant's largest integration step), the model's own timestep for a user MJCF."""
    substeps: Annotated[int, Field(ge=1, le=100)] | None = None
    """solver.plant = "pybullet": PyBullet sub-steps inside each physics_dt (its numSubSteps); unset: 1."""
    drake_time: Literal["discrete", "continuous"] | None = None
    """solver.plant = "drake": "discrete" (MultibodyPlant with time step physics_dt, Drake's discrete solver: semi-implicit Euler without contact) or "continuous" (time step 0, the Simulator's error-controlled RK3 at accuracy rtol); unset: discrete."""
    mjcf: PathText | None = None
    """A MuJoCo model (MJCF) to use as the plant instead of one generated from the robot's URDF; relative to the config file."""
    joints: list[Identifier] | None = None
    """The arm's joints in the MuJoCo model, in the robot's joint order; unset: the robot's joint names."""
    frame: Identifier | None = None
    """The site or body of the MuJoCo model at the robot's task frame, for the consistency check; unset: robot.frame's name, else a body named payload, tip, fingertip, ee or end_effector."""
    consistency_check: Literal["on", "off"] = "on"
    """Before a MuJoCo or Gymnasium run, compare the robot model's x(q) and J(q) with the plant's at several configurations near the start, and refuse a mismatch above consistency_tolerance ("off": skip)."""
    consistency_tolerance: PositiveFloat = 1e-4
    """[m, m/rad] The largest gap allowed between the model's and the plant's frame displacement and Jacobian (position rows)."""
    armature: JointValues = None
    """[kg·m²] Joint armature set on the MuJoCo model (one value or one per joint); unset: the model's."""
    damping: JointValues = None
    """[N·m·s/rad] Joint damping set on the MuJoCo model (one value or one per joint); unset: the model's."""
    method: Literal["rk4", "RK45", "DOP853", "LSODA", "Radau", "BDF"] = "rk4"
    """Integrator of the continuous mode: fixed-step "rk4" (the paper's setting, compiled path) or a SciPy solve_ivp method."""
    dt: PositiveFloat = 1e-3
    """[s] RK4 step (and the recording step of the SciPy methods)."""
    t_final: PositiveFloat = 10.0
    """[s] Horizon."""
    record_every: Annotated[int, Field(ge=1)] = 1
    """Record every n-th step (the first and last samples are always kept)."""
    record_analysis: bool = True
    """Record the plant's own D_x, C_x, G_x (their norms, V_r) at every recorded sample, as Figs. 8–10 need; false computes them at the final sample only (the Ĝ_x metric still has them) and leaves them NaN before it, where speed matters."""
    rtol: PositiveFloat = 1e-8
    """Relative tolerance of the SciPy methods."""
    atol: PositiveFloat = 1e-10
    """Absolute tolerance of the SciPy methods."""
    stability_check: Literal["refuse", "warn", "off"] = "refuse"
    """Sampled mode: the discrete-time margins of K, Λ, the adaptation and leak gains at control_dt, from the plant's inertia along the reference (adaptarm.stability); continuous mode with rk4: the step-size margins of K and Λ at dt. "refuse" a run whose margin is gone, "warn" and run, or "off"."""
    state_bound: PositiveFloat = 1e4
    """[rad, rad/s] A run whose |q| or |q̇| passes this stops as "diverged" (what it computed is kept)."""


class ToleranceConfig(StrictModel):
    """What counts as tracking: the rms error after metrics.settle_time, per task part."""

    position: PositiveFloat = 0.01
    """[m] Largest rms task-position error that counts as tracking."""
    orientation: PositiveFloat = 0.05
    """[rad] Largest rms orientation error (pose tasks) that counts as tracking."""


class MetricsConfig(StrictModel):
    """What metrics.json reports beside the whole-run error."""

    windows: list[TimePair] = [[0.0, 4.0], [4.0, 10.0]]
    """[s] Time windows [start, end] of the rms-error metrics (rms_error_A_B); the paper's: before and after the payload."""
    tolerance: ToleranceConfig = ToleranceConfig()
    """The tracking verdict's tolerances (metrics.json "tracking", the summary line, --strict)."""
    settle_time: NonNegativeFloat = 1.0
    """[s] The verdict judges the rms error from this time on (the transient before it does not count)."""


class TuneConfig(StrictModel):
    """Settings of ``adaptarm tune`` (ignored by every other command)."""

    parameters: list[str] | None = None
    """The parameters to tune (K_position, K_orientation, Lambda_…, Gamma_…, Q_…, N_…, sigma_mod, e_mod); unset: K, Λ, Γ, Q, N of every row group of the task."""
    ranges: dict[str, FloatPair] = {}
    """Log-scale ranges [low, high] (both > 0) that replace the defaults, by parameter name."""
    window: TimePair | None = None
    """[s] The objective's window [start, end]; unset: from the last event (or the middle of the run) to the end."""
    saturation_weight: NonNegativeFloat = 0.01
    """[m] Objective penalty per unit fraction of control samples with a saturated actuator."""
    torque_weight: NonNegativeFloat = 0.0
    """[m/(N·m)] Objective penalty per N·m of peak joint torque."""
    orientation_weight: NonNegativeFloat = 0.1
    """[m/rad] Weight of a pose task's rms orientation error in the objective."""
    run_weight: NonNegativeFloat = 1.0
    """Weight of the rms error over the whole run after settle_time (the transient counts; 0: the window alone)."""
    window_weight: NonNegativeFloat = 1.0
    """Weight of the rms error over the objective window."""
    settle_time: NonNegativeFloat = 1.0
    """[s] The run part of the objective starts here (or at the window's start, if that is earlier)."""
    seed: int = 0
    """Seed of the TPE sampler."""


class ScenarioConfig(StrictModel):
    """A whole scenario: plant, initial state, reference, events, controller, solver, metrics."""

    name: SafeName
    """The scenario's name (1–128 printable characters): shown on the console and in figures."""
    description: SafeText = ""
    """Free text, up to 4,000 characters."""
    robot: RobotConfig
    """The arm: model = "ge1997_two_link", "planar" or "urdf"."""
    initial: InitialConfig = InitialConfig()
    """The initial state."""
    reference: ReferenceConfig
    """The desired task trajectory x_d(t): type = "circle", "setpoint" or "polyline"."""
    events: list[EventConfig] = []
    """Payload changes during the run ([[events]] tables)."""
    controller: AnyController = ControllerConfig()
    """The controller: type = "ge1997" (default), "pd", "computed_torque", "slotine_li" or "lewis_nn"."""
    faults: FaultsConfig = FaultsConfig()
    """Faults and disturbances the controller does not know about."""
    solver: SolverConfig = SolverConfig()
    """How the closed loop is simulated."""
    metrics: MetricsConfig = MetricsConfig()
    """Metric windows."""
    tune: TuneConfig | None = None
    """Search settings of adaptarm tune (unset: its defaults)."""

    @model_validator(mode="after")
    def _cross_field_rules(self):
        """Every rule between fields that needs no robot: checked when a config is made, so a sweep
        or tune refuses a bad point before it runs any (rules that need the robot's joint count
        are checked when the scenario is built)."""
        sv, f, c = self.solver, self.faults, self.controller
        if sv.dt > sv.t_final:
            raise FieldRule("solver.dt", f"step {sv.dt} is longer than the horizon {sv.t_final}")
        for i, (lo, hi) in enumerate(self.metrics.windows):
            if hi <= lo:
                raise FieldRule(f"metrics.windows.{i}", f"window end {hi} must be after its start {lo}")
        if c.type == "ge1997" and c.switching != "sign" and c.boundary_layer <= 0:
            raise FieldRule("controller.boundary_layer", f"must be > 0 with switching = {c.switching!r}")
        if c.constraints is not None and c.type != "ge1997":
            raise FieldRule("controller.constraints", f"the {c.type} controller does not keep constraints (the paper's"
                            " controller, type = \"ge1997\", does)")
        if f.delay and f.delay < sv.dt:
            raise FieldRule("faults.delay", f"must be 0 or at least solver.dt = {sv.dt}")
        kind = plant_kind(sv.plant)
        if kind.sampled_only and sv.mode == "continuous":
            raise FieldRule("solver.mode", f"the {sv.plant} plant runs in sampled-data mode only (the controller every"
                            " control_dt)")
        if sv.plant == "gym" and sv.env is None:
            raise FieldRule("solver.env", "solver.plant = \"gym\" needs the environment id (e.g. \"Pusher-v5\")")
        if sv.plant != "gym" and (sv.env is not None or sv.env_kwargs):
            raise FieldRule("solver.env", "applies to the Gymnasium plant only (solver.plant = \"gym\")")
        if self.robot.model == "mjcf" and self.robot.path is None and sv.plant != "gym":
            raise FieldRule("robot.path", "an MJCF robot needs its file (unset only with solver.plant = \"gym\":"
                            " the environment's model)")
        foreign = foreign_field(sv)  # a field another plant kind declares as its own
        if foreign is not None:
            raise FieldRule(*foreign)
        return self


def _union_tags(root: type[BaseModel]) -> set[str]:
    """The union-branch tags pydantic puts in an error's location, from the schema: the ``Tag`` of
    each tagged branch, the discriminator value of each branch of a discriminated union, and the
    names of the primitive branches (float, int, str, bool)."""
    tags = {"float", "int", "str", "bool"}
    seen, stack = set(), [root]
    while stack:
        ann = stack.pop()
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            if ann in seen:
                continue
            seen.add(ann)
            for info in ann.model_fields.values():
                disc = getattr(info, "discriminator", None)
                if isinstance(disc, str):
                    for branch in get_args(info.annotation):
                        lit = branch.model_fields[disc].annotation if isinstance(branch, type) else None
                        tags.update(str(v) for v in get_args(lit))
                stack.append(_field_annotation(info))
            continue
        origin = get_origin(ann)
        if origin is Annotated:
            base, *meta = get_args(ann)
            tags.update(m.tag for m in meta if isinstance(m, Tag))
            for m in meta:
                disc = getattr(m, "discriminator", None)
                if isinstance(disc, str):
                    for branch in get_args(base):
                        if isinstance(branch, type) and issubclass(branch, BaseModel):
                            tags.update(str(v) for v in get_args(branch.model_fields[disc].annotation))
            stack.append(base)
        elif origin is not None:
            stack.extend(get_args(ann))
    return tags


@functools.cache
def _scenario_tags() -> frozenset:
    return frozenset(_union_tags(ScenarioConfig))


def _field_path(loc) -> str:
    """Dotted field path of a pydantic error location, without pydantic's union-branch tags."""
    parts = []
    for p in loc:
        p = str(p)
        if "[" in p or "constrained" in p or p in _scenario_tags():  # pydantic's union-branch tags
            continue
        parts.append(p)
    return ".".join(parts)


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def format_validation_error(exc: ValidationError) -> ConfigError:
    """The first pydantic error as a one-line :class:`ConfigError` naming the field."""
    errors = exc.errors()
    # an unknown key first: it is usually the cause of the others (a misspelt key leaves its real
    # name "required"), so it is the one to name, with the closest missing or valid sibling suggested
    unknown = [e for e in errors if e["type"] == "extra_forbidden"]
    first = unknown[0] if unknown else errors[0]
    field = _field_path(first["loc"])
    msg = first["msg"].removeprefix("Value error, ")  # a validator's own words, without pydantic's label
    if first["type"] == "union_tag_not_found":  # a tagged table given as something else, or without its tag
        msg = f"expected a table with its kind (e.g. {{kind = \"funnel\", ...}}), got {_short(first.get('input'))}"
    if first["type"] == "extra_forbidden":
        key = str(first["loc"][-1])
        parent = _field_path(first["loc"][:-1])
        missing = [str(e["loc"][-1]) for e in errors if e["type"] == "missing" and _field_path(e["loc"][:-1]) == parent]
        close = difflib.get_close_matches(key, missing, n=1, cutoff=0.6)
        msg = f"unknown key {key!r}" + (f" (did you mean {close[0]!r}?)" if close else "")
        if not field:
            field = "(top level)"
    others = {_field_path(e["loc"]) for e in errors} - {field}
    extra = f" (and problems in {len(others)} more field{'s' if len(others) > 1 else ''})" if others else ""
    return ConfigError(field, f"{msg}{extra}")


def validate(model, data):
    """``model.model_validate(data)``, with a failure as a one-line :class:`ConfigError`."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc) from None
    except FieldRule as rule:
        raise ConfigError(rule.field, rule.message) from None


def parse_config(data: dict) -> ScenarioConfig:
    """Validate a config mapping (as read from TOML)."""
    return validate(ScenarioConfig, data)


def _depth(obj) -> int:
    """Nesting depth of tables and arrays, iteratively (no recursion on hostile input)."""
    deepest = 0
    stack = [(obj, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if d > MAX_TOML_DEPTH:
            break
        children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else ()
        stack.extend((c, d + 1) for c in children if isinstance(c, (dict, list)))
    return deepest


def read_toml(path, what: str = "config") -> dict:
    """Read a TOML file; a missing, unreadable, oversized, non-regular or malformed file is a
    one-line :class:`ConfigError` (limits in :mod:`adaptarm.limits`)."""
    path = Path(path)
    raw = read_user_file(path, what, MAX_CONFIG_BYTES)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError("", f"{path}: not valid TOML (not UTF-8 text)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("", f"{path}: not valid TOML ({str(exc).splitlines()[0]})") from None
    except RecursionError:
        raise ConfigError("", f"{path}: nested too deeply (more than {MAX_TOML_DEPTH} levels)") from None
    if _depth(data) > MAX_TOML_DEPTH:
        raise ConfigError("", f"{path}: nested too deeply (more than {MAX_TOML_DEPTH} levels)")
    return data


def _marks_file(annotation) -> bool:
    """Whether an annotation (through Optional and unions) carries the :class:`FilePath` marker."""
    if get_origin(annotation) is Annotated:
        base, *meta = get_args(annotation)
        return any(isinstance(m, FilePath) for m in meta) or _marks_file(base)
    if get_origin(annotation) in (Union, types.UnionType):
        return any(_marks_file(a) for a in get_args(annotation))
    return False


def _field_annotation(info) -> object:
    return Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation


def _resolve(annotation, value, folder: Path):
    """``value`` (a config mapping's part typed ``annotation``) with its file paths made absolute."""
    if isinstance(value, str):
        if value and _marks_file(annotation):
            p = Path(value).expanduser()
            return value if p.is_absolute() else str(folder / p)
        return value
    origin, args = get_origin(annotation), get_args(annotation)
    if origin is Annotated or origin in (Union, types.UnionType):
        for a in (args[:1] if origin is Annotated else args):
            value = _resolve(a, value, folder)
        return value
    if isinstance(value, list) and origin is list and args:
        return [_resolve(args[0], v, folder) for v in value]
    if isinstance(value, dict):
        if origin is dict and len(args) == 2:
            return {k: _resolve(args[1], v, folder) for k, v in value.items()}
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            for name, info in annotation.model_fields.items():
                if name in value:
                    value[name] = _resolve(_field_annotation(info), value[name], folder)
    return value


def resolve_paths(data: dict, folder: Path, model: type[BaseModel] | None = None) -> dict:
    """Every file-path field of a config mapping (those typed :data:`PathText`: ``robot.path``,
    ``solver.mjcf``, networks' ``samples_from``, a sweep's or comparison's ``base``) taken relative
    to ``folder``, the config file's folder, as a user reading the file expects. ``model`` is the
    file's schema (default :class:`ScenarioConfig`); ``data`` is changed in place and returned."""
    if not isinstance(data, dict):
        return data
    return _resolve(model or ScenarioConfig, data, Path(folder))


def load_config(path) -> ScenarioConfig:
    """Read and validate a scenario TOML file; relative file paths in it are relative to its folder.

    A comparison or sweep file given by mistake is named as such, with the command that takes it.
    """
    path = Path(path)
    data = read_toml(path, "config")
    if "robot" not in data and "base" in data:
        kind = "comparison" if "controllers" in data else "sweep" if "parameters" in data else "comparison or sweep"
        cmd = {"comparison": "adaptarm compare", "sweep": "adaptarm sweep"}.get(kind, "adaptarm compare / adaptarm sweep")
        raise ConfigError("", f"{path} is a {kind} file, not a scenario: run it with {cmd}")
    return parse_config(resolve_paths(data, path.parent.resolve()))


def _split(field: str):
    return [int(p) if p.isdigit() else p for p in field.split(".")]


def check_field_path(base: dict, field: str, where: str) -> None:
    """Refuse a dotted ``field`` that names nothing in the config mapping ``base`` (a new key of an
    existing table is allowed: the schema decides when the config is validated)."""
    node = base
    parts = _split(field)
    for i, p in enumerate(parts):
        if isinstance(node, dict) and p in node:
            node = node[p]
        elif isinstance(node, list) and isinstance(p, int) and p < len(node):
            node = node[p]
        elif isinstance(node, dict) and i == len(parts) - 1:
            return
        else:
            raise ConfigError(where, f"{field!r} does not name a field of the base scenario")


def set_field(cfg: dict, field: str, value) -> None:
    """Set the dotted ``field`` (``"controller.networks.G.sigma2"``, list items by index) in a mapping."""
    parts = _split(field)
    node = cfg
    for p in parts[:-1]:
        node = node[p]
    node[parts[-1]] = value


def replace_fields(cfg: ScenarioConfig, changes: dict | None = None, **top_level) -> ScenarioConfig:
    """A validated copy of a (frozen) config with some fields changed.

    ``changes`` maps dotted paths to values — ``replace_fields(cfg, {"controller.K": 20,
    "solver.t_final": 5.0})`` — and keyword arguments change top-level keys
    (``replace_fields(cfg, name="faster")``). The result is validated exactly like a file, so a
    bad value is a :class:`ConfigError` naming the field; ``cfg`` itself is unchanged. To switch a
    table to another kind, give the whole table: ``{"controller": {"type": "pd", "K": 5.0}}``
    (changing only ``controller.type`` keeps the old kind's keys, which the new kind refuses).
    """
    data = cfg.model_dump(mode="json")
    for field, value in {**(changes or {}), **top_level}.items():
        if not isinstance(field, str) or not field:
            raise ConfigError(str(field), "a field is a dotted path such as 'controller.K'")
        check_field_path(data, field, field)
        set_field(data, field, value)
    return parse_config(data)

