"""Scenario configuration: a typed, validated schema (pydantic) read from TOML (tomllib).

A scenario file has the tables ``robot``, ``initial``, ``reference``, ``controller``
(with ``controller.networks.D/C/G``), ``solver``, ``metrics`` and an array of
``events``. Unknown keys, wrong types, NaN/inf, negative gains, ``dt ≤ 0`` and
non-positive horizons fail when the file is loaded; sizes and definiteness of the
gain matrices are checked when the scenario is built (they depend on the robot).
Every failure is a :class:`~adaptarm.errors.ConfigError` naming the field.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import (AfterValidator, BaseModel, ConfigDict, Discriminator, Field, PositiveFloat, NonNegativeFloat, Tag,
                      ValidationError, field_validator, model_validator)

from .._io import read_user_file
from ..errors import ConfigError
from ..limits import MAX_CONFIG_BYTES, MAX_NAME_CHARS, MAX_TOML_DEPTH
from ..rbf import LAYOUTS

__all__ = ["ScenarioConfig", "load_config", "parse_config", "format_validation_error", "SafeName"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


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


PositiveGain = Annotated[float, Field(gt=0)]
# scalar, diagonal, or full matrix; definiteness and size are checked against the robot later
GainSpec = Union[float, list[float], list[list[float]]]
# adaptation gains: one scalar for all rows or one positive scalar per row
RowGainSpec = Union[PositiveGain, list[PositiveGain]]


class TwoLinkRobotConfig(_Strict):
    """The paper's lumped 2-link arm (Section VI)."""

    model: Literal["ge1997_two_link"]
    P: Annotated[list[float], Field(min_length=5, max_length=5)] = [1.66, 0.42, 0.63, 3.75, 1.25]
    l1: PositiveFloat = 1.0
    l2: PositiveFloat = 1.0
    g: float = 9.8
    payload: NonNegativeFloat = 0.0

    @model_validator(mode="after")
    def _definite(self):
        from ..robots.two_link import check_lumped_parameters

        problem = check_lumped_parameters(self.P)
        if problem:
            raise ValueError(problem)
        return self


class PlanarRobotConfig(_Strict):
    """A planar n-link arm from physical link parameters."""

    model: Literal["planar"]
    lengths: Annotated[list[PositiveFloat], Field(min_length=1)]
    masses: Annotated[list[PositiveFloat], Field(min_length=1)]
    com: list[float] | None = None
    inertias: list[NonNegativeFloat] | None = None
    payload: NonNegativeFloat = 0.0
    payload_inertia: NonNegativeFloat = 0.0
    g: float = 9.81
    task: Literal["position", "pose"] = "position"


class UrdfRobotConfig(_Strict):
    """A URDF arm through Pinocchio: an example-robot-data ``name`` or a URDF ``path``."""

    model: Literal["urdf"]
    name: Identifier | None = None
    path: Annotated[str, Field(min_length=1, max_length=4096), AfterValidator(_no_control)] | None = None
    frame: Identifier | None = None
    task: Literal["planar", "position", "pose"] = "position"
    lock: dict[Identifier, float] = {}
    payload: NonNegativeFloat = 0.0
    payload_inertia: NonNegativeFloat = 0.0
    gravity: Annotated[list[float], Field(min_length=3, max_length=3)] = [0.0, 0.0, -9.81]


RobotConfig = Annotated[Union[TwoLinkRobotConfig, PlanarRobotConfig, UrdfRobotConfig], Field(discriminator="model")]


class InitialConfig(_Strict):
    """Initial state: joint angles ``q``, or a task position ``x`` with the elbow branch (2-link)."""

    q: list[float] | None = None
    x: list[float] | None = None
    elbow: Literal["positive", "negative"] = "positive"
    qd: list[float] | None = None


class _ReferenceBase(_Strict):
    # check before the run that the whole path is inside the workspace, away from singularities
    check_reach: bool = True


