"""URDF text helpers: a planar n-link arm written as URDF, URDF without meshes, locked joints.

``planar_urdf`` writes the arm of :class:`~adaptarm.robots.PlanarArm` (revolute joints about z,
links along x, centre of mass at ``com`` along the link, inertia about z) so that Pinocchio and
MuJoCo can be checked against the analytic model. ``strip_meshes`` removes ``<visual>`` and
``<collision>`` elements, whose ``package://`` mesh paths a physics plant does not need.
``lock_joints`` turns joints into fixed ones at given values, so that Pinocchio, MuJoCo and any
other URDF reader build the same reduced arm from the same text.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from ..errors import ConfigError

__all__ = ["planar_urdf", "check_urdf_size", "strip_meshes", "lock_joints", "joint_names", "continuous_as_revolute", "repair_inertias",
           "with_payload_link", "PAYLOAD_LINK"]

#: the link a plant built from the URDF (PyBullet, Drake) adds at the task frame to carry payloads
PAYLOAD_LINK = "adaptarm_payload"
_TINY_MASS, _TINY_INERTIA = 1e-9, 1e-12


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


#: the most joints a URDF may have: Pinocchio's reader recurses once per joint of a chain and crashes the process
#: (a segmentation fault, not an error) somewhere between 3,000 and 5,000; a humanoid has under 100
MAX_URDF_JOINTS = 1000


def check_urdf_size(urdf: str, field: str = "robot.path") -> None:
    """Refuse a URDF with more than :data:`MAX_URDF_JOINTS` joints before any reader (Pinocchio, MuJoCo, the
    tree walks) sees it; a text that is not XML is left to the caller's own parse and message."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError:
        return
    n = sum(1 for _ in root.iter("joint"))
    if n > MAX_URDF_JOINTS:
        raise ConfigError(field, f"the URDF has {n} joints, more than the {MAX_URDF_JOINTS} allowed"
                          " (a robot arm or a humanoid has under 100)")


def strip_meshes(urdf: str) -> str:
    """The URDF without ``<visual>``/``<collision>`` elements (and so without mesh file references).

    Parsed as XML (linear in the text; comments, which the parser drops, cannot hide or fake an
    element), the elements removed from their links, written back; a text that is not XML is a
    one-line :class:`~adaptarm.errors.ConfigError`.
    """
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise ConfigError("robot.path", f"not a valid URDF (XML error: {exc})") from None
    for parent in root.iter():
        for child in [c for c in parent if c.tag in ("visual", "collision")]:
            parent.remove(child)
    return ET.tostring(root, encoding="unicode")


def _floats(text, default, n=3):
    if text is None:
        return np.array(default, dtype=float)
    vals = np.array([float(v) for v in text.split()], dtype=float)
    if vals.shape != (n,):
        raise ConfigError("robot.path", f"URDF attribute {text!r} should have {n} numbers")
    return vals


def _rpy_matrix(rpy):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    # URDF: R = Rz(yaw) Ry(pitch) Rx(roll)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _matrix_rpy(R):
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put all of the rotation about z in yaw
        return np.array([0.0, pitch, np.arctan2(-R[0, 1], R[1, 1])])
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def _axis_rotation(axis, angle):
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def joint_names(urdf: str, moving_only: bool = True) -> list[str]:
    """Names of the URDF's joints (only revolute, continuous and prismatic ones by default)."""
    root = ET.fromstring(urdf)
    return [j.get("name") for j in root.findall("joint")
            if not moving_only or j.get("type") in ("revolute", "continuous", "prismatic")]


def lock_joints(urdf: str, lock: dict) -> str:
    """The URDF with each joint of ``lock`` (name → value, rad or m) made fixed at that value.

    A revolute joint's child frame is ``origin · Rot(axis, θ)``: the fixed joint keeps the origin's
    position and gets the rotation ``R(rpy) · Rot(axis, θ)`` written back as roll-pitch-yaw; a
    prismatic joint's origin moves by ``R(rpy) · axis · d``. Moving mimic joints that follow a locked
    joint are locked at the value they would take; a fixed joint carrying a ``<mimic>`` tag (some
    URDFs have them, e.g. TALOS's gripper) stays fixed and loses the tag. Unknown or already fixed joints are one-line
    :class:`~adaptarm.errors.ConfigError` naming ``robot.lock``.
    """
    if not lock:
        return urdf
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise ConfigError("robot.path", f"not a valid URDF (XML error: {exc})") from None
    joints = {j.get("name"): j for j in root.findall("joint")}
    values = {str(k): float(v) for k, v in lock.items()}
    for j in joints.values():  # moving mimic joints follow the joint they copy (a fixed one stays as it is)
        mimic = j.find("mimic")
        if (mimic is not None and mimic.get("joint") in values and j.get("name") not in values
                and j.get("type") in ("revolute", "continuous", "prismatic")):
            values[j.get("name")] = float(mimic.get("multiplier", 1.0)) * values[mimic.get("joint")] + float(
                mimic.get("offset", 0.0))
    moving = [n for n, j in joints.items() if j.get("type") in ("revolute", "continuous", "prismatic")]
    for name, value in values.items():
        j = joints.get(name)
        if j is None:
            raise ConfigError(f"robot.lock.{name}", f"the URDF has no joint {name!r}; its moving joints are "
                              f"{', '.join(moving)}")
        kind = j.get("type")
        if kind not in ("revolute", "continuous", "prismatic"):
            raise ConfigError(f"robot.lock.{name}", f"joint {name!r} is {kind}, not a moving joint")
        if not np.isfinite(value):
            raise ConfigError(f"robot.lock.{name}", "the lock value must be finite")
        origin = j.find("origin")
        if origin is None:
            origin = ET.SubElement(j, "origin")
        xyz = _floats(origin.get("xyz"), (0.0, 0.0, 0.0))
        R = _rpy_matrix(_floats(origin.get("rpy"), (0.0, 0.0, 0.0)))
        axis_el = j.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, (1.0, 0.0, 0.0))
        if kind == "prismatic":
            xyz = xyz + R @ (axis / np.linalg.norm(axis)) * value
        else:
            R = R @ _axis_rotation(axis, value)
        origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
        origin.set("rpy", " ".join(repr(float(v)) for v in _matrix_rpy(R)))
        j.set("type", "fixed")
        for tag in ("axis", "limit", "dynamics", "mimic", "safety_controller", "calibration"):
            for el in j.findall(tag):
                j.remove(el)
    for j in joints.values():  # a mimic of a joint that is now fixed would point at nothing
        mimic = j.find("mimic")
        if mimic is not None and mimic.get("joint") in values:
            j.remove(mimic)
    return ET.tostring(root, encoding="unicode")


