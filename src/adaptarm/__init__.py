"""adaptarm — adaptive neural-network control of robot manipulators in task space.

The reference implementation of Ge, Hang & Woon, "Adaptive Neural Network Control
of Robot Manipulators in Task Space", IEEE Trans. Industrial Electronics 44(6), 1997.
"""

from ._version import __version__ as __version__  # the one source of the version
from .controllers import (
    ControlOutput,
    NullSpace,
    RBFTaskSpaceController,
    RealtimeStepper,
    RowGains,
    TaskBarrier,
    TaskFunnel,
)
from .errors import AdaptarmError, ConfigError, MissingExtraError, ResultFileError, ShapeError, SingularityError
from .experiments import (
    build_scenario,
    ge1997_config,
    load_config,
    parse_config,
    replace_fields,
    reproduce,
    run_scenario,
)
from .gl import GLLayout, GLMatrix, gl_product, gl_row_product
from .rbf import ElementwiseRBF, GaussianRBF, make_network
from .references import Circle, Ge1997Circle, PiecewisePolynomial, Setpoint, Sines, spline_reference
from .results import SimulationResult, load_result, tracking_metrics, tracking_verdict
from .robots import CartesianPointMass, Ge1997TwoLink, Kinematics, PlanarArm, PlanarKinematics, RobotModel
from .sim import ModelPlant, PayloadChange, Plant, simulate, simulate_sampled
from .taskspace import TaskSpaceDynamics, task_force, task_space_dynamics

__all__ = [
    "RBFTaskSpaceController", "ControlOutput", "RowGains", "RealtimeStepper", "NullSpace", "TaskFunnel", "TaskBarrier",
    "GLLayout", "GLMatrix", "gl_product", "gl_row_product",
    "GaussianRBF", "ElementwiseRBF", "make_network",
    "RobotModel", "Ge1997TwoLink", "PlanarArm", "CartesianPointMass", "Kinematics", "PlanarKinematics",
    "task_space_dynamics", "task_force", "TaskSpaceDynamics",
    "Circle", "Setpoint", "Ge1997Circle", "Sines", "PiecewisePolynomial", "spline_reference",
    "simulate", "simulate_sampled", "Plant", "ModelPlant", "PayloadChange",
    "SimulationResult", "load_result", "tracking_metrics", "tracking_verdict",
    "load_config", "parse_config", "replace_fields", "build_scenario", "run_scenario", "ge1997_config", "reproduce",
    "AdaptarmError", "ConfigError", "ShapeError", "ResultFileError", "MissingExtraError", "SingularityError",
]
