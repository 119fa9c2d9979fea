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

Each run is identified by its content: a hash of the fully resolved scenario it runs (the base
with the point's values applied, every default filled in) and adaptarm's version. Its record is
written atomically to ``DIR/runs/<id>.json`` (values, status, message, metrics), so a sweep
killed and started again with the same command skips what is done and loses nothing, while a
changed base scenario (or another version of adaptarm) gives new ids and reruns — the summary
counts the earlier records it did not reuse. Records are never deleted: going back to an
earlier base reuses its runs.

One sweep at a time holds ``DIR`` (a lock file, released when the sweep ends or dies); a second
sweep into the same folder refuses, naming the holder. Ctrl-C cancels queued runs, stops
running ones, writes the table of what finished and exits with 130; worker processes end when
the sweep process dies, however it dies. A run whose config is invalid,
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
import io
import json
import math
import os
import signal
import socket
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, PositiveFloat, model_validator
from scipy.stats import qmc

from .._io import OutputError, atomic_write
from .._version import __version__
from ..errors import ConfigError
from ..limits import MAX_RUNS
from .cluster import dask_client
from .config import (
    PathText,
    SafeName,
    StrictModel,
    check_field_path,
    load_config,
    parse_config,
    read_toml,
    resolve_paths,
    set_field,
    validate,
)

__all__ = ["SweepConfig", "load_sweep", "sweep_points", "run_sweep", "run_identity", "SweepInterrupted", "MAX_RUNS"]




class ParameterConfig(StrictModel):
    """One swept field: a list of values, or a range [low, high] (random and lhs sampling)."""

    field: Annotated[str, Field(min_length=1)]
    """Dotted path into the scenario config, e.g. "controller.K" or "controller.networks.G.sigma2"."""
    values: list | None = None
    """The values to take: a grid axis, or categories drawn uniformly by random and lhs sampling."""
    low: float | None = None
    """[the field's unit] Lower end of the range."""
    high: float | None = None
    """[the field's unit] Upper end of the range (≥ low)."""
    log: bool = False
    """Sample the range uniformly in log(value) (needs low > 0)."""
    integer: bool = False
    """Round sampled values to integers."""
    step: PositiveFloat | None = None
    """[the field's unit] Round sampled values to a multiple of this (e.g. an event time to the control period)."""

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


class SamplingConfig(StrictModel):
    """How points are drawn."""

    method: Literal["grid", "random", "lhs"] = "grid"
    """"grid": every combination of the values; "random": seeded uniform; "lhs": seeded Latin hypercube (scipy.stats.qmc)."""
    samples: Annotated[int, Field(ge=1)] | None = None
    """Number of points of random and lhs sampling (at most 1e6 runs)."""
    seed: int = 0
    """Seed of random and lhs sampling."""


class PlotConfig(StrictModel):
    """A figure of one metric over one or two swept fields."""

    metric: str = "rms_error"
    """The metric on the colour (or y) axis, a column of results.csv."""
    fields: Annotated[list[str], Field(min_length=1, max_length=2)]
    """One or two swept fields for the axes."""


class SweepConfig(StrictModel):
    """A sweep file: a base scenario and the fields to vary."""

    name: SafeName
    """The sweep's name (1–128 printable characters)."""
    base: PathText
    """The base scenario file, relative to the sweep file."""
    sampling: SamplingConfig = SamplingConfig()
    """How points are drawn."""
    parameters: Annotated[list[ParameterConfig], Field(min_length=1)]
    """The swept fields ([[parameters]] tables)."""
    plots: list[PlotConfig] = []
    """Figures of the results ([[plots]] tables)."""


def load_sweep(path) -> tuple[SweepConfig, dict]:
    """Read a sweep file; returns it with the base scenario as a plain (validated) mapping."""
    path = Path(path)
    data = resolve_paths(read_toml(path, "sweep"), path.parent.resolve(), SweepConfig)
    cfg = validate(SweepConfig, data)
    base_path = Path(cfg.base)  # relative to the sweep file (resolve_paths)
    base = load_config(base_path).model_dump(mode="json")
    if cfg.sampling.method == "grid":
        for i, p in enumerate(cfg.parameters):
            if p.values is None:
                raise ConfigError(f"parameters.{i}.values", "grid sampling needs a list of values for every field")
        total = math.prod(len(p.values) for p in cfg.parameters)
        if total > MAX_RUNS:
            raise ConfigError("parameters", f"the grid has {total:.3g} points, more than the {MAX_RUNS} runs a sweep may have")
    elif cfg.sampling.samples is None:
        raise ConfigError("sampling.samples", f"{cfg.sampling.method} sampling needs a number of samples")
    elif cfg.sampling.samples > MAX_RUNS:
        raise ConfigError("sampling.samples", f"{cfg.sampling.samples} samples, more than the {MAX_RUNS} runs a sweep may have")
    for i, p in enumerate(cfg.parameters):
        check_field_path(base, p.field, f"parameters.{i}.field")
    for i, pl in enumerate(cfg.plots):
        for f in pl.fields:
            if f not in {p.field for p in cfg.parameters}:
                raise ConfigError(f"plots.{i}.fields", f"{f!r} is not a swept field")
    return cfg, base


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
            if p.step is not None:
                v = round(round(v / p.step) * p.step, 12)
            point[p.field] = int(round(v)) if p.integer else float(v)
        points.append(point)
    return points


def _point_config(base: dict, point: dict) -> dict:
    cfg_dict = copy.deepcopy(base)
    for f, v in point.items():
        set_field(cfg_dict, f, v)
    return cfg_dict


def run_identity(base: dict, point: dict) -> str:
    """The id of one run: a hash of everything that determines its result.

    That is the fully resolved scenario (``base`` with the point applied, validated, every default
    filled in) and adaptarm's version. A point whose scenario is invalid is identified by the
    unresolved mapping (it is recorded as ``invalid`` without running).
    """
    cfg_dict = _point_config(base, point)
    try:
        resolved = parse_config(cfg_dict).model_dump(mode="json")
    except ConfigError:
        resolved = {"unresolved": cfg_dict}
    key = json.dumps({"adaptarm": __version__, "scenario": resolved}, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(key.encode()).hexdigest()[:20]


def _atomic_json(path: Path, obj):
    from ..results import json_safe

    atomic_write(path, json.dumps(json_safe(obj), allow_nan=False))


def run_point(base: dict, point: dict, runs_dir: str, rid: str | None = None) -> dict:
    """Run one sweep point and write its record atomically; never raises for a bad run."""
    from ..results import tracking_metrics
    from .scenario import build_scenario, run_scenario

    rid = rid or run_identity(base, point)
    record = {"id": rid, "values": point, "status": "success", "message": "", "metrics": {}, "adaptarm": __version__}
    try:
        d = _point_config(base, point)
        # a record keeps metrics only, and they need the plant's task-space analysis at the final
        # sample alone (the Ĝ_x error): the rest of it is not computed (the run's identity is unchanged)
        d.setdefault("solver", {})["record_analysis"] = False
        cfg = parse_config(d)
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


def _valid_record(rec, rid: str | None = None) -> bool:
    """A record as :func:`run_point` writes it (anything else is rerun)."""
    return (isinstance(rec, dict) and isinstance(rec.get("id"), str) and (rid is None or rec["id"] == rid)
            and isinstance(rec.get("values"), dict) and isinstance(rec.get("status"), str)
            and isinstance(rec.get("message"), str) and isinstance(rec.get("metrics"), dict))


def _read_record(path: Path):
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, OSError, RecursionError):
        return None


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
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=header)
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in header})
    atomic_write(path, buf.getvalue())
    written.append(path)
    try:
        import pandas as pd

        from .._io import atomic_path

        df = pd.DataFrame(rows, columns=header)
        with atomic_path(out_dir / "results.parquet") as tmp:
            df.to_parquet(tmp, index=False)
        written.append(out_dir / "results.parquet")
    except Exception:  # pandas or a Parquet engine missing: CSV only (documented)
        pass
    return written


