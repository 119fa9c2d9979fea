r"""Rerun recordings of a run (extra ``rerun``): the arm, its path and every signal on one timeline.

:func:`write_recording` writes a ``.rrd`` file that the Rerun viewer (``rerun FILE.rrd``) opens with one
timeline ``t`` (seconds of simulated time), so the arm, ŵ, τ, e and V can be scrubbed together:

* ``world/arm`` — the arm's links as a line strip through the base, every joint and the tip
  (:func:`~adaptarm.animate.joint_positions` for planar arms, the robot model's ``skeleton(q)`` for the
  others), at every recorded sample; ``world/tip`` — the task frame's recorded position (its trace, as
  the viewer's visible time range shows it); ``world/reference`` — the desired path x_d (static, drawn
  whole) and ``world/target`` — x_d now; ``world/trace`` — the whole recorded tip path (static);
* ``signals/<name>`` (a scalar signal) or ``signals/<name>/<i>`` (component i of a vector signal) — every
  recorded signal of :data:`adaptarm.signals.TABLE` that holds numbers (e, r, τ, q, ‖ŵ‖, V, ‖D̂_x‖, the
  bound …), plus ``signals/error_norm`` (the task-position error, m);
* ``events`` — a text entry at each payload event (``payload 0.5 kg``).

Planar arms are drawn in the z = 0 plane. The columns are sent whole (``send_columns``): a 10 s run at
1 kHz writes in well under a second. The file is written atomically (a failed write leaves nothing).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import AdaptarmError, MissingExtraError
from .results import SimulationResult

__all__ = ["write_recording", "APPLICATION_ID"]

#: the Rerun application id of every recording
APPLICATION_ID = "adaptarm"


def _rr():
    try:
        import rerun
    except ImportError:
        raise MissingExtraError("Rerun recordings", "rerun") from None
    return rerun


def _xyz(points: np.ndarray) -> np.ndarray:
    """Points with 2 or 3 coordinates as 3-D points (z = 0 for a plane)."""
    out = np.zeros(points.shape[:-1] + (3,))
    k = min(points.shape[-1], 3)
    out[..., :k] = points[..., :k]
    return out


def write_recording(result: SimulationResult, path, skeleton=None) -> Path:
    """Write ``result`` as a Rerun recording at ``path`` (``.rrd``; module docstring). ``skeleton(q)`` gives the
    arm's points (base, joints, tip) at q; without it the arm is drawn from the link lengths of a planar
    arm, or not at all (the tip, the reference and the signals still are). Returns the path."""
    from ._io import atomic_path

    rr = _rr()
    path = Path(path)
    if path.suffix.lower() != ".rrd":
        raise AdaptarmError(f"--rerun: {path.name}: a Rerun recording is written as .rrd")
    t = np.asarray(result.t, dtype=float)
    k = int(result.info.get("position_dims", result.signals["x"].shape[1]))
    arm = _arm_points(result, skeleton)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=None)
    times = [rr.TimeColumn("t", duration=t)]
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=".rrd") as tmp:
        rec.save(str(tmp))
        try:
            tip = _xyz(result.signals["x"][:, :k])
            target = _xyz(result.signals["x_d"][:, :k])
            rec.log("world/reference", rr.LineStrips3D([target], colors=[(40, 40, 40)]), static=True)
            rec.log("world/trace", rr.LineStrips3D([tip], colors=[(30, 90, 230)]), static=True)
            rec.send_columns("world/tip", indexes=times, columns=rr.Points3D.columns(positions=tip))
            rec.send_columns("world/target", indexes=times, columns=rr.Points3D.columns(positions=target))
            if arm is not None:
                rec.send_columns("world/arm", indexes=times, columns=rr.LineStrips3D.columns(strips=list(arm)))
            for name, values in _scalar_columns(result, k):
                rec.send_columns(f"signals/{name}", indexes=times, columns=rr.Scalars.columns(scalars=values))
            for ev in result.events:
                what = f"payload {ev['mass']:g} kg" if ev.get("type") == "payload" and "mass" in ev else \
                    str(ev.get("type", "event"))
                rec.set_time("t", duration=float(ev["t"]))
                rec.log("events", rr.TextLog(what))
        finally:
            rec.flush()
            rec.disconnect()
    return path


def _arm_points(result, skeleton):
    if skeleton is not None:
        return np.array([_xyz(np.asarray(skeleton(q), dtype=float)) for q in result.signals["q"]])
    from .animate import is_planar, joint_positions, link_lengths

    if is_planar(result):
        return _xyz(joint_positions(result.signals["q"], link_lengths(result)))
    return None


def _scalar_columns(result, k: int):
    """``(entity name, values)`` of every recorded signal that holds a number somewhere."""
    yield "error_norm", result.error_norm
    for name, values in sorted(result.signals.items()):
        v = np.asarray(values, dtype=float)
        if not np.any(np.isfinite(v)):
            continue
        if v.ndim == 1:
            yield name, v
        else:
            for i in range(v.shape[1]):
                yield f"{name}/{i}", v[:, i]
