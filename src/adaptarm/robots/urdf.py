"""URDF text helpers: a planar n-link arm written as URDF, and URDF without meshes.

``planar_urdf`` writes the arm of :class:`~adaptarm.robots.PlanarArm` (revolute joints about z,
links along x, centre of mass at ``com`` along the link, inertia about z) so that Pinocchio and
MuJoCo can be checked against the analytic model. ``strip_meshes`` removes ``<visual>`` and
``<collision>`` elements, whose ``package://`` mesh paths a physics plant does not need.
"""

from __future__ import annotations

import re

__all__ = ["planar_urdf", "strip_meshes"]


def planar_urdf(arm, name: str = "planar_arm") -> str:
    """URDF of a :class:`PlanarArm` (tip frame ``tip``, a fixed joint at the end of the last link)."""
    parts = [f'<robot name="{name}">', '  <link name="base"/>']
    parent = "base"
    for i, (l, m, c, inertia) in enumerate(zip(arm.lengths, arm.masses, arm.com, arm.inertias)):
        origin = 0.0 if i == 0 else arm.lengths[i - 1]
        # tiny x/y inertias keep the inertia tensor valid; they do not act on a planar motion about z
        parts += [
            f'  <joint name="joint{i + 1}" type="revolute">',
            f'    <parent link="{parent}"/><child link="link{i + 1}"/>',
            f'    <origin xyz="{origin!r} 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>',
            '    <limit lower="-1000" upper="1000" effort="1000" velocity="1000"/>',
            "  </joint>",
            f'  <link name="link{i + 1}">',
            f'    <inertial><origin xyz="{c!r} 0 0" rpy="0 0 0"/><mass value="{m!r}"/>',
            f'      <inertia ixx="1e-9" ixy="0" ixz="0" iyy="{max(inertia, 1e-9)!r}" iyz="0" izz="{max(inertia, 1e-12)!r}"/></inertial>',
            "  </link>",
        ]
        parent = f"link{i + 1}"
    parts += [
        '  <joint name="tip_joint" type="fixed">',
        f'    <parent link="{parent}"/><child link="tip"/><origin xyz="{arm.lengths[-1]!r} 0 0" rpy="0 0 0"/>',
        "  </joint>",
        '  <link name="tip"/>',
        "</robot>",
    ]
    return "\n".join(parts) + "\n"


def strip_meshes(urdf: str) -> str:
    """The URDF without ``<visual>``/``<collision>`` elements (and so without mesh file references)."""
    out = re.sub(r"<visual\b.*?</visual>", "", urdf, flags=re.S)
    out = re.sub(r"<collision\b.*?</collision>", "", out, flags=re.S)
    return out
