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

import itertools
import os
from pathlib import Path

import numpy as np

from .errors import AdaptarmError
from .results import SimulationResult, reference_waypoints

__all__ = ["link_lengths", "joint_positions", "animate", "animate_3d", "animate_mujoco", "render_model",
           "gl_backend_problem", "is_planar"]


def is_planar(result: SimulationResult) -> bool:
    """Whether the result's robot is drawn in its plane (``ge1997_two_link`` or ``planar``)."""
    robot = result.config.get("robot", {}) if isinstance(result.config, dict) else {}
    return robot.get("model") in ("ge1997_two_link", "planar")


def link_lengths(result: SimulationResult) -> np.ndarray:
    """The arm's link lengths (m) from the result's config; an error for arms that are not planar."""
    robot = result.config.get("robot", {}) if isinstance(result.config, dict) else {}
    model = robot.get("model")
    if model == "ge1997_two_link":
        return _lengths([robot.get("l1", 1.0), robot.get("l2", 1.0)], "robot.l1/l2", result)
    if model == "planar":
        return _lengths(robot.get("lengths"), "robot.lengths", result)
    raise AdaptarmError(f"animate: draws planar arms (robot.model = ge1997_two_link or planar); this result's robot is "
                        f"{model or 'not recorded'}")


def _lengths(values, field: str, result) -> np.ndarray:
    """The recorded link lengths, checked: as many finite positive numbers as the arm has joints."""
    ok = isinstance(values, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    out = np.asarray(values, dtype=float) if ok else np.array([])
    q = result.signals.get("q") if isinstance(getattr(result, "signals", None), dict) else None
    n = q.shape[1] if q is not None and q.ndim == 2 else out.size
    if not ok or out.size != n or not np.all(np.isfinite(out) & (out > 0)):
        raise AdaptarmError(f"animate: the result's config {field} is {str(values)[:60]}, not {n} finite positive"
                            " lengths (m)")
    return out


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


#: bytes per pixel a GIF's frames take in memory before it is written: the RGBA (matplotlib) or RGB (MuJoCo)
#: frame and its palette copy; an MP4 is streamed to ffmpeg a frame at a time
_GIF_BYTES_PER_PIXEL = 5
#: the most the frames of one GIF may hold in memory (less when the machine has less free)
MAX_ANIMATION_BYTES = 4 * 2**30


def _memory_cap() -> int:
    try:
        free = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return MAX_ANIMATION_BYTES
    return int(min(MAX_ANIMATION_BYTES, 0.5 * free)) if free > 0 else MAX_ANIMATION_BYTES


def check_memory(n_frames: int, width: int, height: int, path: Path) -> None:
    """Refuse, before any frame is drawn, a GIF whose frames would not fit in memory (the writers hold every
    frame until the file is written): the estimate, the allowance, and what to change, in one line."""
    if path.suffix.lower() != ".gif":
        return
    need, cap = n_frames * width * height * _GIF_BYTES_PER_PIXEL, _memory_cap()
    if need > cap:
        raise AdaptarmError(f"animate: {n_frames} frames of {width}x{height} px hold ~{need / 1e9:.1f} GB before the"
                            f" GIF is written, more than the {cap / 1e9:.1f} GB allowed here; lower --dpi or --fps,"
                            " raise --speed, or write an .mp4 (streamed)")


def _save(fig, draw, n_frames, path, fps, dpi, progress):
    from matplotlib import animation

    from ._io import atomic_path

    w, h = fig.get_size_inches()
    check_memory(n_frames, int(round(w * dpi)), int(round(h * dpi)), path)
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
    wp = reference_waypoints(result, min(k, 3))
    if wp is not None:
        w3 = np.zeros((wp.shape[0], 3))
        w3[:, : wp.shape[1]] = wp
        ax.plot(w3[:, 0], w3[:, 1], w3[:, 2], "s", color="k", mfc="none", ms=5, label="waypoints")
    (trace,) = ax.plot([], [], [], color="tab:orange", lw=1.6, label="tip $x$")
    (links,) = ax.plot([], [], [], "o-", color="C3", lw=2.5, ms=3, label="links")
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # four ticks a side: the labels do not run into each other
        axis.set_major_locator(MaxNLocator(4))
    ax.tick_params(labelsize=7)
    fig.legend(loc="lower center", ncol=4, fontsize=7, frameon=False)  # below the axes, never over the arm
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
    wp = reference_waypoints(result, 2)
    if wp is not None:
        ax.plot(wp[:, 0], wp[:, 1], "s", color="k", mfc="none", ms=6, label="waypoints")
    (trace,) = ax.plot([], [], color="tab:orange", lw=1.6, label="tip $x$")
    (links,) = ax.plot([], [], "o-", color="C3", lw=3, ms=5, label="links")
    (target,) = ax.plot([], [], "kx", ms=8)
    ax.plot([0], [0], "ks", ms=7)
    # the legend under the axes, where it can cover neither the base (at the origin) nor the arm
    fig.subplots_adjust(bottom=0.2)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8, frameon=False)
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


