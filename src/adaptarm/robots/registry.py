"""Robots by name: the installed example-robot-data registry, read at run time (extra ``robots``).

Every entry of ``example_robot_data.robots_loader.ROBOTS`` whose URDF describes a fixed-base arm
can be named in a config (``robot.name``). An entry is an arm when the registry loads it without
a free-flyer root, or — the SO-100/101 desk arms are registered with one — when its URDF is a
single serial chain (no link with two moving branches below it before the last joint); legged,
humanoid and flying robots are refused with a message that says why.

The default end-effector frame is read off the URDF's tree (:func:`default_frame`): follow the
chain of moving joints from the root; stop where it ends or where it branches into several moving
parts (a gripper's fingers: the frame is the hand they hang from). At the end of a plain chain, a
fixed child link named like a tool frame (``tool0``, ``tcp``, ``ee``, ``end_effector``, ``flange``)
is preferred to the last moving link.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError, MissingExtraError

__all__ = ["ExampleRobot", "example_robots", "arm_names", "example_robot", "default_frame", "branch_frames", "urdf_tree"]

_TOOL_NAMES = ("tool0", "tcp", "ee_link", "end_effector", "ee", "flange", "tool", "tip")
_MOVING = {"revolute", "continuous", "prismatic"}


@dataclass(frozen=True)
class ExampleRobot:
    """One registry entry: its URDF file, whether the registry gives it a free-flyer root, and
    whether adaptarm takes it as an arm (and why not)."""

    name: str
    urdf_path: Path | None
    free_flyer: bool
    arm: bool
    reason: str = ""
    note: str = ""  # a correction of the registry's own entry, said when the arm loads


#: registry entries whose loader points at another robot's file: name → (the file meant, why)
_CORRECTIONS = {
    "ur3": ("ur3_robot.urdf", "example-robot-data's 'ur3' entry loads the UR5 (its UR3 loader is subclassed by"
            " the UR5's); adaptarm loads the UR3's own ur3_robot.urdf from the same package"),
}


def urdf_tree(urdf_text: str):
    """``(root link, {parent link: [(joint name, joint type, child link), …]})`` of a URDF."""
    try:
        robot = ET.fromstring(urdf_text)
    except ET.ParseError as exc:
        raise ConfigError("robot.path", f"not a valid URDF (XML error: {exc})") from None
    children: dict[str, list] = {}
    parent_of: dict[str, str] = {}
    links = [ln.get("name") for ln in robot.findall("link")]
    for j in robot.findall("joint"):
        p, c = j.find("parent"), j.find("child")
        if p is None or c is None:
            continue
        child = c.get("link")
        if child in parent_of:  # a link with two parents closes a loop: a URDF is a tree
            raise ConfigError("robot.path", f"not a valid URDF: link {child!r} is the child of two joints"
                              f" ({parent_of[child]!r} and {j.get('name')!r}); the joints must form a tree")
        parent_of[child] = j.get("name")
        children.setdefault(p.get("link"), []).append((j.get("name"), j.get("type"), child))
    roots = [ln for ln in links if ln not in parent_of]
    if links and not roots:
        raise ConfigError("robot.path", "not a valid URDF: its joints form a cycle (every link has a parent)")
    root = roots[0] if roots else ""
    # the links reached from the root, each visited once (with one parent per link none is reached
    # twice, but the walk does not rely on it to end); whatever is left is a cycle apart from the root
    seen, stack = {root}, [root]
    while stack:
        for _, _, child in children.get(stack.pop(), []):
            if child not in seen:
                seen.add(child)
                stack.append(child)
    cyclic = [c for c in parent_of if c not in seen]
    if cyclic:
        raise ConfigError("robot.path", f"not a valid URDF: its joints form a cycle through link {cyclic[0]!r}")
    return root, children


def _moving_below(link: str, children: dict) -> int:
    """Number of moving joints in the subtree below ``link``."""
    count, stack = 0, [link]
    while stack:
        for _, kind, child in children.get(stack.pop(), []):
            count += kind in _MOVING
            stack.append(child)
    return count


def _walk(urdf_text: str):
    """``(end link, branched, moving joints on the chain)`` following the moving chain from the root."""
    root, children = urdf_tree(urdf_text)
    link, branched, n = root, False, 0
    while True:
        subtrees = [(name, kind, child) for name, kind, child in children.get(link, [])
                    if kind in _MOVING or _moving_below(child, children)]
        if not subtrees:
            return link, branched, n, children
        if len(subtrees) > 1:
            return link, True, n, children
        _, kind, link = subtrees[0]
        n += kind in _MOVING


def _leaves(link: str, children: dict) -> list[str]:
    out, stack = [], [link]
    while stack:
        cur = stack.pop()
        kids = children.get(cur, [])
        if not kids:
            out.append(cur)
        stack.extend(c for _, _, c in kids)
    return out


def _long_branches(end: str, children: dict) -> list[str]:
    """The subtrees below the branch link ``end`` with at least two moving joints."""
    return [c for _, kind, c in children.get(end, []) if (kind in _MOVING) + _moving_below(c, children) >= 2]


def _branch_leaves(long_branches: list[str], children: dict) -> list[str]:
    return sorted({leaf for c in long_branches for leaf in _leaves(c, children)})


def branch_frames(urdf_text: str) -> list[str]:
    """The end links of the several chains a branching robot splits into (the candidates for
    ``robot.frame`` that :func:`default_frame` names); empty for a single chain (whose end link
    has no moving subtree, so no long branch)."""
    end, _, _, children = _walk(urdf_text)
    return _branch_leaves(_long_branches(end, children), children)


def default_frame(urdf_text: str) -> str:
    """The default end-effector frame of a URDF arm (see the module docstring).

    A robot whose chain branches into several multi-joint chains (two arms, a multi-finger hand, a
    mobile base's wheels and an arm) has no single end effector: that is a one-line error asking
    for ``robot.frame`` and naming candidates.
    """
    end, branched, n, children = _walk(urdf_text)
    if branched:
        long_branches = _long_branches(end, children)
        if len(long_branches) >= 2 or (n == 0 and long_branches):
            # several multi-joint chains, or a fixed base (no joint above the branch: a mobile base
            # with wheels and an arm) whose own frame would not move at all
            leaves = _branch_leaves(long_branches, children)
            raise ConfigError("robot.frame", f"this robot branches into several chains at {end!r}; name the"
                              f" end-effector frame (for example one of {', '.join(leaves[:8])})")
        return end
    fixed, leaves = [], []
    stack = [end]
    while stack:
        kids = [(kind, child) for _, kind, child in children.get(stack.pop(), []) if kind == "fixed"]
        for _, child in kids:
            fixed.append(child)
            stack.append(child)
            if not children.get(child):
                leaves.append(child)
    if len(leaves) == 1:  # one rigid chain of fixed links ends the arm: its last link is the tool
        return leaves[0]
    for key in _TOOL_NAMES:
        for name in fixed:
            if key in name.lower():
                return name
    return end


@functools.lru_cache(maxsize=1)
def example_robots() -> dict[str, ExampleRobot]:
    """The installed registry, name → :class:`ExampleRobot` (read once per process)."""
    try:
        import example_robot_data as erd
        from example_robot_data.robots_loader import ROBOTS
    except ImportError:
        raise MissingExtraError("robots by name (example-robot-data)", "robots") from None
    out = {}
    for name, loader in ROBOTS.items():
        sub = Path(getattr(loader, "path", "")) / getattr(loader, "urdf_subpath", "") / getattr(loader, "urdf_filename", "")
        free = bool(getattr(loader, "free_flyer", False))
        path = None
        if getattr(loader, "urdf_filename", ""):
            try:
                path = Path(erd.getModelPath(str(sub))) / sub
            except Exception:  # the registry raises IOError for a file it lists but does not ship
                path = None
        if path is None or not path.is_file():
            out[name] = ExampleRobot(name, None, free, False, "its URDF file is not installed")
            continue
        note = ""
        if name in _CORRECTIONS and path.name != _CORRECTIONS[name][0] and (path.parent / _CORRECTIONS[name][0]).is_file():
            path, note = path.parent / _CORRECTIONS[name][0], _CORRECTIONS[name][1]
        if not free:
            out[name] = ExampleRobot(name, path, free, True, note=note)
            continue
        try:
            text = path.read_text()
            end, branched, n, _ = _walk(text)
        except (OSError, ConfigError, UnicodeDecodeError):
            out[name] = ExampleRobot(name, path, free, False, "its URDF cannot be read")
            continue
        if n > 0 and not branched:
            out[name] = ExampleRobot(name, path, free, True)
        else:
            out[name] = ExampleRobot(name, path, free, False,
                                     "it is a floating-base robot (legged, humanoid or flying), not a fixed-base arm")
    return out


def arm_names() -> list[str]:
    """Names of the fixed-base arms in the installed registry, sorted."""
    return sorted(k for k, v in example_robots().items() if v.arm)


def example_robot(name: str) -> str:
    """The URDF text of a registry arm; a one-line error (listing the arms) otherwise."""
    robots = example_robots()
    if name not in robots:
        raise ConfigError("robot.name", f"unknown robot {name!r}; arms in the installed example-robot-data: "
                          f"{', '.join(arm_names())}")
    entry = robots[name]
    if not entry.arm:
        raise ConfigError("robot.name", f"{name!r} is not supported: {entry.reason}")
    return entry.urdf_path.read_text()