def continuous_as_revolute(urdf: str) -> str:
    """The URDF with ``continuous`` joints written as ``revolute`` ones with limits far away
    (±1e4 rad), so that every joint has one coordinate (Pinocchio gives a continuous joint two,
    cos and sin). The dynamics are the same; the angle is simply not wrapped."""
    if "continuous" not in urdf:
        return urdf
    root = ET.fromstring(urdf)
    changed = False
    for j in root.findall("joint"):
        if j.get("type") == "continuous":
            j.set("type", "revolute")
            lim = j.find("limit")
            if lim is None:
                lim = ET.SubElement(j, "limit")
            lim.set("lower", "-10000")
            lim.set("upper", "10000")
            lim.set("effort", lim.get("effort", "1e6"))
            lim.set("velocity", lim.get("velocity", "1e6"))
            changed = True
    return ET.tostring(root, encoding="unicode") if changed else urdf


def repair_inertias(urdf: str) -> tuple[str, list[str]]:
    """The URDF with every link inertia that is not positive definite made so: its principal moments
    raised to at least 1e-6 of the largest (1e-12 kg·m² at least) and to the triangle inequality
    (each moment at most the sum of the other two), the axes kept. Returns the text and the links
    changed. (MuJoCo refuses such tensors, which Pinocchio accepts.)"""
    root = ET.fromstring(urdf)
    changed = []
    for link in root.findall("link"):
        el = link.find("inertial/inertia")
        if el is None:
            continue
        g = lambda k: float(el.get(k, 0.0))
        I = np.array([[g("ixx"), g("ixy"), g("ixz")], [g("ixy"), g("iyy"), g("iyz")], [g("ixz"), g("iyz"), g("izz")]])
        ev, V = np.linalg.eigh(I)
        floor = max(1e-12, 1e-6 * float(np.max(np.abs(ev))))
        new = np.maximum(ev, floor)
        for _ in range(3):  # the triangle inequality, by raising the two smaller moments
            k = int(np.argmax(new))
            others = new.sum() - new[k]
            if new[k] > others:
                new[new != new[k]] += 0.5 * (new[k] - others) + floor
        if np.allclose(new, ev, rtol=0, atol=0):
            continue
        J = V @ np.diag(new) @ V.T
        for key, (i, j) in (("ixx", (0, 0)), ("ixy", (0, 1)), ("ixz", (0, 2)), ("iyy", (1, 1)), ("iyz", (1, 2)),
                            ("izz", (2, 2))):
            el.set(key, repr(float(J[i, j])))
        changed.append(link.get("name"))
    return (ET.tostring(root, encoding="unicode") if changed else urdf), changed


def with_payload_link(urdf: str, link: str, offset) -> str:
    """The URDF with a link :data:`PAYLOAD_LINK` (tiny mass at its origin) fixed to ``link`` at ``offset``."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise ConfigError("robot.path", f"the URDF is not well-formed XML ({exc})") from None
    if not any(ln.get("name") == link for ln in root.iter("link")):
        raise ConfigError("robot.frame", f"the URDF has no link {link!r} to carry the payload")
    x, y, z = (float(v) for v in offset)
    el = ET.SubElement(root, "link", name=PAYLOAD_LINK)
    inertial = ET.SubElement(el, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(_TINY_MASS))
    ET.SubElement(inertial, "inertia", ixx=repr(_TINY_INERTIA), ixy="0", ixz="0", iyy=repr(_TINY_INERTIA), iyz="0",
                  izz=repr(_TINY_INERTIA))
    joint = ET.SubElement(root, "joint", name=f"{PAYLOAD_LINK}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=link)
    ET.SubElement(joint, "child", link=PAYLOAD_LINK)
    ET.SubElement(joint, "origin", xyz=f"{x!r} {y!r} {z!r}", rpy="0 0 0")
    return ET.tostring(root, encoding="unicode")
