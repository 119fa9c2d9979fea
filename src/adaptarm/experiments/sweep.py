"""Parameter sweeps over any scenario config field: grid, seeded random or Latin-hypercube samples.

A sweep file names a base scenario and the fields to vary::

    name = "ge1997_gains"
    base = "ge1997_case2.toml"          # relative to the sweep file
    [sampling]
    method = "lhs"                      # "grid", "random" or "lhs"
    samples = 1000
    seed = 0
    [[parameters]]
    field = "controller.K"              # dotted path into the scenario config
    low = 2.0
    high = 40.0
    log = true
    [[parameters]]
    field = "controller.networks.G.sigma2"
    values = [1.0, 10.0]                # a grid axis (grid sampling only)

Each run is identified by a hash of its values and written atomically to
``DIR/runs/<id>.json`` (values, status, message, metrics), so a sweep killed and started again
with the same command skips what is done and loses nothing. A run whose config is invalid,
that diverges or that raises is recorded with its status and message; the sweep goes on. At
the end ``DIR/results.csv`` (and ``results.parquet`` when pandas with a Parquet engine is
installed) hold one row per run with the swept values and every scalar metric, and figures
of a metric against one or two swept fields are drawn.

Runs execute in local worker processes by default, or on a Dask cluster
(``scheduler="tcp://…"``; extra ``distributed``).
"""

from __future__ import annotations

import copy
import csv
import hashlib
import json
import math
import os
import traceback
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator
from scipy.stats import qmc

from ..errors import ConfigError, MissingExtraError
from .config import _Strict, load_config, parse_config, read_toml, validate

__all__ = ["SweepConfig", "load_sweep", "sweep_points", "run_sweep"]


class ParameterConfig(_Strict):
    field: Annotated[str, Field(min_length=1)]
    values: list | None = None
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False

    @model_validator(mode="after")
    def _spec(self):
        if self.values is None and (self.low is None or self.high is None):
            raise ValueError("give either 'values' or both 'low' and 'high'")
        if self.values is not None and len(self.values) == 0:
            raise ValueError("'values' is empty")
        if self.low is not None and self.high is not None:
            if self.high < self.low:
                raise ValueError("'high' must be >= 'low'")
            if self.log and self.low <= 0:
                raise ValueError("log sampling needs low > 0")
        return self


class SamplingConfig(_Strict):
    method: Literal["grid", "random", "lhs"] = "grid"
    samples: Annotated[int, Field(ge=1)] | None = None
    seed: int = 0


class PlotConfig(_Strict):
    metric: str = "rms_error"
    fields: Annotated[list[str], Field(min_length=1, max_length=2)]


class SweepConfig(_Strict):
    name: Annotated[str, Field(min_length=1)]
    base: str
    sampling: SamplingConfig = SamplingConfig()
    parameters: Annotated[list[ParameterConfig], Field(min_length=1)]
    plots: list[PlotConfig] = []


def load_sweep(path) -> tuple[SweepConfig, dict]:
    """Read a sweep file; returns it with the base scenario as a plain (validated) mapping."""
    path = Path(path)
    data = read_toml(path, "sweep")
    cfg = validate(SweepConfig, data)
    base_path = (path.parent / cfg.base) if not Path(cfg.base).is_absolute() else Path(cfg.base)
    base = load_config(base_path).model_dump(mode="json")
    if cfg.sampling.method == "grid":
        for i, p in enumerate(cfg.parameters):
            if p.values is None:
                raise ConfigError(f"parameters.{i}.values", "grid sampling needs a list of values for every field")
    elif cfg.sampling.samples is None:
        raise ConfigError("sampling.samples", f"{cfg.sampling.method} sampling needs a number of samples")
    for i, p in enumerate(cfg.parameters):
        _check_path(base, p.field, f"parameters.{i}.field")
    for i, pl in enumerate(cfg.plots):
        for f in pl.fields:
            if f not in {p.field for p in cfg.parameters}:
                raise ConfigError(f"plots.{i}.fields", f"{f!r} is not a swept field")
    return cfg, base


def _split(field: str):
    return [int(p) if p.isdigit() else p for p in field.split(".")]


def _check_path(base: dict, field: str, where: str):
    node = base
    parts = _split(field)
    for i, p in enumerate(parts):
        if isinstance(node, dict) and p in node:
            node = node[p]
        elif isinstance(node, list) and isinstance(p, int) and p < len(node):
            node = node[p]
        elif isinstance(node, dict) and i == len(parts) - 1:
            return  # a new key of an existing table: the schema decides when the run is built
        else:
            raise ConfigError(where, f"{field!r} does not name a field of the base scenario")