# ------------------------------------------------------------------ MuJoCo's offscreen renderer


def gl_backend_problem() -> str:
    """Why MuJoCo's offscreen renderer cannot run here ("" when it can): it needs a GL backend
    (``MUJOCO_GL``: EGL or OSMesa without a display), chosen when mujoco is first imported —
    the command line asks for EGL if nothing was chosen before (the library never writes the process's environment)."""
    try:
        import mujoco
    except ImportError:
        return "mujoco is not installed (extra 'mujoco')"
    except RuntimeError as exc:  # e.g. MUJOCO_GL set to a backend this platform has not
        return str(exc).splitlines()[0][:160]
    try:
        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
        r = mujoco.Renderer(m, 8, 8)
        r.close()
    except Exception as exc:  # no display, no EGL/OSMesa library, a GL error: the skeleton instead
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return f"no OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL', '') or 'unset'}: {first[:160]})"
    return ""


def render_model(robot):
    """``(model, joint qpos addresses, hold qpos, tip)``, ``tip(data)`` the task frame's origin: a MuJoCo model of
    ``robot`` to draw — a
    URDF arm's (its simulated joints; meshes are not read, so every link is a capsule from its parent's
    origin to its own), or an MJCF arm's own file (capsules added only if its arm has no geoms)."""
    import mujoco

    if hasattr(robot, "model_urdf"):  # a PinocchioRobot
        from .robots.urdf import strip_meshes

        spec = mujoco.MjSpec.from_string(strip_meshes(robot.model_urdf))
        spec.compiler.fusestatic = False  # keep fixed links (the tool frame) as bodies
        spec.compiler.discardvisual = False  # a URDF's default: drop geoms that collide with nothing
        names, hold, frame, site = robot.joint_names, None, str(robot.frame), -1
        capsules = True
    elif hasattr(robot, "base_model") and hasattr(robot, "hold_qpos"):  # a MujocoArm
        spec = mujoco.MjSpec.from_file(str(robot.path)) if getattr(robot, "path", None) else None
        if spec is None:
            raise AdaptarmError("animate: this MJCF arm has no file to render from")
        names, hold, frame = robot.joint_names, robot.hold_qpos, None
        site, fbody = robot.frame_site
        capsules = robot.base_model.ngeom == 0
    else:
        raise AdaptarmError(f"animate: MuJoCo cannot draw a {type(robot).__name__}")
    reach = float(np.max(np.linalg.norm(np.diff(robot.skeleton(robot.neutral() if hasattr(robot, "neutral")
                                                                   else np.zeros(robot.n_joints)), axis=0), axis=1)))
    radius = max(0.01, 0.04 * reach)
    if capsules:
        def add(body):
            for child in body.bodies:
                p = np.asarray(child.pos, dtype=float)
                if np.linalg.norm(p) > 1e-6:
                    body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, *p], size=[radius, 0, 0],
                                  rgba=[0.55, 0.6, 0.7, 1], contype=0, conaffinity=0)
                child.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1.25 * radius, 0, 0], rgba=[0.85, 0.35, 0.2, 1],
                               contype=0, conaffinity=0)
                add(child)

        add(spec.worldbody)
    # a floor just under the arm's lowest point at rest (its grid, 0.1 m squares, gives a scale) and the base
    rest = np.asarray(robot.skeleton(robot.neutral() if hasattr(robot, "neutral") else np.zeros(robot.n_joints)),
                      dtype=float)
    spec.add_texture(name="adaptarm_grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.86, 0.87, 0.89], rgb2=[0.78, 0.79, 0.82], width=64, height=64)
    spec.add_material(name="adaptarm_floor", textures=["", "adaptarm_grid"], texrepeat=[10, 10])
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.01], material="adaptarm_floor",
                            pos=[rest[0, 0], rest[0, 1], float(np.min(rest[:, 2])) - 0.002], contype=0, conaffinity=0)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[2.5 * radius, 0.5 * radius, 0],
                            pos=[rest[0, 0], rest[0, 1], rest[0, 2] - 0.5 * radius], rgba=[0.25, 0.27, 0.3, 1],
                            contype=0, conaffinity=0)
    spec.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1], diffuse=[0.7, 0.7, 0.7])
    spec.add_texture(name="adaptarm_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.95, 0.96, 0.98], rgb2=[0.75, 0.8, 0.88], width=64, height=64)
    try:
        model = spec.compile()
    except Exception as exc:
        raise AdaptarmError(f"animate: MuJoCo cannot build the arm to render ({str(exc).splitlines()[0]})") from None
    qadr = []
    for name in names:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise AdaptarmError(f"animate: the render model has no joint {name!r}")
        qadr.append(int(model.jnt_qposadr[j]))
    if hold is not None and hold.size != model.nq:
        hold = None
    if frame is not None:
        fbody = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, frame)
        if fbody < 0:  # the task frame is not a link of its own: its origin from the robot's kinematics
            return model, np.array(qadr), hold, None
    return model, np.array(qadr), hold, (lambda d: d.site_xpos[site]) if site >= 0 else (lambda d: d.xpos[fbody])


