"""One scenario on every plant: ``adaptarm plants CONFIG``.

The scenario (a URDF arm) runs unchanged on each plant kind that can take it, every one sampled at
``solver.control_dt`` under the same hold — the project's own model (RK4 sub-steps), MuJoCo (RK4 at 1 ms), PyBullet (semi-implicit Euler at 1 ms),
Drake's discrete MultibodyPlant (semi-implicit Euler at 1 ms) and Drake's continuous one (error-controlled
RK3) — and each row reports:

* the tracking: rms position error overall and in each ``metrics.windows`` window, and the wall time (the
  first run of a compiled path includes its compilation);
* **the dynamics consistency** of the plant with the robot model the scenario was written for, measured
  where the run went: at ``states`` samples of the first row's recorded (q, q̇), the largest gap of the
  plant's joint-space inertia D(q) and of its bias C(q, q̇)q̇ + G(q) (relative to the largest entry of the
  model's); the own plant *is* the model (no gap to measure);
* **the closed loops' distance**: the largest gap of the tool position from the first row's over the run
  (a plant with the same integrator as another should be its twin to round-off).

A plant whose extra is not installed is a row that says which extra (the others still run).
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..errors import AdaptarmError, ConfigError, MissingExtraError
from ..results import tracking_metrics, window_key
from ..sim.kinds import plant_kind, plant_kinds
from .config import replace_fields
from .scenario import build_scenario, run_scenario

__all__ = ["PLANT_ROWS", "run_plants", "plants_table"]

#: row label: (config fields, integrator, ``{h}`` the physics step) of each row, in order. The own plant runs
#: sampled like the others (the same hold, its RK4 sub-steps at the physics step), so that the rows differ by
#: the plant alone
PLANT_ROWS = {
    "own": ({"solver.plant": "internal", "solver.mode": "sampled"}, "RK4, {h}"),
    "mujoco": ({"solver.plant": "mujoco"}, "RK4, {h}"),
    "pybullet": ({"solver.plant": "pybullet"}, "semi-implicit Euler, {h}"),
    "drake": ({"solver.plant": "drake", "solver.drake_time": "discrete"}, "semi-implicit Euler (discrete), {h}"),
    "drake-continuous": ({"solver.plant": "drake", "solver.drake_time": "continuous"},
                         "error-controlled RK3 (continuous), steps ≤ {h}"),
}


def _fields_for(fields: dict) -> dict:
    """A row's config fields: the other kinds' own fields cleared (each plant refuses another's) and the mode
    left to the kind's default."""
    plant = fields["solver.plant"]
    cleared = {f"solver.{f}": None for tag in plant_kinds() if tag != plant for f in plant_kind(tag).own_fields}
    return {"solver.mode": None, **cleared, **fields}  # a row's own mode (the own plant's) after the default


def _gap(plant, model, qs, qds) -> tuple[float, float]:
    """The largest relative gap of the plant's D(q) and C q̇ + G from the model's over the states."""
    gd = gh = 0.0
    for q, qd in zip(qs, qds):
        D = model.mass_matrix(q)
        h = model.coriolis_matrix(q, qd) @ qd + model.gravity(q)
        gd = max(gd, float(np.abs(plant.mass_matrix(q) - D).max() / np.abs(D).max()))
        gh = max(gh, float(np.abs(plant.bias(q, qd) - h).max() / max(np.abs(h).max(), 1e-12)))
    return gd, gh


def _built_plant(cfg, scn):
    """The plant kind's own plant for the consistency check, with the scenario's payload (no events)."""
    kind = plant_kind(cfg.solver.plant)
    return kind.build(cfg.solver, scn.plant, None) if kind.build is not None else None


def run_plants(cfg, rows=None, *, states: int = 10, progress=None) -> list[dict]:
    """Run ``cfg`` on each plant of ``rows`` (labels of :data:`PLANT_ROWS`; default all) and measure each (module
    docstring). Returns one dict per row: ``plant``, ``integrator``, ``status``, ``rms_error``, the window rms,
    ``seconds``, ``gap_D``, ``gap_bias``, ``gap_tool`` (NaN where not measured), or ``skipped`` with the reason."""
    rows = list(PLANT_ROWS) if rows is None else list(rows)
    unknown = [r for r in rows if r not in PLANT_ROWS]
    if unknown:
        raise ConfigError("--plants", f"unknown plant {unknown[0]!r}; known: {', '.join(PLANT_ROWS)}")
    if cfg.robot.model not in ("urdf", "planar"):
        raise ConfigError("robot.model", "the plant table takes a URDF or planar arm (robot.model = \"urdf\" or"
                          f" \"planar\"), not {cfg.robot.model!r}: every plant builds from the arm's URDF")
    out, first = [], None
    for label in rows:
        fields, integrator = PLANT_ROWS[label]
        h = cfg.solver.physics_dt if cfg.solver.physics_dt is not None else 1e-3
        fields = {**fields, "solver.physics_dt": h}
        row = {"plant": label, "integrator": integrator.format(h=f"{h * 1e3:g} ms")}
        try:
            c = replace_fields(cfg, _fields_for(fields))
            scn = build_scenario(c)
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the margins' warnings are the same on every row
                res = run_scenario(scn, progress=progress(f"{cfg.name} [{label}]") if progress else None)
            row["seconds"] = time.perf_counter() - t0
        except MissingExtraError as exc:
            out.append({**row, "skipped": str(exc)})
            continue
        m = tracking_metrics(res, c.metrics.windows)
        row.update({k: v for k, v in m.items() if k.startswith("rms_error") or k == "status"})
        if first is None:
            first = res
        n = min(len(first.t), len(res.t))
        same_grid = n > 0 and np.allclose(first.t[:n], res.t[:n], atol=1e-9)
        row["gap_tool"] = float(np.abs(first.x[:n, :3] - res.x[:n, :3]).max()) if same_grid else float("nan")
        row["gap_D"] = row["gap_bias"] = float("nan")
        plant = _built_plant(c, scn)
        if plant is not None and hasattr(plant, "mass_matrix"):
            idx = np.linspace(0, len(first.t) - 1, states).astype(int)
            try:
                row["gap_D"], row["gap_bias"] = _gap(plant, scn.plant, first.q[idx], first.qd[idx])
            finally:
                close = getattr(plant, "close", None)
                if callable(close):
                    close()
        out.append(row)
    return out


def _cell(v, fmt: str, scale: float = 1.0) -> str:
    return "—" if v is None or not np.isfinite(v) else format(v * scale, fmt)


def plants_table(rows: list[dict], windows) -> str:
    """The rows as a Markdown table (errors in mm, gaps relative)."""
    wins = [window_key(a, b) for a, b in windows]
    head = ["plant", "integrator", "rms error", *[f"rms {a:g}–{b:g} s" for a, b in windows],
            "D(q) gap", "Cq̇ + G gap", "tool vs first", "wall time"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if "skipped" in r:
            lines.append(f"| {r['plant']} | {r['integrator']} | not run: {r['skipped']} |" + " |" * (len(head) - 3))
            continue
        own = r["plant"] == "own"
        cells = [r["plant"], r["integrator"], _cell(r.get("rms_error"), ".2f", 1e3) + " mm",
                 *[_cell(r.get(w), ".2f", 1e3) + " mm" for w in wins],
                 "the model" if own else _cell(r["gap_D"], ".1e"), "the model" if own else _cell(r["gap_bias"], ".1e"),
                 _cell(r["gap_tool"], ".2g", 1e3) + " mm", f"{r['seconds']:.1f} s"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def check_rows_ran(rows: list[dict]) -> None:
    """An error when no row ran (every plant's extra missing)."""
    if rows and all("skipped" in r for r in rows):
        raise AdaptarmError(f"no plant could run: {rows[0]['skipped']}")
