"""Several controllers on one scenario: ``adaptarm compare``.

A comparison file names a base scenario and the controllers to run on it::

    name = "compare_ge1997"
    base = "ge1997_case2.toml"        # relative to this file
    [controllers.paper_adaptive]      # a controller table, as in a scenario (empty: the base's)
    [controllers.pd]
    type = "pd"
    K = 10.0
    Lambda = 5.0

Every controller sees the same plant, reference, events, faults and solver. Written to the output
directory: ``comparison.csv`` (one row per controller: status, rms and max error, error after the
first payload change, rms and peak torque, the learned model's error over the last 2 s —
``model_error_D``/``_C``/``_G`` and ``_Cv`` the Coriolis force Ĉ_x ẋ, NaN for a controller without a learned
model, and the first payload event's estimate ``payload_estimate`` with ``payload_settle_s``), ``comparison.json``, each run as ``NAME.npz``, and
overlay figures of the tracking error, the torque and the end-effector path.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import AfterValidator, Field, TypeAdapter, ValidationError

from .._io import atomic_path, write_figure
from ..errors import ConfigError
from ..learning import MODEL_PARTS
from ..results import SimulationResult, tracking_metrics, write_json
from .config import (
    AnyController,
    PathText,
    SafeName,
    StrictModel,
    format_validation_error,
    load_config,
    parse_config,
    read_toml,
    resolve_paths,
    validate,
)
from .scenario import build_scenario, run_scenario

__all__ = ["load_comparison", "run_comparison", "comparison_row"]


_FILE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")


def _file_name(v: str) -> str:
    """Controller names become file names (``NAME.npz``): refuse separators, ``..`` and the like."""
    if not _FILE_NAME.fullmatch(v) or ".." in v:
        raise ValueError(f"controller name {v[:80]!r} must be 1–64 letters, digits and _ . + - (starting with a letter"
                         " or digit, no '..'): it names the run's file")
    return v


ControllerName = Annotated[str, AfterValidator(_file_name)]


class CompareConfig(StrictModel):
    """A comparison file: one base scenario, several controllers run on it."""

    name: SafeName
    """The comparison's name (1–128 printable characters)."""
    base: PathText
    """The base scenario file, relative to the comparison file."""
    controllers: Annotated[dict[ControllerName, dict], Field(min_length=1)]
    """One [controllers.NAME] table per run, each a controller table of the scenario reference (an empty table: the base's controller). NAME names the run's file: 1–64 of A–Z a–z 0–9 _ . + -."""


def load_comparison(path):
    """Read a comparison file; returns ``(name, base scenario mapping, {controller name: controller mapping})``."""
    path = Path(path)
    data = resolve_paths(read_toml(path, "comparison"), path.parent.resolve(), CompareConfig)
    cfg = validate(CompareConfig, data)
    base_path = Path(cfg.base)  # relative to the comparison file (resolve_paths)
    base = load_config(base_path).model_dump(mode="json")
    adapter = TypeAdapter(AnyController)
    controllers = {}
    for name, table in cfg.controllers.items():
        if not table:
            controllers[name] = base["controller"]
            continue
        try:
            controllers[name] = adapter.validate_python(table).model_dump(mode="json")
        except ValidationError as exc:
            err = format_validation_error(exc)
            raise ConfigError(f"controllers.{name}.{err.field}".rstrip("."), err.message) from None
    return cfg.name, base, controllers


