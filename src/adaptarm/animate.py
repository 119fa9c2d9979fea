"""Animation of a planar arm tracking its reference, from a saved result.

Draws, frame by frame, the links (base → joints → tip, from the recorded q and the arm's link
lengths in the result's config), the whole reference path x_d, the tip's trace so far and the
current target, with the time, the error ‖x_d − x‖ and the payload events. Written as a GIF
through matplotlib's Pillow writer (Pillow ships with matplotlib, so no extra is needed) or as
an MP4 through matplotlib's ffmpeg writer when an ``ffmpeg`` binary is on the PATH.

Planar arms (``ge1997_two_link``, ``planar``) are drawn in their plane from the link lengths;
any other arm (URDF, MJCF, locked, redundant) in 3-D by :func:`animate_3d`, from a ``skeleton``
function ``q → points`` (the base, every joint, the task frame — the robot model's own
``skeleton``, built by the caller: ``adaptarm animate`` rebuilds the robot from the result's config).
Both take an optional ``progress(done, total)`` called as frames are rendered.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import AdaptarmError
from .results import SimulationResult

__all__ = ["link_lengths", "joint_positions", "animate", "animate_3d", "is_planar"]


def is_planar(result: SimulationResult) -> bool:
    """Whether the result's robot is drawn in its plane (``ge1997_two_link`` or ``planar``)."""
    robot = result.config.get("robot", {}) if isinstance(result.config, dict) else {}
    return robot.get("model") in ("ge1997_two_link", "planar")


def link_lengths(result: SimulationResult) -> np.ndarray:
    """The arm's link lengths (m) from the result's config; an error for arms that are not planar."""
    robot = result.config.get("robot", {}) if isinstance(result.config, dict) else {}
    model = robot.get("model")
    if model == "ge1997_two_link":
        return np.array([robot.get("l1", 1.0), robot.get("l2", 1.0)], dtype=float)
    if model == "planar":
        return np.asarray(robot["lengths"], dtype=float)
    raise AdaptarmError(f"animate: draws planar arms (robot.model = ge1997_two_link or planar); this result's robot is "
                        f"{model or 'not recorded'}")


