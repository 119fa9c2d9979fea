"""``adaptarm tune``: gains of the paper's controller found by Optuna (extra ``tune``).

The search runs the scenario again and again with sampled gains and minimises

.. math:: J = \\sum_{W \\in \\{\\text{run}, \\text{window}\\}} w_W\\,\\big(\\mathrm{rms}_W\\|e_p\\|
          + w_o\\,\\mathrm{rms}_W\\|e_o\\|\\big) + w_s\\,f_{sat} + w_\\tau\\,\\max|\\tau|,

the rms task-position error (m) and, for a pose task, the rms orientation error (rad) over the
whole run after the settling time (``run``: from ``settle_time``, 1 s by default, or from the
window's start if that is earlier, to the end —
so the transient counts and ``best.toml`` is good everywhere, not only after the payload) and
over the objective window (``window``: default from the last event, or from the middle of the run
when there is none, to the end), weighted by ``run_weight`` and ``window_weight`` (1 and 1;
``run_weight = 0`` is the window-only objective of version 0.2.0.dev0), the fraction of control samples with a saturated actuator (``f_sat``) and the
peak torque (N·m), with the weights of the ``[tune]`` table (``orientation_weight`` 0.1 m/rad by
default: without it a pose task's search gives up the orientation to win millimetres). A trial whose sampled-data margin is gone (:mod:`adaptarm.stability`) is pruned before it
runs; one that diverges stops as soon as |q| or |q̇| passes 100 (rad, rad/s) and is pruned. In
sampled mode the default K ranges stay inside the K margin computed from the plant's inertia
(:func:`default_K_ranges`). Trials are proposed by Optuna's
TPE sampler (seeded) and kept in an SQLite study inside the output folder, so a killed or
repeated ``tune`` with the same folder continues the study (Optuna's heartbeat marks the trials
of a killed process as failed), and several workers — ``--workers`` processes, or several
``adaptarm tune`` processes on one ``--storage`` — share it.

Parameters, by task-row group (``position`` rows, and ``orientation`` rows of a pose task):
``K_position``, ``K_orientation``, ``Lambda_position``, ``Lambda_orientation``,
``Gamma_position`` … ``N_orientation``, and on request ``sigma_mod`` and ``e_mod``; all on log
scales, with ranges the ``[tune.ranges]`` table overrides.

Writes ``DIR/best.toml`` (the scenario with the best trial's gains: it runs as is with
``adaptarm simulate``), ``DIR/trials.csv`` (one row per trial: number, state, objective, its
parts, parameters, wall time) and ``DIR/history.png`` (Optuna's optimisation history).
"""

from __future__ import annotations

import contextlib
import copy
import csv
import hashlib
import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

from .._io import atomic_path, atomic_write
from ..errors import ConfigError, MissingExtraError
from ..sim.kinds import plant_kind, run_mode
from .config import parse_config

__all__ = ["PARAMETERS", "DEFAULT_RANGES", "tune_space", "run_tune", "objective_value"]

#: default log-scale ranges [low, high] of every tunable parameter family
DEFAULT_RANGES = {
    "K": (0.1, 3000.0),
    "Lambda": (0.5, 100.0),
    "Gamma": (1e-4, 10.0),
    "Q": (1e-4, 10.0),
    "N": (1e-3, 1000.0),
    "sigma_mod": (1e-5, 1.0),
    "e_mod": (1e-5, 1.0),
}
GROUPED = ("K", "Lambda", "Gamma", "Q", "N")
PARAMETERS = tuple(f"{p}_{g}" for p in GROUPED for g in ("position", "orientation")) + ("sigma_mod", "e_mod")
STUDY_FILE = "tune.db"
#: trials stop as diverged once |q| or |q̇| passes this (rad, rad/s): far beyond any arm's motion
TRIAL_STATE_BOUND = 100.0
#: the value a pruned trial reports (m): worse than any run that tracks at all
PRUNED_VALUE = 10.0
#: default K ranges use at most this fraction of the sampled-data K margin (split between row groups)
K_MARGIN_FRACTION = 0.9


def _optuna():
    try:
        import optuna
    except ImportError:
        raise MissingExtraError("adaptarm tune", "tune") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@contextlib.contextmanager