def _axis(vals, field: str):
    """A swept field's values as axis positions: numbers as they are; anything else (a switching function's
    name, a list) as categories 0, 1, … in first-seen order, with their labels."""
    raw = [v[field] for v, _ in vals]
    if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in raw):
        return np.array(raw, dtype=float), None
    labels = list(dict.fromkeys(json.dumps(x) if not isinstance(x, str) else x for x in raw))
    index = {lab: i for i, lab in enumerate(labels)}
    return np.array([index[json.dumps(x) if not isinstance(x, str) else x] for x in raw], dtype=float), labels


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
            xs, xlab = _axis(vals, f)
            ys = np.array([m for _, m in vals])
            order = np.argsort(xs)
            ux = np.unique(xs)
            if len(ux) < len(xs):  # other fields vary too: points plus the mean per value
                ax.plot(xs, ys, ".", color="0.6", ms=3, label="runs")
                ax.plot(ux, [ys[xs == u].mean() for u in ux], "C0-o", ms=3, label="mean")
                ax.legend()
            else:
                ax.plot(xs[order], ys[order], "C0-o", ms=3)
            ax.set_xlabel(_label(f))
            ax.set_ylabel(_metric_label(pl.metric))
            if xlab is not None:
                ax.set_xticks(range(len(xlab)), xlab)
            elif _log_axis(cfg, f, xs):
                ax.set_xscale("log")
        else:
            fx, fy = pl.fields
            (xs, xlab), (ys, ylab) = _axis(vals, fx), _axis(vals, fy)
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
                ax.set_xticks(range(len(ux)), [xlab[int(u)] if xlab else f"{u:g}" for u in ux])
                ax.set_yticks(range(len(uy)), [ylab[int(u)] if ylab else f"{u:g}" for u in uy])
                averaged = any(len(zl) > 1 for zl in cells.values())
            else:  # scattered samples: on the axes' own scale (logarithmic where they were sampled so)
                im = ax.scatter(xs, ys, c=zs, cmap="viridis", s=12)
                if xlab is not None:
                    ax.set_xticks(range(len(xlab)), xlab)
                elif _log_axis(cfg, fx, xs):
                    ax.set_xscale("log")
                if ylab is not None:
                    ax.set_yticks(range(len(ylab)), ylab)
                elif _log_axis(cfg, fy, ys):
                    ax.set_yscale("log")
            fig.colorbar(im, ax=ax, label=_metric_label(pl.metric))
            ax.set_xlabel(_label(fx))
            ax.set_ylabel(_label(fy))
        note = " (mean over the other swept fields)" if len(pl.fields) == 2 and averaged else ""
        ax.set_title(f"{cfg.name}: {pl.metric}{note}", fontsize=10)
        fig.tight_layout()
        p = out_dir / f"plot_{i + 1}_{pl.metric}_vs_{'_'.join(f.split('.')[-1] for f in pl.fields)}.png"
        from .._io import atomic_path

        with atomic_path(p, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=110)
        made.append(p)
    return made