def joint_positions(q: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Positions (m) of the base, every joint and the tip: shape ``(samples, n + 1, 2)``.

    Link k points along φ_k = q_1 + … + q_k from the x axis (the planar arms' convention).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    phi = np.cumsum(q, axis=1)
    steps = np.stack([lengths * np.cos(phi), lengths * np.sin(phi)], axis=-1)
    return np.concatenate([np.zeros((q.shape[0], 1, 2)), np.cumsum(steps, axis=1)], axis=1)


def _frames(result, path, fps, speed, dpi, max_frames):
    """Check the options; the frame times' sample indices."""
    path = Path(path)
    if path.suffix.lower() not in (".gif", ".mp4"):
        raise AdaptarmError(f"--out: {path.name}: the animation is written as .gif or .mp4")
    for name, v in (("fps", fps), ("speed", speed)):
        if not (np.isfinite(v) and v > 0):
            raise AdaptarmError(f"--{name}: must be finite and > 0, got {v}")
    if not (isinstance(dpi, int) and 10 <= dpi <= 600):
        raise AdaptarmError(f"--dpi: must be an integer from 10 to 600, got {dpi}")
    t = result.t
    if t.size < 2:
        raise AdaptarmError("animate: the result has fewer than two samples")
    n_frames = int(np.floor((t[-1] - t[0]) / speed * fps)) + 1
    if n_frames > max_frames:
        raise AdaptarmError(f"animate: {n_frames} frames at --fps {fps:g} and --speed {speed:g}, more than the "
                            f"{max_frames} allowed; raise --speed or lower --fps")
    frame_t = t[0] + np.arange(n_frames) * speed / fps
    return path, n_frames, np.minimum(np.searchsorted(t, frame_t - 1e-12), t.size - 1)


def _save(fig, draw, n_frames, path, fps, dpi, progress):
    from matplotlib import animation

    from ._io import atomic_path

    anim = animation.FuncAnimation(fig, draw, frames=n_frames, blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        writer = animation.PillowWriter(fps=fps)
    else:
        if not animation.FFMpegWriter.isAvailable():
            raise AdaptarmError(f"--out: {path.name}: MP4 needs an ffmpeg binary on the PATH; write a .gif instead")
        writer = animation.FFMpegWriter(fps=fps)
    callback = (lambda i, n: progress(i + 1, n)) if progress is not None else None
    with atomic_path(path, suffix=path.suffix) as tmp:  # the writers read the format off the suffix
        anim.save(str(tmp), writer=writer, dpi=dpi, progress_callback=callback)
    return path


def _event_lines(events, t):
    out = []
    for ev in events:
        if ev.get("type") == "payload" and ev["t"] <= t:
            out.append(f"payload {ev.get('mass', 0.0):g} kg since {ev['t']:g} s")
    return out


def animate_3d(result: SimulationResult, path, skeleton, *, fps: float = 20.0, speed: float = 1.0, dpi: int = 80,
               max_frames: int = 2000, title: str | None = None, progress=None) -> tuple[Path, np.ndarray]:
    """Write a 3-D animation of any arm: the links as the polyline ``skeleton(q)`` (base, joints,
    task frame), the reference path x_d and the tip's trace so far (the skeleton's last point), the
    time, the error and the payload events. Returns the path and the drawn tip at every frame
    (tested against the recorded x)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path, n_frames, idx = _frames(result, path, fps, speed, dpi, max_frames)
    t = result.t
    k = int(result.info.get("position_dims", result.signals["x"].shape[1]))
    pts = np.array([np.asarray(skeleton(result.q[i]), dtype=float) for i in idx])  # (frames, P, 3)
    tips = pts[:, -1, :]
    xd = np.zeros((t.size, 3))
    xd[:, : min(k, 3)] = result.x_d[:, : min(k, 3)]
    err = result.error_norm
    fig = Figure(figsize=(5.5, 5.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    allpts = np.concatenate([pts.reshape(-1, 3), xd])
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    mid, half = (lo + hi) / 2, 0.55 * float(np.max(hi - lo)) + 1e-3
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    name = result.config.get("name", "") if isinstance(result.config, dict) else ""
    ax.set_title(title if title is not None else str(name)[:128], fontsize=10)
    ax.plot(xd[:, 0], xd[:, 1], xd[:, 2], "k--", lw=0.8, label="reference $x_d$")
    (trace,) = ax.plot([], [], [], "C0", lw=1.0, label="tip $x$")
    (links,) = ax.plot([], [], [], "o-", color="C3", lw=2.5, ms=3, label="links")
    ax.legend(loc="upper right", fontsize=7)
    text = fig.text(0.02, 0.97, "", va="top", fontsize=8, family="monospace")
    events = list(result.events)

    def draw(f):
        i = int(idx[f])
        trace.set_data_3d(tips[: f + 1, 0], tips[: f + 1, 1], tips[: f + 1, 2])
        p = pts[f]
        links.set_data_3d(p[:, 0], p[:, 1], p[:, 2])
        text.set_text("\n".join([f"t = {t[i]:5.2f} s", f"‖x_d − x‖ = {err[i] * 1000:7.2f} mm",
                                 *_event_lines(events, t[i])]))
        return trace, links, text

    return _save(fig, draw, n_frames, path, fps, dpi, progress), tips


def animate(result: SimulationResult, path, *, fps: float = 20.0, speed: float = 1.0, dpi: int = 80,
            max_frames: int = 2000, title: str | None = None, progress=None) -> Path:
    """Write the animation of a planar arm to ``path`` (``.gif`` or ``.mp4``); returns the path.

    ``speed`` is simulated seconds per second of video; frames are taken from the recorded
    samples nearest to each frame time (no interpolation, so every drawn pose was simulated).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    lengths = link_lengths(result)
    if result.q.shape[1] != lengths.size:
        raise AdaptarmError(f"animate: the result has {result.q.shape[1]} joints but its robot {lengths.size} links")
    path, n_frames, idx = _frames(result, path, fps, speed, dpi, max_frames)
    t = result.t
    pts = joint_positions(result.q, lengths)
    tip = pts[:, -1, :]
    xd = result.x_d[:, :2]
    err = result.error_norm

    fig = Figure(figsize=(5.0, 5.0))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    # a square view of everything drawn: every joint at every frame, the reference and the base
    allpts = np.concatenate([pts[idx].reshape(-1, 2), xd, np.zeros((1, 2))])
    lo, hi = allpts.min(axis=0), allpts.max(axis=0)
    mid, half = (lo + hi) / 2, 0.55 * float(np.max(hi - lo)) + 1e-3
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_aspect("equal")
    ax.set_xlabel("$x_1$ (m)")
    ax.set_ylabel("$x_2$ (m)")
    name = result.config.get("name", "") if isinstance(result.config, dict) else ""
    ax.set_title(title if title is not None else str(name)[:128])
    ax.plot(xd[:, 0], xd[:, 1], "k--", lw=0.8, label="reference $x_d$")
    (trace,) = ax.plot([], [], "C0", lw=1.0, label="tip $x$")
    (links,) = ax.plot([], [], "o-", color="C3", lw=3, ms=5, label="links")
    (target,) = ax.plot([], [], "kx", ms=8)
    ax.plot([0], [0], "ks", ms=7)
    ax.legend(loc="lower left", fontsize=8)
    text = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9, family="monospace")
    events = list(result.events)

    def draw(k):
        i = int(idx[k])
        trace.set_data(tip[: i + 1, 0], tip[: i + 1, 1])
        links.set_data(pts[i, :, 0], pts[i, :, 1])
        target.set_data([xd[i, 0]], [xd[i, 1]])
        lines = [f"t = {t[i]:5.2f} s", f"‖x_d − x‖ = {err[i] * 1000:7.2f} mm"]
        for ev in events:
            if ev.get("type") == "payload" and ev["t"] <= t[i]:
                lines.append(f"payload {ev.get('mass', 0.0):g} kg since {ev['t']:g} s")
        text.set_text("\n".join(lines))
        return trace, links, target, text

    return _save(fig, draw, n_frames, path, fps, dpi, progress)