def _quiet_trials(optuna):
    """Warnings scoped to a tuning run (restored after it): Optuna's storage heartbeat is
    experimental, and each trial's stability margins are checked, not printed."""
    from ..stability import StabilityWarning

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
        warnings.simplefilter("ignore", StabilityWarning)
        yield


def tune_space(cfg_dict: dict, m: int, k: int, defaults: dict | None = None) -> tuple[dict, dict]:
    """The parameters to tune and their ranges, ``({name: (low, high)}, options)``, from the
    ``[tune]`` table of a scenario mapping whose task has ``m`` rows, the first ``k`` positions
    (``defaults``: ranges that replace :data:`DEFAULT_RANGES` for some names, e.g. K from the margin)."""
    table = cfg_dict.get("tune") or {}
    groups = ("position",) if k == m else ("position", "orientation")
    default = [f"{p}_{g}" for p in GROUPED for g in groups]
    names = list(table.get("parameters") or default)
    for i, name in enumerate(names):
        if name not in PARAMETERS:
            raise ConfigError(f"tune.parameters.{i}", f"unknown parameter {name!r}; choose from {', '.join(PARAMETERS)}")
        if name.endswith("_orientation") and k == m:
            raise ConfigError(f"tune.parameters.{i}", f"{name}: the task has no orientation rows")
    ranges = table.get("ranges") or {}
    space = {}
    for name in names:
        family = name.rsplit("_", 1)[0] if name not in ("sigma_mod", "e_mod") else name
        lo, hi = (defaults or {}).get(name, DEFAULT_RANGES[family])
        if name in ranges:
            lo, hi = ranges[name]
        space[name] = (float(lo), float(hi))
    for name, (lo, hi) in ranges.items():
        if name not in PARAMETERS:
            raise ConfigError(f"tune.ranges.{name}", f"unknown parameter; choose from {', '.join(PARAMETERS)}")
        if name not in space:
            raise ConfigError(f"tune.ranges.{name}", "has a range but is not in tune.parameters")
        if not (lo > 0 and hi > 0):
            raise ConfigError(f"tune.ranges.{name}", f"a log-scale range needs low > 0 and high > 0, got [{lo}, {hi}]")
        if lo >= hi:
            raise ConfigError(f"tune.ranges.{name}", f"low {lo} must be below high {hi}")
    options = {k2: table[k2] for k2 in ("window", "saturation_weight", "torque_weight", "orientation_weight", "seed",
                                        "run_weight", "window_weight", "settle_time") if k2 in table}
    return space, options


def default_K_ranges(scn, k: int) -> dict:
    r"""K ranges that keep the sampled-data K margin (:mod:`adaptarm.stability`) whatever the other
    group's gain: with :math:`A = D_x^{-1}` and K = diag(K_p I, K_o I),
    :math:`\lambda_{\max}(AK) \le K_p\lambda_{\max}(A_{pp}) + K_o\lambda_{\max}(A_{oo})`, so each group
    gets half of :data:`K_MARGIN_FRACTION` × 2/h: :math:`K_g \le 0.9/(h\max_t\lambda_{\max}(A_{gg}))`,
    down to a thousandth of that. Continuous mode: the default ranges."""
    from ..stability import inverse_task_inertias
    from .scenario import scenario_walk

    s = scn.config.solver
    if run_mode(s) != "sampled":
        return {}
    plant, m = scn.plant, scn.plant.task_dim
    _, qs = scenario_walk(scn).path
    worst = {"position": 0.0, "orientation": 0.0}
    for _, A in inverse_task_inertias(plant, qs, s.armature if plant_kind(s.plant).armature else None):
        for g, sl in (("position", slice(0, k)), ("orientation", slice(k, m))):
            if sl.stop > sl.start:
                worst[g] = max(worst[g], float(np.max(np.linalg.eigvalsh(A[sl, sl]))))
    out = {}
    for g, lam in worst.items():
        if lam > 0:
            hi = K_MARGIN_FRACTION / (s.control_dt * lam)
            out[f"K_{g}"] = (hi / 1000.0, hi)
    return out