class CircleConfig(_ReferenceBase):
    """A circle on two task axes; ``center = "start"`` puts it at x(q0) + ``offset``."""

    type: Literal["circle"]
    center: Union[Annotated[list[float], Field(min_length=2)], Literal["start"]]
    offset: list[float] | None = None
    radius: NonNegativeFloat
    omega: float
    phase: float = 0.0
    axes: tuple[int, int] = (0, 1)


class SetpointConfig(_ReferenceBase):
    """A fixed target; ``target = "start"`` holds x(q0) + ``offset``."""

    type: Literal["setpoint"]
    target: Union[Annotated[list[float], Field(min_length=1)], Literal["start"]]
    offset: list[float] | None = None


class PolylineConfig(_ReferenceBase):
    """Straight segments through waypoints — not twice differentiable (refused by the controllers)."""

    type: Literal["polyline"]
    times: Annotated[list[float], Field(min_length=2)]
    points: Annotated[list[list[float]], Field(min_length=2)]


ReferenceConfig = Annotated[Union[CircleConfig, SetpointConfig, PolylineConfig], Field(discriminator="type")]


class EventConfig(_Strict):
    """A payload change: at time ``t`` the payload becomes ``payload`` kg."""

    type: Literal["payload"] = "payload"
    t: NonNegativeFloat
    payload: NonNegativeFloat


class NetworkConfig(_Strict):
    """Centre layout and size of the element networks of one matrix (see :mod:`adaptarm.rbf`)."""

    layout: str = "paper"
    nodes: Union[Annotated[int, Field(ge=0)], list[list[Annotated[int, Field(ge=0)]]]] = 100
    sigma2: PositiveFloat = 10.0
    bias: bool = False
    ranges: list[tuple[float, float]] | None = None
    points: Union[Annotated[int, Field(ge=1)], list[Annotated[int, Field(ge=1)]], None] = None
    seed: int = 0
    per_element: bool = False
    samples_from: Annotated[str, Field(min_length=1, max_length=4096), AfterValidator(_no_control)] | None = None

    @field_validator("layout")
    @classmethod
    def _layout(cls, v):
        if v not in LAYOUTS:
            raise ValueError(f"unknown layout {v!r}; choose one of {', '.join(LAYOUTS)}")
        return v


class NetworksConfig(_Strict):
    D: NetworkConfig = NetworkConfig(nodes=100)
    C: NetworkConfig = NetworkConfig(nodes=200)
    G: NetworkConfig = NetworkConfig(nodes=100)


class _ControllerBase(_Strict):
    # the controller's kinematic model: the arm's link lengths unless given (a wrong-lengths fault)
    kinematics_lengths: Annotated[list[PositiveFloat], Field(min_length=1)] | None = None


class ControllerConfig(_ControllerBase):
    """The paper's controller (eq. 5.4, 5.6–5.8), with optional robust adaptation."""

    type: Literal["ge1997"] = "ge1997"
    adapt: bool = True
    K: GainSpec = 10.0
    Lambda: GainSpec = 5.0
    ks: NonNegativeFloat = 0.0
    switching: Literal["sign", "sat", "tanh"] = "sign"
    boundary_layer: NonNegativeFloat = 0.0
    Gamma: RowGainSpec = 0.02
    Q: RowGainSpec = 0.1
    N: RowGainSpec = 5.0
    networks: NetworksConfig = NetworksConfig()
    sigma_mod: NonNegativeFloat = 0.0
    e_mod: NonNegativeFloat = 0.0
    projection_radius: PositiveFloat | None = None
    dead_zone: NonNegativeFloat = 0.0


class PDConfig(_ControllerBase):
    """Task-space PD, F_x = K r (the paper's Case 1)."""

    type: Literal["pd"]
    K: GainSpec = 10.0
    Lambda: GainSpec = 5.0