def _log_axis(cfg, field: str, values) -> bool:
    """A swept field's axis is logarithmic when it was sampled in log(value), or its positive values
    span more than a factor of 20."""
    for prm in getattr(cfg, "parameters", []):
        if getattr(prm, "field", None) == field and getattr(prm, "log", False):
            return True
    v = np.asarray(values, dtype=float)
    return bool(v.size and v.min() > 0 and v.max() / v.min() > 20)


def field_unit(field: str) -> str:
    """The unit of a scenario field, from its documentation in the schema (``"[N·s/m per task row] …"``)."""
    import re
    import typing

    from pydantic import BaseModel

    from .config import ControllerConfig, ScenarioConfig

    model = ScenarioConfig
    parts = [p for p in field.split(".") if not p.isdigit()]
    desc = ""
    for i, name in enumerate(parts):
        f = model.model_fields.get(name) if model is not None else None
        if f is None:
            return ""
        desc = f.description or ""
        nxt = None
        for tp in [f.annotation, *typing.get_args(f.annotation)]:
            for cand in [tp, *typing.get_args(tp)]:
                if isinstance(cand, type) and issubclass(cand, BaseModel):
                    nxt = cand
                    break
            if nxt is not None:
                break
        if name == "controller":
            nxt = ControllerConfig
        model = nxt
    m = re.match(r"\[([^\]]+)\]", desc)
    return m.group(1) if m else ""