def animate_mujoco(result: SimulationResult, path, robot, *, fps: float = 20.0, speed: float = 1.0, dpi: int = 80,
                   max_frames: int = 2000, title: str | None = None, progress=None,
                   camera: str = "path") -> tuple[Path, np.ndarray]:
    """Write an animation of a spatial arm rendered by MuJoCo offscreen (:func:`render_model`): the arm on a
    floor with its base, the reference path (dark), the tip's trace so far (orange, wider) and the target
    (green), a scale bar of a round length (:func:`nice_length`) beside the path, with the time, the error,
    the bar's length and the payload events written on each frame. ``camera`` frames the task path
    (default) or the whole arm (:func:`framing`). Returns the path and the tip drawn at every frame — the
    task frame's origin in the render model (tested against the recorded x). Needs a GL backend
    (:func:`gl_backend_problem`)."""
    import mujoco
    from PIL import Image, ImageDraw

    path, n_frames, idx = _frames(result, path, fps, speed, dpi, max_frames)
    if camera not in CAMERAS:
        raise AdaptarmError(f"--camera: expected one of {', '.join(CAMERAS)}, got {camera!r}")
    problem = gl_backend_problem()
    if problem:
        raise AdaptarmError(f"animate: MuJoCo's renderer is not available: {problem}")
    size = int(5 * dpi)
    check_memory(n_frames, size, size, path)
    model, qadr, hold, tip = render_model(robot)
    data = mujoco.MjData(model)
    t = result.t
    k = int(result.info.get("position_dims", result.signals["x"].shape[1]))
    xd = np.zeros((t.size, 3))
    xd[:, : min(k, 3)] = result.x_d[:, : min(k, 3)]
    err = result.error_norm
    skel = np.array([np.asarray(robot.skeleton(result.q[i]), dtype=float) for i in idx])
    tips = np.empty((n_frames, 3))
    x3 = np.zeros((t.size, 3))
    x3[:, : min(k, 3)] = result.x[:, : min(k, 3)]
    lookat, distance, extent = framing(camera, np.concatenate([xd, x3]), skel.reshape(-1, 3))
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance = distance
    cam.azimuth, cam.elevation = 135.0, -45.0 if camera == "path" else -25.0  # the path seen from above
    events = list(result.events)
    ref_pts = xd[:: max(1, t.size // 200)]
    trace_step = max(1, t.size // 800)  # the recorded tip, not only its position at the frames
    px = 2.0 * np.tan(np.radians(model.vis.global_.fovy) / 2) * distance / size  # one pixel at the look-at point
    width = 0.6 * px  # capsule radii: the reference ~1 pixel wide, the trace (2.5×) 3, whatever the framing
    bar = nice_length(max(extent, 0.01))
    plo = np.concatenate([xd, x3]).min(axis=0)
    bar_pts = np.array([plo - [0, 0.15 * bar, 0], plo + [bar, -0.15 * bar, 0]])
    name = result.config.get("name", "") if isinstance(result.config, dict) else ""
    def frames():
        renderer = mujoco.Renderer(model, size, size)
        try:
            yield from render(renderer)
        finally:
            renderer.close()

    def render(renderer):
        for f in range(n_frames):
            i = int(idx[f])
            if hold is not None:
                data.qpos[:] = hold
            data.qpos[qadr] = result.q[i]
            mujoco.mj_kinematics(model, data)
            tips[f] = tip(data) if tip is not None else skel[f, -1]
            renderer.update_scene(data, camera=cam)
            scn = renderer.scene
            _add_path(mujoco, scn, ref_pts, width, REFERENCE_RGBA)
            _add_path(mujoco, scn, np.concatenate([x3[: i + 1: trace_step], x3[i: i + 1]]), 2.5 * width, TRACE_RGBA)
            _add_sphere(mujoco, scn, xd[i], 3 * width, TARGET_RGBA)
            _add_path(mujoco, scn, bar_pts, 1.5 * width, SCALE_RGBA)
            img = Image.fromarray(renderer.render())
            draw = ImageDraw.Draw(img, "RGBA")
            label = "\n".join([str(name)[:60] if title is None else title, f"t = {t[i]:5.2f} s",
                               f"|x_d - x| = {err[i] * 1000:7.2f} mm",
                               f"scale bar {bar * 100:g} cm" if bar < 1 else f"scale bar {bar:g} m",
                               *_event_lines(events, t[i])])
            box = draw.multiline_textbbox((6, 4), label)
            draw.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=(255, 255, 255, 200))
            draw.multiline_text((6, 4), label, fill=(20, 20, 20))
            yield img
            if progress is not None:
                progress(f + 1, n_frames)

    _write_frames(frames(), path, fps)
    return path, tips


#: the cameras of the MuJoCo renderer: "path" frames the task path (the reference and the tip's trace),
#: "arm" the whole arm with its path
CAMERAS = ("path", "arm")
#: the colours of what is drawn over the arm (RGBA): the reference, the tip's trace, the target, the scale bar
REFERENCE_RGBA, TRACE_RGBA, TARGET_RGBA, SCALE_RGBA = ((0.15, 0.15, 0.15, 0.9), (1.0, 0.45, 0.0, 1.0),
                                                       (0.1, 0.7, 0.2, 1.0), (0.05, 0.05, 0.05, 1.0))


def nice_length(extent: float) -> float:
    """A round scale-bar length (1, 2 or 5 × 10ᵏ m) near a quarter of ``extent``."""
    target = max(float(extent), 1e-6) / 4
    k = np.floor(np.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= target:
            return float(m * 10**k)
    return float(10**k)


def framing(camera: str, path_pts: np.ndarray, arm_pts: np.ndarray) -> tuple[np.ndarray, float, float]:
    """``(look-at point, camera distance, extent)`` of a camera: ``"path"`` looks at the centre of the task path
    from 3× its extent (at least 0.25 m), so a 4 cm circle fills a good part of the frame; ``"arm"`` at
    everything drawn, from 2× its extent + 0.2 m. ``extent`` is the largest side of the path's box (m)."""
    if camera not in CAMERAS:
        raise AdaptarmError(f"--camera: expected one of {', '.join(CAMERAS)}, got {camera!r}")
    plo, phi = path_pts.min(axis=0), path_pts.max(axis=0)
    extent = float(np.max(phi - plo))
    if camera == "path":
        return (plo + phi) / 2, max(3.0 * extent, 0.25), extent
    allp = np.concatenate([arm_pts, path_pts])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    return (lo + hi) / 2, 2.0 * float(np.max(hi - lo)) + 0.2, extent


def _add_path(mujoco, scn, pts, width, rgba):
    for a, b in zip(pts[:-1], pts[1:]):
        if scn.ngeom >= scn.maxgeom or np.linalg.norm(b - a) < 1e-9:
            continue
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, width, np.asarray(a, float), np.asarray(b, float))
        g.emission = 1.0  # drawn in its own colour, not shaded: the trace reads the same wherever the light is
        scn.ngeom += 1


def _add_sphere(mujoco, scn, p, radius, rgba):
    if scn.ngeom < scn.maxgeom:
        mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]),
                            np.asarray(p, float), np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
        scn.ngeom += 1


