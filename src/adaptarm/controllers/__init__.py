"""Controllers: the paper's adaptive RBF task-space controller and its gains."""

from .gains import RowGains
from .ge1997 import ControlOutput, RBFTaskSpaceController
from .realtime import RealtimeStepper

__all__ = ["RBFTaskSpaceController", "ControlOutput", "RowGains", "RealtimeStepper"]