class ComputedTorqueConfig(_ControllerBase):
    """Computed torque with the arm's model (payload ``model_payload``), using J⁻¹."""

    type: Literal["computed_torque"]
    Kp: GainSpec = 100.0
    Kd: GainSpec = 20.0
    model_payload: NonNegativeFloat = 0.0


class SlotineLiConfig(_ControllerBase):
    """Slotine–Li adaptive control with the 2-link regressor."""

    type: Literal["slotine_li"]
    K: GainSpec = 10.0
    Lambda: GainSpec = 5.0
    Gamma: Union[PositiveGain, Annotated[list[PositiveGain], Field(min_length=5, max_length=5)]] = 1.0
    initial_params: Annotated[list[float], Field(min_length=5, max_length=5)] | None = None


class LewisNNConfig(_ControllerBase):
    """One RBF network for the whole dynamics, e-modification (Lewis et al. 1995)."""

    type: Literal["lewis_nn"]
    K: GainSpec = 10.0
    Lambda: GainSpec = 5.0
    nodes: Annotated[int, Field(ge=1)] = 100
    sigma2: PositiveFloat = 20.0
    F: PositiveFloat = 50.0
    kappa: NonNegativeFloat = 0.01
    seed: int = 0
    ranges: list[tuple[float, float]] | None = None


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


class FaultsConfig(_Strict):
    """Faults and disturbances (see :mod:`adaptarm.sim.faults`)."""

    noise_q: NonNegativeFloat = 0.0
    noise_qd: NonNegativeFloat = 0.0
    noise_dt: PositiveFloat = 1e-3
    seed: int = 0
    delay: NonNegativeFloat = 0.0
    tau_max: Union[PositiveFloat, list[PositiveFloat], None] = None
    ext_force_step: list[float] | None = None
    ext_force_step_time: NonNegativeFloat = 0.0
    ext_force_amplitude: list[float] | None = None
    ext_force_omega: float = 0.0
    viscous: Union[NonNegativeFloat, list[NonNegativeFloat]] = 0.0
    coulomb: Union[NonNegativeFloat, list[NonNegativeFloat]] = 0.0
    coulomb_eps: PositiveFloat = 0.01


PathText = Annotated[str, Field(min_length=1, max_length=4096), AfterValidator(_no_control)]
JointValues = Union[NonNegativeFloat, list[NonNegativeFloat], None]


class SolverConfig(_Strict):
    # "internal": the project's own plant (the robot model); "mujoco": MuJoCo as the plant
    plant: Literal["internal", "mujoco"] = "internal"
    # "continuous": the paper's co-simulation (weights in the ODE state, RK4 at dt); "sampled": the
    # controller every control_dt under a zero-order hold, forward-Euler adaptation. Default:
    # continuous for the internal plant, sampled for MuJoCo (the only mode MuJoCo runs in)
    mode: Literal["continuous", "sampled"] | None = None
    # the controller's code path: "auto" compiled where it can, else numpy (and says why)
    backend: Literal["auto", "numpy", "numba"] = "auto"
    control_dt: PositiveFloat = 1e-3
    # plant sub-step of the sampled mode; for a user MJCF, unset keeps the model's own timestep
    physics_dt: PositiveFloat | None = None
    # a MuJoCo model (MJCF) to use as the plant instead of one generated from the robot's URDF
    mjcf: PathText | None = None
    # the arm's joints in the MuJoCo model, in the robot's joint order (default: the robot's names)
    joints: list[Identifier] | None = None
    # joint armature (kg·m²) and damping (N·m·s/rad) set on the MuJoCo model: one value or one per joint
    armature: JointValues = None
    damping: JointValues = None
    method: Literal["rk4", "RK45", "DOP853", "LSODA", "Radau", "BDF"] = "rk4"
    dt: PositiveFloat = 1e-3
    t_final: PositiveFloat = 10.0
    record_every: Annotated[int, Field(ge=1)] = 1
    # sampled mode: record the plant's D_x, C_x, G_x (figures 8–10, V_r, the Ĝ_x metric) at every
    # recorded sample; false leaves them NaN where speed matters
    record_analysis: bool = True
    rtol: PositiveFloat = 1e-8
    atol: PositiveFloat = 1e-10
    state_bound: PositiveFloat = 1e4


