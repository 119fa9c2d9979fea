"""Controllers: the paper's adaptive RBF task-space controller, its real-time stepper and the baselines."""

from .computed_torque import ComputedTorque
from .constraints import TaskBarrier, TaskFunnel
from .gains import RowGains
from .ge1997 import ControlOutput, RBFTaskSpaceController
from .lewis_nn import LewisNN
from .null_space import NullSpace
from .pd import TaskSpacePD
from .realtime import RealtimeStepper
from .slotine_li import SlotineLi2Link

__all__ = ["RBFTaskSpaceController", "ControlOutput", "RowGains", "RealtimeStepper", "TaskSpacePD", "ComputedTorque",
           "SlotineLi2Link", "LewisNN", "NullSpace", "TaskFunnel", "TaskBarrier"]