def _apply(base: dict, params: dict, m: int, k: int) -> dict:
    """The scenario mapping with a trial's parameters written into ``controller``."""
    d = copy.deepcopy(base)
    c = d["controller"]

    def rows(family, default):
        cur = c.get(family, default)
        if isinstance(cur, list) and cur and isinstance(cur[0], list):  # a full matrix: use its diagonal
            cur = [cur[i][i] for i in range(m)]
        vals = list(cur) if isinstance(cur, list) else [float(cur)] * m
        for g, sl in (("position", slice(0, k)), ("orientation", slice(k, m))):
            name = f"{family}_{g}"
            if name in params:
                vals[sl] = [params[name]] * (sl.stop - sl.start)
        return vals

    for family, default in (("K", 10.0), ("Lambda", 5.0), ("Gamma", 0.02), ("Q", 0.1), ("N", 5.0)):
        if any(p.startswith(family + "_") for p in params):
            c[family] = rows(family, default)
    for name in ("sigma_mod", "e_mod"):
        if name in params:
            c[name] = params[name]
    return d


def objective_value(res, window, limits, saturation_weight: float, torque_weight: float,
                    orientation_weight: float = 0.1, *, run_weight: float = 0.0, window_weight: float = 1.0,
                    settle_time: float = 1.0) -> dict:
    """The objective of the module docstring and its parts for one finished run (``run_weight = 0``:
    the window alone)."""
    t, err = res.t, res.error_norm
    e = getattr(res, "e", None)
    k = int(getattr(res, "info", {}).get("position_dims", 0) or 0) if e is not None else 0

    def rms_pair(sel):
        p = float(np.sqrt(np.mean(err[sel] ** 2))) if np.any(sel) else float("nan")
        o = float(np.sqrt(np.mean(np.sum(e[sel, k:] ** 2, axis=1)))) if (
            e is not None and k and e.shape[1] > k and np.any(sel)) else 0.0
        return p, o

    rms, rms_o = rms_pair((t >= window[0]) & (t <= window[1]))
    rms_run, rms_o_run = rms_pair(t >= settle_time) if run_weight else (float("nan"), 0.0)
    tau = np.abs(res.tau)
    if limits is not None:
        sat = float(np.mean(np.any(tau >= np.asarray(limits) * (1 - 1e-9), axis=1)))
    else:
        sat = 0.0
    peak = float(np.nanmax(tau)) if tau.size else float("nan")
    value = window_weight * (rms + orientation_weight * rms_o) + saturation_weight * sat + torque_weight * peak
    if run_weight:
        value += run_weight * (rms_run + orientation_weight * rms_o_run)
    return {"objective": value, "rms_error": rms, "rms_orientation_error": rms_o, "rms_error_run": rms_run,
            "rms_orientation_error_run": rms_o_run, "saturated_fraction": sat, "peak_torque": peak}