def comparison_row(name: str, kind: str, res: SimulationResult, windows) -> dict:
    m = tracking_metrics(res, windows)
    err = res.error_norm
    t = res.t
    t_ev = res.events[0]["t"] if res.events else None
    after = t >= t_ev if t_ev is not None else np.zeros_like(t, dtype=bool)
    tau = res.tau
    return {
        "controller": name, "type": kind, "status": res.status, "message": res.message,
        "rms_error": m["rms_error"], "max_error": m["max_error"], "max_error_after_1s": m["max_error_after_1s"],
        "final_error": m["final_error"],
        "rms_error_after_change": float(np.sqrt(np.mean(err[after] ** 2))) if np.any(after) else float("nan"),
        "max_error_after_change": float(err[after].max()) if np.any(after) else float("nan"),
        "rms_torque": float(np.sqrt(np.mean(np.sum(tau**2, axis=1)))) if t.size else float("nan"),
        "peak_torque": float(np.abs(tau).max()) if t.size else float("nan"),
        "t_reached": float(t[-1]) if t.size else 0.0,
        # the learned model's error over the last 2 s (adaptarm.learning); NaN for a controller without networks
        **{f"model_error_{k}": float((res.info.get("learned") or {}).get("model_error_last_2s", {}).get(k, float("nan")))
           for k in MODEL_PARTS},
        # the first payload event's estimate from the learned model and its settling time (NaN: none, or never)
        **_payload_columns((res.info.get("learned") or {}).get("payload_estimate") or []),
    }


def _payload_columns(estimates) -> dict:
    first = estimates[0] if estimates else {}
    return {"payload_estimate": float(first.get("estimate", float("nan"))),
            "payload_settle_s": float(first.get("settle_s", float("nan")))}


def _figures(out: Path, runs: dict) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..plots import error_lines

    made = []
    fig = Figure(figsize=(8, 6.5))
    FigureCanvasAgg(fig)
    a1, a2 = fig.subplots(2, 1, sharex=True)
    error_lines(a1, runs)
    for i, (name, res) in enumerate(runs.items()):
        a2.plot(res.t, np.linalg.norm(res.tau, axis=1), f"C{i}", lw=1, label=name)
    for ev in next(iter(runs.values())).events:
        a2.axvline(ev["t"], color="0.6", ls=":", lw=0.8)
    a2.set_ylabel("‖τ‖ (N·m)")
    a2.set_xlabel("time (s)")
    a1.legend(fontsize=8, ncol=2)
    fig.suptitle("Tracking error and torque, all controllers")
    fig.tight_layout()
    p = write_figure(fig, out / "compare_error_torque.png")
    made.append(p)
    fig = Figure(figsize=(6, 6))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    first = next(iter(runs.values()))
    ax.plot(first.x_d[:, 0], first.x_d[:, 1], "k--", lw=1, label="desired")
    for i, (name, res) in enumerate(runs.items()):
        ax.plot(res.x[:, 0], res.x[:, 1], f"C{i}", lw=0.8, label=name)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x₁ (m)")
    ax.set_ylabel("x₂ (m)")
    ax.legend(fontsize=8)
    ax.set_title("End-effector path")
    fig.tight_layout()
    p = write_figure(fig, out / "compare_path.png")
    made.append(p)
    return made


def run_comparison(name: str, base: dict, controllers: dict, out_dir, progress=None) -> list[dict]:
    """Run every controller on the base scenario; write the table, the runs and the figures."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows, runs = [], {}
    # build (and so validate) every controller before running any
    built = {}
    for cname, ctable in controllers.items():
        try:
            _file_name(cname)
        except ValueError as exc:
            raise ConfigError(f"controllers.{cname[:80]}", str(exc)) from None
        cfg = parse_config(dict(base, controller=ctable, name=f"{name}:{cname}"[:128]))
        try:
            built[cname] = (cfg, build_scenario(cfg))
        except ConfigError as exc:
            raise ConfigError(f"controllers.{cname}.{exc.field}".rstrip("."), exc.message) from None
    for cname, ctable in controllers.items():
        cfg, scn = built[cname]
        res = run_scenario(scn, progress=progress(cname) if progress else None)
        res.save(out / f"{cname}.npz")
        runs[cname] = res
        rows.append(comparison_row(cname, ctable.get("type", "ge1997"), res, cfg.metrics.windows))
    header = list(rows[0])
    with atomic_path(out / "comparison.csv") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=header)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    write_json(out / "comparison.json", {"name": name, "rows": rows})
    _figures(out, runs)
    return rows
