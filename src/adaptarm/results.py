"""Simulation results: the container, tracking metrics, and saving/loading.

A :class:`SimulationResult` holds the recorded signals (one row per sample, see
:data:`adaptarm.signals.TABLE`), the final controller state, the run's status and the full
configuration it came from. It saves to a compressed ``.npz`` whose ``__meta__``
entry (JSON) marks it as an adaptarm result and embeds the config; :func:`load_result`
refuses files that are truncated or not ours with a one-line
:class:`~adaptarm.errors.ResultFileError`.

Matrix norms: ``Dx_norm`` etc. are Frobenius norms of the matrices; ``Gx_norm`` is the
Euclidean norm of the vector.
"""

from __future__ import annotations

import json
import math
import struct
import tokenize
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ._io import atomic_path, atomic_write
from .errors import ResultFileError
from .signals import SIGNALS, VECTORS
from .status import Status

__all__ = ["SimulationResult", "SIGNALS", "tracking_metrics", "load_result", "write_json", "FORMAT", "FORMAT_VERSION",
           "reference_waypoints"]

FORMAT = "adaptarm-result"
FORMAT_VERSION = 1



@dataclass
class SimulationResult:
    """Recorded run. Signals are attributes: ``res.t``, ``res.x``, ``res.tau`` … (see :data:`SIGNALS`)."""

    t: np.ndarray
    signals: dict
    final_state: np.ndarray
    status: str = "success"
    message: str = ""
    config: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def __getattr__(self, name):
        signals = self.__dict__.get("signals")
        if signals is not None and name in signals:
            return signals[name]
        raise AttributeError(name)

    @property
    def ok(self) -> bool:
        return self.status == Status.SUCCESS.label

    @property
    def error_norm(self) -> np.ndarray:
        """Euclidean task-*position* error per sample (m): the position coordinates of the task only
        (all of a planar or spatial position task; the first 2 of a planar pose, the first 3 of a
        spatial pose — orientation errors are in ``e``)."""
        k = int(self.info.get("position_dims", self.signals["x"].shape[1]))
        return np.linalg.norm(self.signals["x_d"][:, :k] - self.signals["x"][:, :k], axis=1)

    # ------------------------------------------------------------ files
    def save(self, path) -> Path:
        """Write to ``path`` (``.npz``) atomically: a partial file never replaces a good one."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "status": self.status,
            "message": self.message,
            "config": self.config,
            "events": self.events,
            "info": self.info,
            "signals": sorted(self.signals),
        }
        arrays = {f"signal.{k}": np.asarray(v) for k, v in self.signals.items()}
        with atomic_path(path, suffix=".tmp.npz") as tmp:
            np.savez_compressed(
                tmp, __meta__=np.array(json.dumps(meta, default=_json_default)), t=self.t,
                final_state=self.final_state, **arrays,
            )
        return path


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


#: Largest result file :func:`load_result` opens: the arrays' total size once decompressed, and the
#: metadata entry's. A 10 s run at 1 kHz of a 6-joint arm is about 10 MB; the limits leave room for
#: day-long runs while refusing a zip bomb before anything is decompressed.
MAX_RESULT_BYTES = 4 * 2**30
MAX_META_BYTES = 64 * 2**20



def _npz_entries(path: Path) -> set:
    """The entry names of an ``.npz``, each entry checked from its ``.npy`` header only (no data):
    numbers, not objects; no negative dimension; the declared sizes, summed, under the limits."""
    out = set()
    total = 0
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                raise ResultFileError(f"{path}: not an adaptarm results file (entry {info.filename[:60]!r})")
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                else:
                    shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            if dtype.hasobject:
                raise ResultFileError(f"{path}: entry {info.filename!r} holds Python objects, not numbers")
            if any(int(d) < 0 for d in shape):
                raise ResultFileError(f"{path}: entry {info.filename!r} declares a negative shape {tuple(shape)}")
            nbytes = math.prod(int(d) for d in shape) * dtype.itemsize  # Python ints: no overflow
            name = info.filename[:-4]
            if name == "__meta__" and nbytes > MAX_META_BYTES:
                raise ResultFileError(f"{path}: metadata entry of {nbytes} bytes exceeds {MAX_META_BYTES}")
            total += nbytes
            if total > MAX_RESULT_BYTES:
                raise ResultFileError(f"{path}: arrays would take more than {MAX_RESULT_BYTES} bytes decompressed"
                                      " (refused before reading)")
            out.add(name)
    return out


# ---------------------------------------------------------------- the metadata's schema
# The values the readers (figures, animations, metrics, warm starts) take from a result's metadata, typed;
# every other key is kept as it is (a newer writer's additions load). Numbers are strict: "4" is not 4.
_Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
_Limit = Optional[Annotated[float, Field(strict=True)]]  # a limit may be infinite (written as Infinity) or null


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class _EventMeta(_Open):
    t: _Finite
    type: Annotated[str, Field(strict=True)] = "event"
    mass: Optional[_Finite] = None


class _JointLimitsMeta(_Open):
    lower: list[_Limit]
    upper: list[_Limit]
    names: Optional[list[Annotated[str, Field(strict=True)]]] = None


class _InfoMeta(_Open):
    position_dims: Optional[Annotated[int, Field(strict=True, ge=1, le=6)]] = None
    torque_limits: Optional[list[_Limit]] = None
    joint_limits: Optional[_JointLimitsMeta] = None


class _MetaValues(BaseModel):
    events: list[_EventMeta]
    info: _InfoMeta


def _where(loc) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _check_values(path: Path, meta: dict) -> None:
    """The metadata's values against :class:`_MetaValues`; the first problem named by its place
    (``events[0].t``, ``info.position_dims``) in one line."""
    try:
        _MetaValues.model_validate({"events": meta["events"], "info": meta.get("info", {})})
    except ValidationError as exc:
        err = exc.errors()[0]
        got = err.get("input")
        shown = repr(got)[:60] if not isinstance(got, (dict, list)) else type(got).__name__
        if err["type"] == "missing":
            raise ResultFileError(f"{path}: metadata field {_where(err['loc'])!r} is missing") from None
        msg = "should be a mapping" if err["type"] in ("model_type", "dict_type") else err["msg"]
        msg = msg[0].lower() + msg[1:]
        raise ResultFileError(f"{path}: metadata field {_where(err['loc'])!r}: {msg}, got {shown}") from None


def _check_meta(path: Path, meta) -> dict:
    if not isinstance(meta, dict):
        raise ResultFileError(f"{path}: metadata is a {type(meta).__name__}, not a mapping")
    if meta.get("format") != FORMAT:
        raise ResultFileError(f"{path}: not an adaptarm results file")
    if meta.get("version") != FORMAT_VERSION:
        raise ResultFileError(f"{path}: results format version {meta.get('version')} is not supported")
    kinds = {"status": str, "message": str, "config": dict, "events": list, "info": dict, "signals": list}
    for key, kind in kinds.items():
        if key == "info" and key not in meta:
            continue
        if not isinstance(meta.get(key), kind):
            raise ResultFileError(f"{path}: metadata field {key!r} is missing or not a {kind.__name__}")
    if not all(isinstance(k, str) for k in meta["signals"]):
        raise ResultFileError(f"{path}: metadata field 'signals' must list signal names")
    absent = [k for k in SIGNALS if k not in meta["signals"]]
    if absent:
        raise ResultFileError(f"{path}: signal {absent[0]!r} is missing")
    _check_values(path, meta)
    return meta


def load_result(path) -> SimulationResult:
    """Read a result written by :meth:`SimulationResult.save`.

    Every entry is checked before use — sizes (from the array headers, before decompressing),
    metadata types, and the shapes of the time base, the final state and each signal — so a
    damaged, hostile or foreign file is a one-line :class:`~adaptarm.errors.ResultFileError`.
    """
    from ._io import check_user_file
    from .errors import ConfigError

    path = Path(path)
    try:
        check_user_file(path, "results", MAX_RESULT_BYTES)
    except ConfigError as exc:
        raise ResultFileError(exc.message) from None
    try:
        entries = _npz_entries(path)
        if "__meta__" not in entries:
            raise ResultFileError(f"{path}: not an adaptarm results file (no metadata)")
        with np.load(path, allow_pickle=False) as z:
            meta = _check_meta(path, json.loads(str(z["__meta__"])))
            missing = [k for k in ("t", "final_state", *(f"signal.{k}" for k in meta["signals"])) if k not in entries]
            if missing:
                raise ResultFileError(f"{path}: entry {missing[0]!r} is listed but missing")
            signals = {k: z[f"signal.{k}"] for k in meta["signals"]}
            t = z["t"]
            final_state = z["final_state"]
    except ResultFileError:
        raise
    except (zipfile.BadZipFile, EOFError, ValueError, KeyError, OSError, json.JSONDecodeError, RecursionError,
            zlib.error, NotImplementedError, struct.error, TypeError, SyntaxError, tokenize.TokenError, IndexError,
            OverflowError) as exc:  # damaged compressed data, an unsupported compression method, a broken
        # array header (numpy parses it as a Python literal) or header field: all a damaged file
        raise ResultFileError(f"{path}: unreadable or truncated results file ({type(exc).__name__})") from None
    if t.ndim != 1 or not np.issubdtype(t.dtype, np.number):
        raise ResultFileError(f"{path}: time base 't' has shape {t.shape}, expected one dimension")
    if not np.all(np.isfinite(t)):
        raise ResultFileError(f"{path}: time base 't' holds a non-finite time at sample {int(np.argmin(np.isfinite(t)))}")
    if t.size > 1 and np.any(np.diff(t) < 0):
        raise ResultFileError(f"{path}: time base 't' goes back in time at sample {int(np.argmax(np.diff(t) < 0)) + 1}")
    if final_state.ndim != 1:
        raise ResultFileError(f"{path}: 'final_state' has shape {final_state.shape}, expected one dimension")
    for k, v in signals.items():
        if v.ndim == 0 or v.shape[0] != t.shape[0]:
            raise ResultFileError(f"{path}: signal {k!r} has shape {v.shape}, expected {t.shape[0]} samples")
        if k in VECTORS and v.ndim != 2:
            raise ResultFileError(f"{path}: signal {k!r} has shape {v.shape}, expected (samples, components)")
    if signals["qd"].shape[1:] != signals["q"].shape[1:]:  # both are required signals (_check_meta)
        raise ResultFileError(f"{path}: signals 'q' and 'qd' have different widths")
    return SimulationResult(
        t=t, signals=signals, final_state=final_state, status=meta["status"], message=meta["message"],
        config=meta["config"], events=meta["events"], info=meta.get("info", {}),
    )


# ---------------------------------------------------------------- metrics


def window_key(a: float, b: float) -> str:
    """The metrics key of the window [a, b]: ``rms_error_4_10``, ``rms_error_0p5_1`` (``tracking_metrics``)."""
    return f"rms_error_{_fmt(a)}_{_fmt(b)}"


def _fmt(v: float) -> str:
    return f"{v:g}".replace(".", "p").replace("-", "m")


def tracking_metrics(result: SimulationResult, windows=((0.0, 4.0), (4.0, 10.0))) -> dict:
    """Tracking metrics of a run (errors are Euclidean task-position errors in metres).

    * ``rms_error``, ``max_error``, ``final_error``, ``max_error_after_1s`` (samples t ≥ 1 s);
    * ``rms_error_A_B`` per window: samples with A ≤ t < B, or A ≤ t ≤ B when B is the
      final time (so 0–4 excludes t = 4, 4–10 includes t = 10);
    * ``gx_final_relative_error`` = | ‖Ĝ_x‖ − ‖G_x‖ | / ‖G_x‖ at the last sample;
    * ``max_torque`` (max |τ_i| per joint), ``rms_torque`` per joint;
    * with ``controller.constraints`` (the ``bound`` signal): ``bound_violations``, the samples where
      some constrained axis has |e_i| ≥ its bound, ``bound_peak`` = max |e_i|/bound_i (< 1:
      inside throughout) and ``bound_peak_axis``;
    * for an arm with joint limits: ``joint_limit_violations``, ``joint_margin_min``, ``joint_margin_joint``;
    * ``status``, ``message``, ``t_final`` (time reached), ``n_samples``.
    """
    t = result.t
    err = result.error_norm
    tau = result.signals["tau"]

    def rms(mask):
        return float(np.sqrt(np.mean(err[mask] ** 2))) if np.any(mask) else float("nan")

    out = {
        "status": result.status,
        "message": result.message,
        "t_final": float(t[-1]) if t.size else 0.0,
        "n_samples": int(t.size),
        "rms_error": rms(np.ones_like(t, dtype=bool)),
        "max_error": float(err.max()) if err.size else float("nan"),
        "max_error_after_1s": float(err[t >= 1.0].max()) if np.any(t >= 1.0) else float("nan"),
        "final_error": float(err[-1]) if err.size else float("nan"),
    }
    t_end = float(t[-1]) if t.size else 0.0
    for a, b in windows:
        mask = (t >= a) & ((t < b) | ((b >= t_end - 1e-12) & (t <= b + 1e-12)))
        if a >= t_end - 1e-12:  # a window that starts at or after the last sample holds no time of the run
            mask = np.zeros_like(t, dtype=bool)
        out[window_key(a, b)] = rms(mask)
    g = result.signals["Gx_norm"]
    gh = result.signals["Gx_hat_norm"]
    out["gx_final_relative_error"] = float(abs(gh[-1] - g[-1]) / g[-1]) if t.size and g[-1] > 0 else float("nan")
    out["max_torque"] = np.abs(tau).max(axis=0).tolist() if t.size else []
    out["rms_torque"] = np.sqrt(np.mean(tau**2, axis=0)).tolist() if t.size else []
    out["final_weight_norm"] = float(result.signals["weight_norm"][-1]) if t.size else float("nan")
    out.update(bound_metrics(result))
    out.update(joint_limit_metrics(result))
    return out


def joint_limit_metrics(result: SimulationResult) -> dict:
    """``joint_limit_violations`` (samples where some joint is outside the robot file's limits),
    ``joint_margin_min`` (the closest any joint came to a limit, negative outside) and its joint's index
    ``joint_margin_joint``, from ``info["joint_limits"]``; ``{}`` for an arm without limits."""
    jl = result.info.get("joint_limits")
    q = result.signals.get("q")
    if not jl or q is None or not q.size:
        return {}
    lo = np.array([-np.inf if v is None else v for v in jl["lower"]], dtype=float)
    hi = np.array([np.inf if v is None else v for v in jl["upper"]], dtype=float)
    dist = np.minimum(q - lo, hi - q)
    closest = np.min(dist, axis=0)
    j = int(np.argmin(closest))
    return {"joint_limit_violations": int(np.count_nonzero(np.any(dist < 0.0, axis=1))),
            "joint_margin_min": float(closest[j]), "joint_margin_joint": j}


def bound_metrics(result: SimulationResult) -> dict:
    """``bound_violations``, ``bound_peak``, ``bound_peak_axis`` of a run with a task-error bound (the
    ``bound`` signal, :mod:`adaptarm.controllers.constraints`); ``{}`` without one."""
    b = result.signals.get("bound")
    if b is None or not b.size or not np.any(np.isfinite(b)):
        return {}
    e = np.abs(result.signals["e"])
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(np.isfinite(b), e / b, 0.0)
    peak = np.nanmax(ratio, axis=0)
    return {"bound_violations": int(np.count_nonzero(np.any(ratio >= 1.0, axis=1))),
            "bound_peak": float(np.max(peak)), "bound_peak_axis": int(np.argmax(peak))}


def tracking_verdict(result: SimulationResult, position: float = 0.01, orientation: float = 0.05,
                     settle: float = 1.0) -> dict:
    """Whether a run tracked its reference: the rms task-position error (m) and, for a pose task,
    the rms orientation error (rad, the norm of the orientation rows of e) over ``t ≥ settle``,
    against the tolerances. ``tracking`` is ``"ok"``, ``"missed"`` or ``"n/a"`` (no sample after
    ``settle``); a run that ended early has only what it recorded."""
    t = result.t
    late = t >= settle
    out = {"tolerance_position": float(position), "tolerance_orientation": float(orientation),
           "settle_time": float(settle)}
    if not np.any(late):
        return {**out, "tracking": "n/a", "rms_position_after_settle": float("nan")}
    pos = float(np.sqrt(np.mean(result.error_norm[late] ** 2)))
    out["rms_position_after_settle"] = pos
    missed = []
    if not pos <= position:
        missed.append(f"{pos:.3g} m > {position:g} m")
    k = int(result.info.get("position_dims", result.signals["x"].shape[1]))
    e = result.signals["e"]
    if e.shape[1] > k:  # a pose task: its orientation rows
        ori = float(np.sqrt(np.mean(np.sum(e[late, k:] ** 2, axis=1))))
        out["rms_orientation_after_settle"] = ori
        if not ori <= orientation:
            missed.append(f"{ori:.3g} rad > {orientation:g} rad")
    out["tracking"] = "missed" if missed else "ok"
    out["tracking_detail"] = ", ".join(missed)
    return out


def json_safe(o):
    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    return o


def write_json(path, obj) -> Path:
    """Write strict JSON (non-finite numbers become ``null``) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def reference_waypoints(result: SimulationResult, k: int):
    """The first ``k`` coordinates of the waypoints the run's reference named, as recorded in
    ``info["reference"]["waypoints"]`` (a spline's), or None (none, or a malformed entry: drawn as
    nothing rather than refused, since the figures are a courtesy)."""
    ref = result.info.get("reference")
    pts = ref.get("waypoints") if isinstance(ref, dict) else None
    if pts is None:
        return None
    try:
        arr = np.asarray(pts, dtype=float)
    except (TypeError, ValueError):
        return None
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] < k or not np.all(np.isfinite(arr)):
        return None
    return arr[:, :k]