def _fingerprint(base: dict, space: dict) -> str:
    blob = json.dumps({"base": {k: v for k, v in base.items() if k != "tune"}, "space": space}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


class _Runner:
    """Runs one trial: build, check margins (prune), simulate, score."""

    def __init__(self, base: dict, space: dict, options: dict, m: int, k: int, window, limits):
        self.base, self.space, self.m, self.k = base, space, m, k
        self.window, self.limits = window, limits
        self.w_sat = float(options.get("saturation_weight", 0.01))
        self.w_tau = float(options.get("torque_weight", 0.0))
        self.w_rot = float(options.get("orientation_weight", 0.1))
        self.w_run = float(options.get("run_weight", 1.0))
        self.w_win = float(options.get("window_weight", 1.0))
        # the run part starts at the settling time, or at the window's start if that is earlier (a
        # short run has samples after it)
        self.settle = min(float(options.get("settle_time", 1.0)), float(window[0]))

    def __call__(self, trial):
        optuna = _optuna()
        from .scenario import build_scenario, run_scenario

        params = {name: trial.suggest_float(name, lo, hi, log=True) for name, (lo, hi) in self.space.items()}
        d = _apply(self.base, params, self.m, self.k)
        # a trial whose |q| or |q̇| passes TRIAL_STATE_BOUND has diverged: stop it there, early
        d["solver"]["state_bound"] = min(float(d["solver"].get("state_bound", 1e4)), TRIAL_STATE_BOUND)
        d["solver"]["record_analysis"] = False  # the objective needs no task-space analysis signals
        t0 = time.perf_counter()
        try:
            scn = build_scenario(parse_config(d))
            res = run_scenario(scn)
        except ConfigError as exc:  # a margin gone (or gains the model refuses): never run
            trial.set_user_attr("pruned_because", str(exc)[:300])
            trial.set_user_attr("wall_s", time.perf_counter() - t0)
            trial.report(PRUNED_VALUE, 0)  # ranks the trial behind every completed one for the sampler
            raise optuna.TrialPruned(str(exc)[:300]) from None
        trial.set_user_attr("wall_s", time.perf_counter() - t0)
        if not res.ok:
            trial.set_user_attr("pruned_because", f"{res.status}: {res.message}"[:300])
            trial.report(PRUNED_VALUE, 0)
            raise optuna.TrialPruned(res.status)
        parts = objective_value(res, self.window, self.limits, self.w_sat, self.w_tau, self.w_rot,
                                run_weight=self.w_run, window_weight=self.w_win, settle_time=self.settle)
        for key, v in parts.items():
            trial.set_user_attr(key, v)
        if not math.isfinite(parts["objective"]):
            raise optuna.TrialPruned("objective not finite")
        return parts["objective"]


#: query parameters of a storage URL whose values are secrets (passwords, keys, tokens): shown as ``***``
SECRET_QUERY_KEYS = frozenset({"password", "passwd", "pwd", "pass", "sslpassword", "sslkey", "sslcert", "sslrootcert",
                               "sslcrl", "token", "access_token", "auth_token", "secret", "api_key", "apikey", "key"})


def _query_secrets(query: str) -> list[str]:
    """The values of the secret parameters of a URL's query string, raw and percent-decoded."""
    from urllib.parse import unquote_plus

    out = []
    for item in query.split("&"):
        key, eq, value = item.partition("=")
        if eq and value and unquote_plus(key).strip().lower() in SECRET_QUERY_KEYS:
            out += [value, unquote_plus(value)]
    return out


def redact_url(url: str) -> str:
    """``url`` with its password replaced by ``***`` (``postgresql://alice:***@host/db``), and the values
    of secret query parameters too (``?password=***``, ``&sslkey=***``; :data:`SECRET_QUERY_KEYS`):
    what every message and log shows of a storage URL."""
    from urllib.parse import unquote_plus, urlsplit, urlunsplit

    try:
        parts = urlsplit(url)
        password, port = parts.password, parts.port
    except ValueError:
        return "<unparsable URL>"
    out = url
    if password is not None:
        user = parts.username or ""
        host = parts.hostname or ""
        if ":" in host:  # an IPv6 literal keeps its brackets
            host = f"[{host}]"
        out = urlunsplit(parts._replace(netloc=f"{user}:***@{host}{f':{port}' if port else ''}"))
    if parts.query:
        items = []
        for item in parts.query.split("&"):
            key, eq, value = item.partition("=")
            secret = eq and value and unquote_plus(key).strip().lower() in SECRET_QUERY_KEYS
            items.append(f"{key}=***" if secret else item)
        query = "&".join(items)
        if query != parts.query:  # the rest of the URL as written (urlunsplit would drop an empty "//")
            out = out.replace("?" + parts.query, "?" + query, 1)
    return out


class StorageURL:
    """A storage URL on its way to the workers: pickled whole (the worker process or Dask worker
    gets the real URL), but its ``repr`` and ``str`` — what a traceback, a Dask dashboard, a task
    log or a worker's error shows of a job's arguments — are the redacted form."""

    __slots__ = ("_url",)

    def __init__(self, url: str):
        self._url = str(url)

    def reveal(self) -> str:
        """The URL itself, for the one call that opens the storage."""
        return self._url

    def __repr__(self) -> str:
        return f"StorageURL({redact_url(self._url)!r})"

    __str__ = __repr__

    def __reduce__(self):
        return (StorageURL, (self._url,))


def _redacted(text: str, url: str) -> str:
    """``text`` with the URL's secrets — its password and the values of secret query parameters —
    as ``***`` wherever they appear (e.g. in a driver's error)."""
    from urllib.parse import unquote, urlsplit

    try:
        parts = urlsplit(url)
        secrets = [parts.password] if parts.password else []
        secrets += [unquote(parts.password)] if parts.password else []
        secrets += _query_secrets(parts.query)
    except ValueError:
        secrets = []
    for secret in sorted(set(secrets), key=len, reverse=True):  # the longest first: no secret left in pieces
        text = text.replace(secret, "***")
    return text


#: tables of Optuna's RDB storage (any one of them marks a study, also one left half-made by a kill)
_OPTUNA_TABLES = {"studies", "trials", "version_info", "alembic_version", "study_directions", "trial_values"}


def _not_optuna_sqlite(path: Path) -> str:
    """Why an existing SQLite file is clearly somebody else's database ("" when it holds Optuna's
    tables, none at all, or cannot be read now — Optuna then says what is wrong)."""
    import sqlite3

    try:
        with sqlite3.connect(path, timeout=10.0) as db:  # read-write: a killed writer's journal is rolled back
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    except sqlite3.Error:
        return ""
    if tables and not tables & _OPTUNA_TABLES:
        return f"an SQLite file with other tables ({', '.join(sorted(tables)[:4])})"
    return ""


def _storage(optuna, url: str):
    with warnings.catch_warnings():  # the heartbeat is experimental in Optuna: said once here, not per process
        warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(url, heartbeat_interval=5, grace_period=20)


def _worker(args):
    """One worker process: its share of the trials on the shared storage."""
    base, space, options, m, k, window, limits, url, name, n_trials, seed = args
    optuna = _optuna()
    url = url.reveal() if isinstance(url, StorageURL) else url
    study = optuna.load_study(study_name=name, storage=_storage(optuna, url),
                              sampler=optuna.samplers.TPESampler(seed=seed))
    with _quiet_trials(optuna):
        study.optimize(_Runner(base, space, options, m, k, window, limits), n_trials=n_trials, catch=())
    return n_trials


def run_tune(config_path, out_dir, trials: int, *, workers: int = 1, storage: str | None = None,
             scheduler: str | None = None, progress=None, overrides: dict | None = None) -> dict:
    """Add ``trials`` trials to the study in ``out_dir`` (created or continued); write the outputs
    (:func:`_run_tune`, with the tuning run's warnings scoped to it). ``overrides``: dotted fields
    changed as ``adaptarm tune --set`` does (validated like the file)."""
    with _quiet_trials(_optuna()):
        return _run_tune(config_path, out_dir, trials, workers=workers, storage=storage, scheduler=scheduler,
                         progress=progress, overrides=overrides)


def _with_overrides(raw: dict, overrides: dict | None):
    """The config of ``raw`` with ``--set`` overrides: ``tune.*`` keys go into the raw file's search
    table (read from it), the others into the validated config."""
    from .config import replace_fields, set_field

    if not overrides:
        return parse_config(raw)
    for key, value in overrides.items():
        if key.startswith("tune."):
            if not isinstance(raw.setdefault("tune", {}), dict):
                raise ConfigError("tune", "must be a table")
            set_field(raw, key, value)
    cfg = parse_config(raw)
    rest = {k: v for k, v in overrides.items() if not k.startswith("tune.")}
    return replace_fields(cfg, rest) if rest else cfg


def _known_torque_limits(cfg, scn):
    """The torque limits the objective's saturation term uses, per joint, or None where none are
    known (the config's, or the plant kind's actuators')."""
    from .scenario import torque_limits

    try:
        limits = torque_limits(cfg, scn.plant) if (cfg.faults.tau_max is not None
                                                    or plant_kind(cfg.solver.plant).actuator_limits) else None
    except ConfigError:
        return None
    return None if limits is None else np.broadcast_to(np.asarray(limits, float), (scn.plant.n_joints,))


def _run_tune(config_path, out_dir, trials: int, *, workers: int = 1, storage: str | None = None,
              scheduler: str | None = None, progress=None, overrides: dict | None = None) -> dict:
    """Add ``trials`` trials to the study in ``out_dir`` (created or continued); write the outputs.

    ``workers`` local processes, or with ``scheduler`` (a Dask scheduler address; extra
    ``distributed``) one task per Dask worker thread, share the study through its storage (the
    default SQLite file must then be on a file system every Dask worker sees; else give
    ``storage``, e.g. a PostgreSQL URL).
    """
    from .config import read_toml, resolve_paths
    from .scenario import build_scenario

    optuna = _optuna()
    path = Path(config_path)
    raw = resolve_paths(read_toml(path, "config"), path.parent.resolve())
    cfg = _with_overrides(raw, overrides)
    if cfg.controller.type != "ge1997":
        raise ConfigError("controller.type", "adaptarm tune tunes the paper's controller (type = \"ge1997\")")
    base = cfg.model_dump(mode="json")
    scn = build_scenario(cfg)
    m = scn.plant.task_dim
    k = int(getattr(scn.plant, "position_dims", m))
    space, options = tune_space(raw, m, k, default_K_ranges(scn, k))
    events = [e.t for e in cfg.events]
    tf = cfg.solver.t_final
    window = tuple(options.get("window") or ((max(events), tf) if events else (tf / 2, tf)))
    if not (len(window) == 2 and 0 <= window[0] < window[1] <= tf):
        raise ConfigError("tune.window", f"expected [start, end] inside [0, {tf:g}] s, got {list(window)}")
    limits = _known_torque_limits(cfg, scn)
    out = Path(out_dir)
    url = storage or f"sqlite:///{(out / STUDY_FILE).resolve()}"
    # the objective's definition is part of the study: trials scored another way are not mixed in
    objective = {key: options.get(key) for key in ("window", "saturation_weight", "torque_weight", "orientation_weight",
                                                    "run_weight", "window_weight", "settle_time")}
    fp = _fingerprint(base, {**space, "__objective__": [objective, list(window)]})
    name = f"{cfg.name}"
    if storage is None and (out / STUDY_FILE).exists():
        head = (out / STUDY_FILE).read_bytes()[:16]
        if not head.startswith(b"SQLite format 3"):
            raise ConfigError("--out", f"{out / STUDY_FILE} is not an Optuna study (not an SQLite file)")
        why = _not_optuna_sqlite(out / STUDY_FILE)
        if why:  # never add Optuna's tables to somebody else's database
            raise ConfigError("--out", f"{out / STUDY_FILE} is not an Optuna study ({why}); use another --out")
    try:
        study = optuna.create_study(study_name=name, storage=_storage(optuna, url), direction="minimize",
                                    load_if_exists=True)
    except Exception as exc:  # a file that is SQLite but not Optuna's schema, a bad URL
        detail = _redacted(str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__, url)
        raise ConfigError("--storage" if storage else "--out",
                          f"cannot open the study at {redact_url(url)}: {detail}") from None
    held = study.user_attrs.get("fingerprint")
    if held is None:
        study.set_user_attr("fingerprint", fp)
        study.set_user_attr("config", str(path))
    elif held != fp:
        raise ConfigError("--out", f"the study in {redact_url(url)} is of another scenario or search space (made from "
                          f"{study.user_attrs.get('config', '?')}); use another --out")
    seed = int(options.get("seed", 0))
    t0 = time.perf_counter()
    before = len(study.trials)
    workers = max(1, min(int(workers), trials))
    # the URL travels to the workers inside a StorageURL: pickled whole, printed redacted
    job = (base, space, options, m, k, window, None if limits is None else limits.tolist(), StorageURL(url), name)
    if scheduler:
        _run_on_dask(scheduler, job, trials, seed + before)
    elif workers == 1:
        study.sampler = optuna.samplers.TPESampler(seed=seed + before)
        callbacks = [lambda st, tr: progress(len(st.trials) - before, trials)] if progress else []
        study.optimize(_Runner(base, space, options, m, k, window, job[6]), n_trials=trials, callbacks=callbacks)
    else:
        import multiprocessing as mp
        from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(_worker, j) for j in _jobs(job, trials, workers, seed + before)]
            while True:  # the workers write to the study: its finished trials are the progress
                _, pending = wait(futures, timeout=1.0, return_when=FIRST_EXCEPTION)
                if progress is not None:
                    progress(min(trials, _finished(study) - before), trials)
                if not pending or any(f.done() and f.exception() is not None for f in futures):
                    break
            for f in futures:
                f.result()
    wall = time.perf_counter() - t0
    study = optuna.load_study(study_name=name, storage=_storage(optuna, url))
    return _write_outputs(study, base, m, k, out, wall, before, raw)


