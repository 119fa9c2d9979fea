"""Robot models behind one interface (:class:`RobotModel`), one cited model per file."""

from .base import RobotModel
from .kinematics import Kinematics, PlanarKinematics, urdf_kinematics
from .planar import PlanarArm
from .point_mass import CartesianPointMass
from .two_link import PAPER_P, Ge1997TwoLink

__all__ = ["RobotModel", "Ge1997TwoLink", "PAPER_P", "PlanarArm", "CartesianPointMass", "Kinematics",
           "PlanarKinematics", "urdf_kinematics"]