def _set(cfg: dict, field: str, value):
    parts = _split(field)
    node = cfg
    for p in parts[:-1]:
        node = node[p]
    node[parts[-1]] = value


def sweep_points(cfg: SweepConfig) -> list[dict]:
    """The list of parameter assignments ``{field: value}`` of a sweep, in a fixed order."""
    params = cfg.parameters
    if cfg.sampling.method == "grid":
        grids = np.meshgrid(*[np.arange(len(p.values)) for p in params], indexing="ij")
        idx = np.stack([g.ravel() for g in grids], axis=1)
        return [{p.field: p.values[int(i)] for p, i in zip(params, row)} for row in idx]
    n = cfg.sampling.samples
    d = len(params)
    if cfg.sampling.method == "lhs":
        u = qmc.LatinHypercube(d=d, seed=cfg.sampling.seed).random(n)
    else:
        u = np.random.default_rng(cfg.sampling.seed).random((n, d))
    points = []
    for row in u:
        point = {}
        for p, ui in zip(params, row):
            if p.values is not None:  # a categorical axis: pick one of the values
                point[p.field] = p.values[min(int(ui * len(p.values)), len(p.values) - 1)]
                continue
            v = math.exp(math.log(p.low) + ui * (math.log(p.high) - math.log(p.low))) if p.log else p.low + ui * (p.high - p.low)
            point[p.field] = int(round(v)) if p.integer else float(v)
        points.append(point)
    return points


def run_id(point: dict) -> str:
    return hashlib.sha1(json.dumps(point, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _atomic_json(path: Path, obj):
    from ..results import _clean

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_clean(obj), allow_nan=False))
    os.replace(tmp, path)


def run_point(base: dict, point: dict, runs_dir: str) -> dict:
    """Run one sweep point and write its record atomically; never raises for a bad run."""
    from ..results import tracking_metrics
    from .scenario import build_scenario, run_scenario

    rid = run_id(point)
    record = {"id": rid, "values": point, "status": "success", "message": "", "metrics": {}}
    try:
        cfg_dict = copy.deepcopy(base)
        for f, v in point.items():
            _set(cfg_dict, f, v)
        cfg = parse_config(cfg_dict)
        res = run_scenario(build_scenario(cfg))
        m = tracking_metrics(res, cfg.metrics.windows)
        record["status"], record["message"] = res.status, res.message
        record["metrics"] = m
        record["wall_s"] = res.info.get("wall_s")
    except ConfigError as exc:
        record["status"], record["message"] = "invalid", str(exc)
    except Exception as exc:  # a crash in one run must not stop the sweep; keep its message
        record["status"] = "error"
        record["message"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        record["traceback"] = traceback.format_exc(limit=5)
    _atomic_json(Path(runs_dir) / f"{rid}.json", record)
    return record


def _flatten_metrics(m: dict) -> dict:
    out = {}
    for k, v in m.items():
        if isinstance(v, list):
            for i, vi in enumerate(v):
                out[f"{k}_{i + 1}"] = vi
        elif k not in ("status", "message"):
            out[k] = v
    return out


def write_table(out_dir: Path, cfg: SweepConfig, records: list[dict]) -> list[Path]:
    fields = [p.field for p in cfg.parameters]
    rows = []
    metric_keys: list[str] = []
    for r in records:
        flat = _flatten_metrics(r.get("metrics", {}))
        for k in flat:
            if k not in metric_keys:
                metric_keys.append(k)
        rows.append({"id": r["id"], **{f: r["values"].get(f) for f in fields}, "status": r["status"],
                     "message": r["message"], **flat})
    header = ["id", *fields, "status", "message", *metric_keys]
    written = []
    path = out_dir / "results.csv"
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=header)
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in header})
    os.replace(tmp, path)
    written.append(path)
    try:
        import pandas as pd

        df = pd.DataFrame(rows, columns=header)
        df.to_parquet(out_dir / "results.parquet", index=False)
        written.append(out_dir / "results.parquet")
    except Exception:  # pandas or a Parquet engine missing: CSV only (documented)
        pass
    return written


