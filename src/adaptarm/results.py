"""Simulation results: the container, tracking metrics, and saving/loading.

A :class:`SimulationResult` holds the recorded signals (one row per sample, see
:data:`SIGNALS`), the final controller state, the run's status and the full
configuration it came from. It saves to a compressed ``.npz`` whose ``__meta__``
entry (JSON) marks it as an adaptarm result and embeds the config; :func:`load_result`
refuses files that are truncated or not ours with a one-line
:class:`~adaptarm.errors.ResultFileError`.

Matrix norms: ``Dx_norm`` etc. are Frobenius norms of the matrices; ``Gx_norm`` is the
Euclidean norm of the vector.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ResultFileError

__all__ = ["SimulationResult", "SIGNALS", "tracking_metrics", "load_result", "write_json", "FORMAT", "FORMAT_VERSION"]

FORMAT = "adaptarm-result"
FORMAT_VERSION = 1

SIGNALS = {
    "q": "joint positions (rad)",
    "qd": "joint velocities (rad/s)",
    "x": "task position from the plant's kinematics",
    "xdot": "task velocity J q̇ from the plant's kinematics",
    "x_d": "desired task position",
    "xdot_d": "desired task velocity",
    "tau": "joint torques applied",
    "Fx": "task-space force commanded (eq. 5.4)",
    "r": "filtered error r (eq. 5.3), controller's view",
    "e": "task position error x_d - x (eq. 5.1), true",
    "Dx_norm": "Frobenius norm of the plant's D_x (eq. 4.3)",
    "Dx_hat_norm": "Frobenius norm of the network estimate D̂_x",
    "Cx_norm": "Frobenius norm of the plant's C_x (eq. 4.4)",
    "Cx_hat_norm": "Frobenius norm of Ĉ_x",
    "Gx_norm": "Euclidean norm of the plant's G_x (eq. 4.5)",
    "Gx_hat_norm": "Euclidean norm of Ĝ_x",
    "Gx": "plant's G_x (eq. 4.5)",
    "Gx_hat": "network estimate Ĝ_x",
    "V_r": "r-part of the Lyapunov function, ½ rᵀ D_x r (eq. 5.9)",
    "V": "full Lyapunov function (5.9) when ideal weights are given, else NaN",
    "weight_norm": "Euclidean norm of the controller's weight vector",
    "payload": "payload mass carried by the plant (kg)",
    "cond_J": "condition number of the plant's Jacobian",
}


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
        return self.status == "success"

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
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
        os.close(fd)
        try:
            np.savez_compressed(
                tmp, __meta__=np.array(json.dumps(meta, default=_json_default)), t=self.t,
                final_state=self.final_state, **arrays,
            )
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return path


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def load_result(path) -> SimulationResult:
    """Read a result written by :meth:`SimulationResult.save`."""
    path = Path(path)
    if not path.is_file():
        raise ResultFileError(f"{path}: no such results file")
    try:
        with np.load(path, allow_pickle=False) as z:
            if "__meta__" not in z.files:
                raise ResultFileError(f"{path}: not an adaptarm results file (no metadata)")
            meta = json.loads(str(z["__meta__"]))
            if meta.get("format") != FORMAT:
                raise ResultFileError(f"{path}: not an adaptarm results file")
            if meta.get("version") != FORMAT_VERSION:
                raise ResultFileError(f"{path}: results format version {meta.get('version')} is not supported")
            signals = {k: z[f"signal.{k}"] for k in meta["signals"]}
            t = z["t"]
            final_state = z["final_state"]
    except ResultFileError:
        raise
    except (zipfile.BadZipFile, EOFError, ValueError, KeyError, OSError, json.JSONDecodeError) as exc:
        raise ResultFileError(f"{path}: unreadable or truncated results file ({type(exc).__name__})") from None
    if any(v.shape[0] != t.shape[0] for v in signals.values()):
        raise ResultFileError(f"{path}: signals and time base have different lengths")
    return SimulationResult(
        t=t, signals=signals, final_state=final_state, status=meta["status"], message=meta["message"],
        config=meta["config"], events=meta["events"], info=meta.get("info", {}),
    )


# ---------------------------------------------------------------- metrics


def _fmt(v: float) -> str:
    return f"{v:g}".replace(".", "p").replace("-", "m")


def tracking_metrics(result: SimulationResult, windows=((0.0, 4.0), (4.0, 10.0))) -> dict:
    """Tracking metrics of a run (errors are Euclidean task-position errors in metres).

    * ``rms_error``, ``max_error``, ``final_error``, ``max_error_after_1s`` (samples t ≥ 1 s);
    * ``rms_error_A_B`` per window: samples with A ≤ t < B, or A ≤ t ≤ B when B is the
      final time (so 0–4 excludes t = 4, 4–10 includes t = 10);
    * ``gx_final_relative_error`` = | ‖Ĝ_x‖ − ‖G_x‖ | / ‖G_x‖ at the last sample;
    * ``max_torque`` (max |τ_i| per joint), ``rms_torque`` per joint;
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
        out[f"rms_error_{_fmt(a)}_{_fmt(b)}"] = rms(mask)
    g = result.signals["Gx_norm"]
    gh = result.signals["Gx_hat_norm"]
    out["gx_final_relative_error"] = float(abs(gh[-1] - g[-1]) / g[-1]) if t.size and g[-1] > 0 else float("nan")
    out["max_torque"] = np.abs(tau).max(axis=0).tolist() if t.size else []
    out["rms_torque"] = np.sqrt(np.mean(tau**2, axis=0)).tolist() if t.size else []
    out["final_weight_norm"] = float(result.signals["weight_norm"][-1]) if t.size else float("nan")
    return out


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (float, np.floating)):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    return o


def write_json(path, obj) -> Path:
    """Write strict JSON (non-finite numbers become ``null``) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)
    return path