class MetricsConfig(_Strict):
    windows: list[tuple[NonNegativeFloat, NonNegativeFloat]] = [(0.0, 4.0), (4.0, 10.0)]


class ScenarioConfig(_Strict):
    """A whole scenario: plant, initial state, reference, events, controller, solver, metrics."""

    name: SafeName
    description: SafeText = ""
    robot: RobotConfig
    initial: InitialConfig = InitialConfig()
    reference: ReferenceConfig
    events: list[EventConfig] = []
    controller: AnyController = ControllerConfig()
    faults: FaultsConfig = FaultsConfig()
    solver: SolverConfig = SolverConfig()
    metrics: MetricsConfig = MetricsConfig()


_UNION_TAGS = {"float", "int", "str", "bool", "ge1997_two_link", "planar", "urdf", "circle", "setpoint", "polyline", "ge1997",
               "pd", "computed_torque", "slotine_li", "lewis_nn"}


def _field_path(loc) -> str:
    """Dotted field path of a pydantic error location, without pydantic's union-branch tags."""
    parts = []
    for p in loc:
        p = str(p)
        if "[" in p or "constrained" in p or p in _UNION_TAGS:
            continue
        parts.append(p)
    return ".".join(parts)


def format_validation_error(exc: ValidationError) -> ConfigError:
    """The first pydantic error as a one-line :class:`ConfigError` naming the field."""
    errors = exc.errors()
    first = errors[0]
    field = _field_path(first["loc"])
    msg = "unknown key" if first["type"] == "extra_forbidden" else first["msg"]
    others = {_field_path(e["loc"]) for e in errors} - {field}
    extra = f" (and problems in {len(others)} more field{'s' if len(others) > 1 else ''})" if others else ""
    return ConfigError(field, f"{msg}{extra}")


def validate(model, data):
    """``model.model_validate(data)``, with a failure as a one-line :class:`ConfigError`."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(exc) from None


def parse_config(data: dict) -> ScenarioConfig:
    """Validate a config mapping (as read from TOML)."""
    cfg = validate(ScenarioConfig, data)
    if cfg.solver.dt > cfg.solver.t_final:
        raise ConfigError("solver.dt", f"step {cfg.solver.dt} is longer than the horizon {cfg.solver.t_final}")
    if not math.isfinite(cfg.solver.t_final):
        raise ConfigError("solver.t_final", "must be finite")
    for i, (a, b) in enumerate(cfg.metrics.windows):
        if b <= a:
            raise ConfigError(f"metrics.windows.{i}", f"window end {b} must be after its start {a}")
    c = cfg.controller
    if c.type == "ge1997" and c.switching != "sign" and c.boundary_layer <= 0:
        raise ConfigError("controller.boundary_layer", f"must be > 0 with switching = {c.switching!r}")
    return cfg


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


def _resolve_paths(data: dict, folder: Path) -> dict:
    """File paths in a config (``robot.path``, ``solver.mjcf``, networks' ``samples_from``) taken
    relative to the config file's folder, as a user reading the file expects."""

    def fix(table, key):
        if isinstance(table, dict) and isinstance(table.get(key), str) and table[key]:
            p = Path(table[key]).expanduser()
            if not p.is_absolute():
                table[key] = str(folder / p)

    fix(data.get("robot"), "path")
    fix(data.get("solver"), "mjcf")
    nets = data.get("controller", {}).get("networks") if isinstance(data.get("controller"), dict) else None
    if isinstance(nets, dict):
        for table in nets.values():
            fix(table, "samples_from")
    return data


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
    return parse_config(_resolve_paths(data, path.parent.resolve()))