def sweep_figures(out_dir: Path, cfg: SweepConfig, records: list[dict]) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    made = []
    ok = [r for r in records if r["status"] == "success"]
    for i, pl in enumerate(cfg.plots):
        vals = [(r["values"], r["metrics"].get(pl.metric)) for r in ok if isinstance(r["metrics"].get(pl.metric), (int, float))]
        if not vals:
            continue
        fig = Figure(figsize=(6.5, 4.5))
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        averaged = False
        if len(pl.fields) == 1:
            f = pl.fields[0]
            xs = np.array([float(v[f]) for v, _ in vals])
            ys = np.array([m for _, m in vals])
            order = np.argsort(xs)
            ux = np.unique(xs)
            if len(ux) < len(xs):  # other fields vary too: points plus the mean per value
                ax.plot(xs, ys, ".", color="0.6", ms=3, label="runs")
                ax.plot(ux, [ys[xs == u].mean() for u in ux], "C0-o", ms=3, label="mean")
                ax.legend()
            else:
                ax.plot(xs[order], ys[order], "C0-o", ms=3)
            ax.set_xlabel(f)
            ax.set_ylabel(pl.metric)
            if xs.min() > 0 and xs.max() / xs.min() > 20:
                ax.set_xscale("log")
        else:
            fx, fy = pl.fields
            xs = np.array([float(v[fx]) for v, _ in vals])
            ys = np.array([float(v[fy]) for v, _ in vals])
            zs = np.array([m for _, m in vals])
            ux, uy = np.unique(xs), np.unique(ys)
            cells = {}
            for x, y, z in zip(xs, ys, zs):
                cells.setdefault((x, y), []).append(z)
            averaged = False
            if len(cells) == len(ux) * len(uy):  # a full grid: heatmap
                Z = np.full((len(uy), len(ux)), np.nan)
                for (x, y), zl in cells.items():
                    Z[np.searchsorted(uy, y), np.searchsorted(ux, x)] = float(np.mean(zl))
                im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
                for (iy, ix), z in np.ndenumerate(Z):
                    ax.text(ix, iy, f"{z:.3g}", ha="center", va="center", fontsize=7, color="w")
                ax.set_xticks(range(len(ux)), [f"{u:g}" for u in ux])
                ax.set_yticks(range(len(uy)), [f"{u:g}" for u in uy])
                averaged = any(len(zl) > 1 for zl in cells.values())
            else:
                im = ax.scatter(xs, ys, c=zs, cmap="viridis", s=12)
            fig.colorbar(im, ax=ax, label=pl.metric)
            ax.set_xlabel(fx)
            ax.set_ylabel(fy)
        note = " (mean over the other swept fields)" if len(pl.fields) == 2 and averaged else ""
        ax.set_title(f"{cfg.name}: {pl.metric}{note}", fontsize=10)
        fig.tight_layout()
        p = out_dir / f"plot_{i + 1}_{pl.metric}_vs_{'_'.join(f.split('.')[-1] for f in pl.fields)}.png"
        fig.savefig(p, dpi=110)
        made.append(p)
    return made


def run_sweep(cfg: SweepConfig, base: dict, out_dir, *, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True) -> dict:
    """Run (or resume) a sweep into ``out_dir``; returns a summary."""
    out = Path(out_dir)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    points = sweep_points(cfg)
    ids = [run_id(p) for p in points]
    done = {}
    for rid in set(ids):
        f = runs_dir / f"{rid}.json"
        if f.is_file():
            try:
                done[rid] = json.loads(f.read_text())
            except (json.JSONDecodeError, OSError):
                pass  # a damaged record is run again
    todo = [(rid, p) for rid, p in zip(ids, points) if rid not in done]
    todo = list({rid: p for rid, p in todo}.items())
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(set(ids)), initial=len(done), desc=cfg.name, unit="run")
    import time

    t0 = time.perf_counter()
    if todo:
        if scheduler:
            try:
                from dask.distributed import Client, as_completed
            except ImportError:
                raise MissingExtraError("running a sweep on a Dask cluster", "distributed") from None
            with Client(scheduler) as client:
                futures = client.map(run_point, [base] * len(todo), [p for _, p in todo], [str(runs_dir)] * len(todo),
                                     pure=False)
                for fut in as_completed(futures):
                    rec = fut.result()
                    done[rec["id"]] = rec
                    if bar:
                        bar.update(1)
        else:
            from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed

            workers = workers or os.cpu_count() or 1
            if workers == 1:
                for rid, p in todo:
                    done[rid] = run_point(base, p, str(runs_dir))
                    if bar:
                        bar.update(1)
            else:
                with ProcessPoolExecutor(max_workers=workers) as pool:
                    futs = [pool.submit(run_point, base, p, str(runs_dir)) for _, p in todo]
                    for fut in cf_completed(futs):
                        rec = fut.result()
                        done[rec["id"]] = rec
                        if bar:
                            bar.update(1)
    if bar:
        bar.close()
    wall = time.perf_counter() - t0
    records = [done[rid] for rid in dict.fromkeys(ids)]
    tables = write_table(out, cfg, records)
    figs = sweep_figures(out, cfg, records)
    statuses: dict[str, int] = {}
    for r in records:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    summary = {"name": cfg.name, "runs": len(records), "ran_now": len(todo), "statuses": statuses, "wall_s": wall,
               "tables": [str(p) for p in tables], "figures": [str(p) for p in figs]}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