def _finished(study) -> int:
    """Trials of the study that have ended (complete, pruned or failed), read from its storage."""
    running = _optuna().trial.TrialState.RUNNING
    return sum(t.state != running for t in study.get_trials(deepcopy=False))


def _jobs(job: tuple, trials: int, n: int, seed: int) -> list[tuple]:
    """``trials`` split into ``n`` worker jobs as even as can be, each with its own sampler seed."""
    shares = [trials // n + (1 if i < trials % n else 0) for i in range(n)]
    return [job + (share, seed + 1000 * i) for i, share in enumerate(shares) if share]


def _run_on_dask(scheduler: str, job: tuple, trials: int, seed: int) -> None:
    from .cluster import dask_client

    client = dask_client(scheduler, "adaptarm tune --scheduler")
    with client:
        n = max(1, min(trials, sum(client.nthreads().values())))
        futures = client.map(_worker, _jobs(job, trials, n, seed), pure=False)
        try:
            client.gather(futures)
        except BaseException:
            client.cancel(futures, force=True)
            raise


def _write_outputs(study, base, m, k, out: Path, wall: float, before: int, raw: dict) -> dict:
    optuna = _optuna()
    import tomli_w

    trials = study.trials
    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    names = sorted({p for t in trials for p in t.params})
    with atomic_path(out / "trials.csv") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["number", "state", "objective", "rms_error", "rms_orientation_error", "rms_error_run",
                    "rms_orientation_error_run", "saturated_fraction", "peak_torque", "wall_s", *names, "note"])
        for t in trials:
            ua = t.user_attrs
            w.writerow([t.number, t.state.name.lower(), "" if t.value is None else f"{t.value:.6g}",
                        *(f"{ua[c]:.6g}" if isinstance(ua.get(c), float) else "" for c in
                          ("rms_error", "rms_orientation_error", "rms_error_run", "rms_orientation_error_run",
                           "saturated_fraction", "peak_torque", "wall_s")),
                        *(f"{t.params[p]:.6g}" if p in t.params else "" for p in names), ua.get("pruned_because", "")])
    summary = {"trials": len(trials), "added": len(trials) - before, "complete": len(complete),
               "pruned": sum(t.state == optuna.trial.TrialState.PRUNED for t in trials),
               "failed": sum(t.state == optuna.trial.TrialState.FAIL for t in trials), "wall_s": wall}
    if complete:
        best = study.best_trial
        d = _apply(base, best.params, m, k)
        was = base.get("description", "")
        d["description"] = (f"gains from adaptarm tune (trial {best.number} of {len(trials)}, objective {best.value:.4g})"
                            + (f"; the scenario tuned: {was}" if was else ""))[:4000]
        if raw.get("tune"):
            d["tune"] = raw["tune"]
        d = _strip_none(d)
        atomic_write(out / "best.toml", tomli_w.dumps(d))
        summary.update(best_trial=best.number, best_value=best.value, best_params=best.params,
                       best_rms_error=best.user_attrs.get("rms_error"),
                       best_rms_orientation_error=best.user_attrs.get("rms_orientation_error"))
        try:
            from optuna.visualization.matplotlib import plot_optimization_history

            ax = plot_optimization_history(study)
            fig = ax.figure
            for key, label, style in (("rms_error_run", "rms error after settling (run part)", "C2."),
                                      ("rms_error", "rms error in the window", "C3.")):
                pts = [(t.number, t.user_attrs[key]) for t in complete
                       if isinstance(t.user_attrs.get(key), float) and math.isfinite(t.user_attrs[key])]
                if pts:
                    ax.plot(*zip(*pts), style, ms=4, label=label)
            ax.legend(fontsize=7)
            ax.set_ylabel("objective and its parts (m)")
            ax.set_yscale("log")
            fig.tight_layout()
            with atomic_path(out / "history.png", suffix=".png") as tmp:
                fig.savefig(tmp, dpi=110)
            import matplotlib.pyplot as plt

            plt.close(fig)
        except Exception as exc:  # the figure is a convenience; the study and the table are written
            summary["history_note"] = f"history.png not drawn: {str(exc).splitlines()[0][:200]}"
    atomic_write(out / "tune.json", json.dumps(summary, indent=2, default=float) + "\n")
    return summary


def _strip_none(v):
    """TOML has no null: drop unset keys (they take their defaults when the file is read)."""
    if isinstance(v, dict):
        return {k: _strip_none(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [_strip_none(x) for x in v]
    return v