def _label(field: str) -> str:
    unit = field_unit(field)
    return f"{field} ({unit})" if unit else field


_METRIC_UNITS = {"rms_error": "m", "max_error": "m", "final_error": "m", "gx_final_relative_error": "",
                 "final_weight_norm": "", "rms_position_after_settle": "m", "max_torque": "N·m", "rms_torque": "N·m",
                 "bound_violations": "samples", "bound_peak": "", "joint_limit_violations": "samples",
                 "joint_margin_min": "rad"}


def _metric_label(metric: str) -> str:
    unit = next((u for k, u in _METRIC_UNITS.items() if metric.startswith(k)), "")
    return f"{metric} ({unit})" if unit else metric


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: queued runs cancelled, running ones stopped, the table of what
    finished written. ``summary`` is the summary of the finished runs."""

    def __init__(self, summary: dict):
        self.summary = summary
        super().__init__(f"sweep interrupted: {summary['finished']} of {summary['runs']} runs finished;"
                         f" table of those written to {summary['tables'][0] if summary['tables'] else '(nothing)'}")


class _FolderLock:
    """An exclusive lock on a sweep folder (``fcntl.flock`` on ``DIR/.sweep.lock``).

    The kernel releases it when the holder exits or dies, so a killed sweep never leaves a stale
    lock. The file names the holder (host, pid, start time, command) for the refusal message.
    """

    def __init__(self, folder: Path):
        self.path = folder / ".sweep.lock"
        self.fh = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # no flock (not POSIX): sweeps are not locked
            return self
        try:
            fh = open(self.path, "a+")
        except OSError as exc:
            raise OutputError(f"{self.path}: cannot create the sweep lock ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = " ".join(fh.read().split())[:200] or "another process"
            fh.close()
            raise OutputError(f"{self.path.parent}: another sweep is running into this folder ({holder});"
                              " wait for it to finish or choose another --out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"host {socket.gethostname()} pid {os.getpid()} since {time.strftime('%Y-%m-%d %H:%M:%S')}"
                 f" command {' '.join(sys.argv)[:120]}\n")
        fh.flush()
        self.fh = fh
        return self

    def __exit__(self, *exc):
        if self.fh is not None:
            self.fh.close()  # closing releases the flock
            self.fh = None


def _worker_init(parent_pid: int):
    """In each local worker: leave Ctrl-C to the parent, and exit when the parent dies.

    On Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` has the kernel kill the worker the moment the
    parent dies; everywhere, a daemon thread also polls the parent's pid twice a second.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the parent died before the hook was set
        os._exit(1)

    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, name="adaptarm-parent-watch", daemon=True).start()


def _stop_pool(pool, futures):
    """Cancel what is queued, kill what is running, and reap the workers (Ctrl-C)."""
    for f in futures:
        f.cancel()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        try:
            p.kill()
        except (OSError, AttributeError):
            pass
    for p in procs:
        p.join(timeout=2.0)


def run_sweep(cfg: SweepConfig, base: dict, out_dir, *, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True) -> dict:
    """Run (or resume) a sweep into ``out_dir``; returns a summary.

    The summary has ``runs`` (points of the sweep), ``ran_now``, ``reused`` (records of identical
    runs found in ``runs/``), ``not_reused`` (records in ``runs/`` for the same swept values whose
    base scenario or adaptarm version differ — kept, not used), ``damaged`` (unreadable records,
    rerun), ``statuses``, ``wall_s``, ``tables`` and ``figures``. Ctrl-C raises
    :class:`SweepInterrupted` after writing the table of the finished runs.
    """
    out = Path(out_dir)
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{runs_dir}: cannot create ({exc.strerror or exc})") from None
    with _FolderLock(out):
        return _run_locked(cfg, base, out, runs_dir, workers, scheduler, progress)


def _run_locked(cfg, base, out, runs_dir, workers, scheduler, progress):
    for tmp in runs_dir.glob(".*.tmp"):  # left by a run killed while writing (atomic writes)
        tmp.unlink(missing_ok=True)
    points = sweep_points(cfg)
    ids = [run_identity(base, p) for p in points]
    wanted = set(ids)
    done = {}
    damaged = 0
    for rid in wanted:
        f = runs_dir / f"{rid}.json"
        if f.is_file():
            rec = _read_record(f)
            if _valid_record(rec, rid):
                done[rid] = rec
            else:
                damaged += 1  # a damaged or foreign record is run again
    reused = len(done)
    values_now = {json.dumps(p, sort_keys=True, default=str) for p in points}
    not_reused = 0
    for f in runs_dir.glob("*.json"):
        if f.stem in wanted:
            continue
        rec = _read_record(f)
        if _valid_record(rec) and json.dumps(rec["values"], sort_keys=True, default=str) in values_now:
            not_reused += 1
    todo = list({rid: p for rid, p in zip(ids, points) if rid not in done}.items())
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(wanted), initial=len(done), desc=cfg.name, unit="run")

    def finished(rec):
        done[rec["id"]] = rec
        if bar:
            bar.update(1)

    t0 = time.perf_counter()
    interrupted = False
    try:
        if todo and scheduler:
            _run_dask(scheduler, base, todo, runs_dir, finished)
        elif todo:
            _run_local(base, todo, runs_dir, workers, finished)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar:
            bar.close()
    wall = time.perf_counter() - t0
    if interrupted:  # runs whose records landed before their results reached this process
        for rid in wanted - set(done):
            rec = _read_record(runs_dir / f"{rid}.json") if (runs_dir / f"{rid}.json").is_file() else None
            if _valid_record(rec, rid):
                done[rid] = rec
    records = [done[rid] for rid in dict.fromkeys(ids) if rid in done]
    tables = write_table(out, cfg, records)
    figs, figure_error = ([], "") if interrupted else _figures_or_error(out, cfg, records)
    statuses: dict[str, int] = {}
    for r in records:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    summary = {"name": cfg.name, "runs": len(wanted), "finished": len(records), "ran_now": len(records) - reused,
               "reused": reused, "not_reused": not_reused, "damaged": damaged, "interrupted": interrupted,
               "statuses": statuses, "wall_s": wall, "adaptarm": __version__,
               "tables": [str(p) for p in tables], "figures": [str(p) for p in figs],
               **({"figure_error": figure_error} if figure_error else {})}
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    if interrupted:
        raise SweepInterrupted(summary)
    return summary


def _figures_or_error(out, cfg, records) -> tuple[list, str]:
    """The sweep's figures, or ``([], why)`` when they cannot be drawn: the table and summary are written regardless."""
    try:
        return sweep_figures(out, cfg, records), ""
    except (ValueError, TypeError, OverflowError, OSError) as exc:
        return [], f"{type(exc).__name__}: {exc}"


def _run_local(base, todo, runs_dir, workers, finished):
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo)))
    if workers == 1:
        for rid, p in todo:
            finished(run_point(base, p, str(runs_dir), rid))
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init, initargs=(os.getpid(),))
    futs = []
    try:
        futs = [pool.submit(run_point, base, p, str(runs_dir), rid) for rid, p in todo]
        for fut in as_completed(futs):
            finished(fut.result())
    except BaseException:
        _stop_pool(pool, futs)
        raise
    pool.shutdown(wait=True)


def _run_dask(scheduler, base, todo, runs_dir, finished):
    client = dask_client(scheduler, "running a sweep on a Dask cluster")
    from dask.distributed import as_completed

    with client:
        futures = client.map(run_point, [base] * len(todo), [p for _, p in todo], [str(runs_dir)] * len(todo),
                             [rid for rid, _ in todo], pure=False)
        try:
            for fut in as_completed(futures):
                finished(fut.result())
        except BaseException:
            client.cancel(futures, force=True)
            raise