def _write_frames(frames, path: Path, fps: float) -> None:
    """Rendered frames (an iterator: each is drawn when it is needed) as a GIF (Pillow) or an MP4 (an ``ffmpeg``
    binary, fed one frame at a time), written atomically."""
    import shutil
    import subprocess

    from ._io import atomic_path

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=path.suffix) as tmp:
        if path.suffix.lower() == ".gif":
            first = next(frames)
            first.save(tmp, save_all=True, append_images=frames, duration=max(1, int(round(1000 / fps))), loop=0)
            return
        ffmpeg = shutil.which("ffmpeg")
        if ffmpeg is None:
            raise AdaptarmError(f"--out: {path.name}: MP4 needs an ffmpeg binary on the PATH; write a .gif instead")
        first = next(frames)
        w, h = first.size
        proc = subprocess.Popen([ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s",
                                 f"{w}x{h}", "-r", f"{fps:g}", "-i", "-", "-pix_fmt", "yuv420p", "-f", "mp4", str(tmp)],
                                stdin=subprocess.PIPE)
        try:
            for f in itertools.chain((first,), frames):
                proc.stdin.write(f.convert("RGB").tobytes())
        finally:
            proc.stdin.close()
            if proc.wait() != 0:
                raise AdaptarmError(f"--out: {path.name}: ffmpeg failed (exit {proc.returncode})")
