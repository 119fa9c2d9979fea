"""Command-line interface: parse, validate, call the library, return an exit code.

Exit codes: 0 success; 1 a simulation ran but ended early (diverged, non-finite,
solver failure — what it computed is saved); 2 a user error (bad config, bad file,
missing extra, an output folder that cannot be written, a size past the limits), reported
on one line without a traceback; 130 interrupted (Ctrl-C; a sweep writes the table of the
runs that finished).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ._io import os_error_message, prepare_output_dir
from .errors import AdaptarmError
from .status import exit_code

STUDIES = ("ge1997",)


def _prefer_headless_gl() -> None:
    """Ask for EGL (headless GL) unless ``MUJOCO_GL`` is set or mujoco is already imported (its backend
    is chosen at import). The command line owns its process's environment; the library never writes it."""
    import os

    if "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", "egl")


def _progress_factory(enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    def factory(label: str):
        bar = {"bar": None}

        def update(t, t_final):
            if bar["bar"] is None:
                bar["bar"] = tqdm(total=round(t_final, 6), desc=label, unit="s sim", leave=True,
                                  bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")
            b = bar["bar"]
            b.update(max(0.0, round(t, 6) - b.n))
            if t >= t_final - 1e-12:
                b.close()

        return update

    return factory


def _out_dir(path: str) -> Path:
    """The output folder, created and proven writable before any work starts."""
    return prepare_output_dir(path, "--out")


def _num(v, fmt: str) -> str:
    """A metric for the console: ``n/a`` where ``metrics.json`` has ``null`` (NaN or a window past the run)."""
    return "n/a" if v is None or not math.isfinite(v) else format(v, fmt)


def _save_or_say(what: str, path: Path, write) -> bool:
    """Run ``write()``; on an OS error say on stderr what was not written, and return False."""
    try:
        write()
        return True
    except OSError as exc:
        print(f"adaptarm: error: {what} not written: {os_error_message(exc, path)}", file=sys.stderr)
        return False


def cmd_reproduce(args) -> int:
    from .experiments.ge1997 import reproduce

    if not (args.t_final > 0 and args.t_final < float("inf")) or args.t_final > 1e9:
        raise AdaptarmError(f"--t-final: must be > 0 and at most 1e9 s, got {args.t_final}")
    if not (args.dt > 0 and args.dt < args.t_final):
        raise AdaptarmError(f"--dt: must be > 0 and shorter than the horizon, got {args.dt}")
    from .limits import check_run_size

    try:
        check_run_size(args.t_final, args.dt, 1, 2, 2)
    except AdaptarmError as exc:
        raise AdaptarmError(f"--dt/--t-final: {str(exc).partition(': ')[2]}") from None
    out = _out_dir(args.out)
    metrics = reproduce(out, t_final=args.t_final, dt=args.dt, elbow=args.elbow,
                        progress=_progress_factory(not args.quiet), figures=not args.no_figures,
                        learning=getattr(args, "learning", "gradient"))
    for name, m in metrics["cases"].items():
        print(f"{name:>12}: rms error {m['rms_error']:.4f} m, rms 4–10 s {_num(m.get('rms_error_4_10'), '.4f')} m,"
              f" ‖Ĝx‖ final rel. error {_num(m['gx_final_relative_error'], '.3f')}  [{m['status']}]")
    files = metrics.get("files", ["metrics.json"])
    print(f"wrote {len(files)} files to {out}: {', '.join(files)}")
    return max(exit_code(m["status"]) for m in metrics["cases"].values())


def _overrides(items) -> dict:
    """``--set FIELD=VALUE`` pairs as ``{field: value}``, each value read as a TOML value (``20``,
    ``[1, 2]``, ``"text"``, ``true``), a bare word as a string."""
    import tomllib

    out = {}
    for item in items:
        field, sep, text = item.partition("=")
        if not sep or not field.strip():
            raise AdaptarmError(f"--set: expected FIELD=VALUE (e.g. controller.K=20), got {item!r}")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        out[field.strip()] = value
    return out


def _set_base(base, items):
    """A sweep's or comparison's base scenario (a config or its mapping) with ``--set`` applied,
    validated; returned in the form it came."""
    from .experiments import parse_config, replace_fields

    if isinstance(base, dict):
        return replace_fields(parse_config(base), _overrides(items)).model_dump(mode="json")
    return replace_fields(base, _overrides(items))


def _learned_line(learned) -> str:
    """The summary line's payload estimate: "; payload +0.50 kg estimated 0.53 kg (settled in 1.2 s)"."""
    parts = []
    for p in (learned or {}).get("payload_estimate", []):
        settle = f"settled in {p['settle_s']:.2f} s" if p["settle_s"] == p["settle_s"] else "not settled within ±10 %"
        parts.append(f"payload {p['true']:+.3g} kg estimated {_num(p['estimate'], '.3g')} kg ({settle})")
    return ("; " + "; ".join(parts)) if parts else ""


def _bound_line(m) -> str:
    """The summary line's task-error bound: "; inside its bound (peak 0.93 of it)" or the samples outside."""
    if "bound_violations" not in m:
        return ""
    k = m["bound_violations"]
    peak = f"peak {m['bound_peak']:.3g} of it on axis {m['bound_peak_axis']}"
    return f"; inside its bound ({peak})" if k == 0 else f"; outside its bound in {k} samples ({peak})"


def cmd_simulate(args) -> int:
    from .experiments import build_scenario, load_config, run_scenario
    from .plots import scenario_figures
    from .results import tracking_metrics, tracking_verdict, write_json

    cfg = load_config(args.config)
    if args.set:
        from .experiments import replace_fields

        cfg = replace_fields(cfg, _overrides(args.set))
    scn = build_scenario(cfg)
    out = _out_dir(args.out)
    rerun = _rerun_target(args.rerun) if args.rerun else None  # checked before the run
    factory = _progress_factory(not args.quiet)
    res = run_scenario(scn, progress=factory(cfg.name) if factory else None)
    m = tracking_metrics(res, cfg.metrics.windows)
    tol = cfg.metrics.tolerance
    v = tracking_verdict(res, tol.position, tol.orientation, cfg.metrics.settle_time)
    m.update(v)
    m["start_warnings"] = list(scn.warnings)
    if "learned" in res.info:
        m["learned"] = res.info["learned"]
    verdict = {"ok": "tracking ok", "missed": f"tracking {v.get('tracking_detail', '')}", "n/a": "tracking n/a"}
    print(f"{cfg.name}: rms error {_num(m['rms_error'], '.4f')} m, max after 1 s {_num(m['max_error_after_1s'], '.4f')} m"
          f" [{res.status}, {verdict[v['tracking']]}]{_bound_line(m)}{_learned_line(res.info.get('learned'))}")
    saved = _save_or_say("result.npz (all signals)", out / "result.npz", lambda: res.save(out / "result.npz"))
    saved &= _save_or_say("metrics.json", out / "metrics.json",
                          lambda: write_json(out / "metrics.json", {"cases": {cfg.name: m}}))
    if not args.no_figures:
        saved &= _save_or_say("figures", out, lambda: scenario_figures(res, out, cfg.name))
    if rerun is not None:
        saved &= _save_or_say("Rerun recording", rerun, lambda: _write_rerun(res, rerun))
    if not saved:
        return 2
    if not res.ok:
        print(f"adaptarm: run stopped early: {res.status}: {res.message} (results up to then saved in {out})", file=sys.stderr)
    code = exit_code(res.status)
    if code == 0 and getattr(args, "strict", False) and (v["tracking"] != "ok" or scn.warnings):
        why = v.get("tracking_detail") or "; ".join(scn.warnings)
        print(f"adaptarm: --strict: {why} (results saved in {out})", file=sys.stderr)
        return 3
    return code


def cmd_plot(args) -> int:
    from .plots import scenario_figures
    from .results import load_result

    res = load_result(args.result)
    out = _out_dir(args.out)
    name = str(res.config.get("name", Path(args.result).stem))[:128] if isinstance(res.config, dict) else Path(args.result).stem
    made = scenario_figures(res, out, "".join(c for c in name if c.isprintable()))
    if not args.quiet:
        print(f"wrote {len(made)} figures to {out}")
    return 0


def cmd_animate(args) -> int:
    from .animate import animate, animate_3d, animate_mujoco, gl_backend_problem, is_planar
    from .results import load_result

    if args.renderer != "skeleton":
        _prefer_headless_gl()  # before anything imports mujoco: its GL backend is chosen then
    res = load_result(args.result)
    out = Path(args.out)
    prepare_output_dir(out.parent if str(out.parent) else ".", "--out")
    bar = None

    def progress(done, total):  # the bar appears with the first frame, after every check passed
        nonlocal bar
        if bar is None:
            from tqdm import tqdm

            bar = tqdm(total=total, desc="frames", unit="frame", leave=True)
        bar.update(done - bar.n)

    kw = dict(fps=args.fps, speed=args.speed, dpi=args.dpi, progress=None if args.quiet else progress)
    try:
        if is_planar(res):
            if args.renderer == "mujoco":
                print("note: planar arms are drawn in their plane (--renderer mujoco is for URDF and MJCF arms)",
                      file=sys.stderr)
            path = animate(res, out, **kw)
        else:  # any other arm in 3-D, its links from the robot model rebuilt from the result's config
            robot = _result_robot(res, args.result, "animate")
            problem = gl_backend_problem() if args.renderer != "skeleton" else ""
            if problem:
                print(f"note: MuJoCo's renderer is not available ({problem}): drawing the skeleton", file=sys.stderr)
            if args.renderer != "skeleton" and not problem:
                path, _ = animate_mujoco(res, out, robot, camera=args.camera, **kw)
            else:
                path, _ = animate_3d(res, out, robot.skeleton, **kw)
    finally:
        if bar is not None:
            bar.close()
    print(f"wrote {path}")
    return 0


def _result_robot(res, source, command: str):
    """The robot model a result was run with, rebuilt from its config, that can draw itself (``skeleton``)."""
    from .experiments import parse_config
    from .experiments.scenario import build_robot

    if not isinstance(res.config, dict) or "robot" not in res.config:
        raise AdaptarmError(f"{command}: {source} records no robot config to draw the arm from")
    cfg = parse_config(res.config)
    robot = build_robot(cfg.robot, cfg.solver)
    if not hasattr(robot, "skeleton"):
        raise AdaptarmError(f"{command}: cannot draw a {type(robot).__name__}")
    return robot


def _rerun_target(path: str, option: str = "--rerun") -> Path:
    """A recording's path, checked before any work: the extra installed, the suffix, a writable folder."""
    from .recording import _rr

    _rr()
    p = Path(path)
    if p.suffix.lower() != ".rrd":
        raise AdaptarmError(f"{option}: {p.name}: a Rerun recording is written as .rrd")
    prepare_output_dir(p.parent if str(p.parent) else ".", option)
    return p


def _write_rerun(res, path: Path) -> Path:
    from .animate import is_planar
    from .recording import write_recording

    skeleton = None if is_planar(res) else _result_robot(res, path, "view").skeleton
    return write_recording(res, path, skeleton)


def cmd_view(args) -> int:
    from .results import load_result

    res = load_result(args.result)
    path = _write_rerun(res, _rerun_target(args.out, "--out"))
    if not args.quiet:
        print(f"wrote {path} (open it with: rerun {path})")
    return 0


def cmd_schema(args) -> int:
    import json

    from .experiments.compare import CompareConfig
    from .experiments.config import ScenarioConfig
    from .experiments.sweep import SweepConfig

    if args.markdown:
        from .experiments.configdoc import config_reference

        sys.stdout.write(config_reference())
        return 0
    model = {"scenario": ScenarioConfig, "sweep": SweepConfig, "comparison": CompareConfig}[args.kind]
    print(json.dumps(model.model_json_schema(), indent=2, ensure_ascii=False))
    return 0


def cmd_sweep(args) -> int:
    from .experiments.sweep import load_sweep, run_sweep

    cfg, base = load_sweep(args.sweep)
    if args.set:
        base = _set_base(base, args.set)
    if args.workers is not None and args.workers < 1:
        raise AdaptarmError(f"--workers: must be >= 1, got {args.workers}")
    out = _out_dir(args.out)
    summary = run_sweep(cfg, base, out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    print(sweep_line(summary, out))
    if summary.get("figure_error"):
        print(f"adaptarm: warning: the sweep's figures were not drawn ({summary['figure_error']}); the table and"
              " summary.json are written", file=sys.stderr)
    return 0


def sweep_line(summary: dict, out: Path) -> str:
    """One line saying what a sweep did: run now, reused, and earlier records not reused."""
    st = ", ".join(f"{v} {k}" for k, v in sorted(summary["statuses"].items()))
    parts = [f"{summary['ran_now']} run now"]
    if summary["reused"]:
        parts.append(f"{summary['reused']} reused from earlier runs")
    if summary["not_reused"]:
        parts.append(f"{summary['not_reused']} earlier records not reused (the base scenario or adaptarm's version"
                     " changed)")
    if summary["damaged"]:
        parts.append(f"{summary['damaged']} damaged records rerun")
    return (f"{summary['name']}: {summary['runs']} runs ({'; '.join(parts)}): {st or 'none finished'}; "
            f"{summary['wall_s']:.1f} s; table {out / 'results.csv'}")


def cmd_compare(args) -> int:
    from .experiments.compare import load_comparison, run_comparison

    name, base, controllers = load_comparison(args.config)
    if args.set:
        base = _set_base(base, args.set)
    out = _out_dir(args.out)
    rows = run_comparison(name, base, controllers, out, progress=_progress_factory(not args.quiet))
    w = max(len(r["controller"]) for r in rows)
    print(f"{'controller':<{w}}  status     rms err   after change  peak |τ|")
    for r in rows:
        print(f"{r['controller']:<{w}}  {r['status']:<9} {r['rms_error']:8.4f}   {r['rms_error_after_change']:10.4f}  {r['peak_torque']:8.1f}")
    print(f"wrote {out / 'comparison.csv'} and figures")
    return 0


def cmd_plants(args) -> int:
    from .experiments import load_config, replace_fields
    from .experiments.plants import check_rows_ran, plants_table, run_plants
    from .results import write_json

    cfg = load_config(args.config)
    if args.set:
        cfg = replace_fields(cfg, _overrides(args.set))
    out = _out_dir(args.out) if args.out else None
    rows = [r.strip() for r in args.plants.split(",") if r.strip()] if args.plants else None
    found = run_plants(cfg, rows, progress=_progress_factory(not args.quiet))
    check_rows_ran(found)
    table = plants_table(found, cfg.metrics.windows)
    print(f"{cfg.name} on every plant ({cfg.solver.t_final:g} s, control period {cfg.solver.control_dt * 1e3:g} ms):")
    print(table)
    if out is not None:
        ok = _save_or_say("plants.json", out / "plants.json", lambda: write_json(out / "plants.json",
                                                                                  {"scenario": cfg.name, "rows": found}))
        ok &= _save_or_say("plants.md", out / "plants.md", lambda: (out / "plants.md").write_text(table + "\n"))
        if not ok:
            return 2
    return 0


def cmd_stress(args) -> int:
    from .experiments.stress import run_stress

    out = _out_dir(args.out)
    summary = run_stress(out, progress=_progress_factory(not args.quiet))
    w = max(len(e["name"]) for e in summary["cases"])
    print(f"{'case':<{w}}  {'status':<9} {'pass':<4}  criterion")
    for e in summary["cases"]:
        print(f"{e['name']:<{w}}  {e['status']:<9} {'yes' if e['passed'] else 'NO':<4}  {e['criterion']}")
    print(f"{summary['passed']} passed, {summary['failed']} failed; wrote {out / 'stress.json'}")
    return 0 if summary["failed"] == 0 else 1


def cmd_tune(args) -> int:
    from .experiments.tune import run_tune

    if args.trials < 1:
        raise AdaptarmError(f"--trials: must be >= 1, got {args.trials}")
    if args.workers is not None and args.workers < 1:
        raise AdaptarmError(f"--workers: must be >= 1, got {args.workers}")
    overrides = _overrides(args.set) if args.set else None
    if overrides:  # refused before the study opens or a bar is drawn
        from .experiments import load_config, replace_fields

        replace_fields(load_config(args.config), {k: v for k, v in overrides.items() if not k.startswith("tune.")})
    out = _out_dir(args.out)
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=args.trials, desc="trials", unit="trial", leave=True)

    def progress(done, total):
        bar.update(done - bar.n)

    try:
        s = run_tune(args.config, out, args.trials, workers=args.workers or 1, storage=args.storage,
                     scheduler=args.scheduler, progress=progress if bar is not None else None,
                     overrides=overrides)
    finally:
        if bar is not None:
            bar.close()
    line = (f"{s['trials']} trials in the study ({s['added']} added now in {s['wall_s']:.0f} s): {s['complete']} complete,"
            f" {s['pruned']} pruned, {s['failed']} failed")
    if "best_trial" in s:
        line += (f"; best: trial {s['best_trial']}, objective {s['best_value']:.4g}"
                 f" (rms error {s['best_rms_error'] * 1000:.2f} mm"
                 + (f", {s['best_rms_orientation_error'] * 1000:.2f} mrad" if s.get("best_rms_orientation_error") else "")
                 + f"); wrote {out / 'best.toml'}, trials.csv, history.png")
    else:
        line += "; no trial completed yet"
    print(line)
    return 0 if "best_trial" in s else 1


def cmd_bench(args) -> int:
    from .bench import run_bench

    out = _out_dir(args.out)
    if args.sweep_runs is not None and args.sweep_runs < 1:
        raise AdaptarmError(f"--sweep-runs: must be >= 1, got {args.sweep_runs}")
    if args.workers is not None and args.workers < 1:
        raise AdaptarmError(f"--workers: must be >= 1, got {args.workers}")
    if args.tail_steps is not None and args.tail_steps < 1:
        raise AdaptarmError(f"--tail-steps: must be >= 1, got {args.tail_steps}")
    only = None
    if args.parts is not None:
        from .bench import PARTS

        only = [p.strip() for p in args.parts.split(",") if p.strip()]
        unknown = [p for p in only if p not in PARTS]
        if unknown or not only:
            raise AdaptarmError(f"--parts: unknown part {unknown[0]!r}; expected a comma-separated list of "
                                f"{', '.join(PARTS)}" if unknown else f"--parts: name at least one of {', '.join(PARTS)}")
    say = None if args.quiet else (lambda msg: print(f"adaptarm bench: {msg}", file=sys.stderr, flush=True))
    res = run_bench(out, quick=args.quick, sweep_runs=args.sweep_runs, workers=args.workers,
                    tail_steps=args.tail_steps, tail_sched=args.tail_sched, only=only, progress=say)
    if res.get("tail_sched") and args.tail_sched == "fifo" and not res["tail_sched"].startswith("SCHED_FIFO"):
        print(f"adaptarm bench: --tail-sched fifo: the tail loops ran with {res['tail_sched']}", file=sys.stderr)
    m = res["machine"]
    print(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}, numba {m['numba']}")
    print(res["table"])
    print(f"wrote {out / 'bench.json'}, {out / 'bench.md'}" + (f", {out / 'scaling.png'}" if "scaling_plot" in res else ""))
    return 0


def cmd_export(args) -> int:
    from .controllers.export_c import export_c
    from .experiments import build_scenario, load_config, replace_fields

    cfg = load_config(args.config)
    if args.set:
        cfg = replace_fields(cfg, _overrides(args.set))
    scn = build_scenario(cfg)
    period, own = _run_period(scn)
    dt = period if args.dt is None else args.dt
    if not (math.isfinite(dt) and dt > 0):
        raise AdaptarmError(f"--dt: must be a positive number of seconds, got {dt}")
    if args.dt is not None and own and not math.isclose(dt, period, rel_tol=1e-12):
        raise AdaptarmError(f"--dt: {dt:g} s, but the scenario's controller runs every {period:g} s (the"
                            f" {cfg.solver.plant} plant's own period): its weights would integrate at the wrong rate;"
                            " omit --dt")
    out = _out_dir(args.out)
    h, c = export_c(scn.controller, out, dt)
    if not args.quiet:
        print(f"wrote {h} and {c} ({scn.controller.n} joints, {scn.controller.m} task rows,"
              f" {scn.controller.n_weights} weights, step {dt:g} s)")
    return 0


def _run_period(scn) -> tuple[float, bool]:
    """The period the scenario's controller runs at, and whether the plant sets it: a plant kind with its
    own rate (a Gymnasium env's frame_skip × timestep) says so once built; else ``solver.control_dt``."""
    from .sim.kinds import close_plant, control_period, plant_kind

    s = scn.config.solver
    kind = plant_kind(s.plant)
    if not kind.own_rate:
        return float(s.control_dt), False
    plant = kind.build(s, scn.plant, getattr(scn.config.robot, "path", None))
    try:
        return control_period(s, plant), True
    finally:
        close_plant(plant)


def cmd_robot(args) -> int:
    import json

    from .errors import ConfigError
    from .experiments.robot_info import format_robot_info, robot_info

    q = None
    if args.q is not None:
        try:
            q = [float(v) for v in args.q.split(",")]
        except ValueError:
            raise ConfigError("--q", f"expected comma-separated numbers, got {args.q!r}") from None
    lock = {}
    for item in args.lock:
        name, sep, text = item.partition("=")
        try:
            lock[name.strip()] = float(text)
        except ValueError:
            raise ConfigError("--lock", f"expected JOINT=VALUE with a number, got {item!r}") from None
        if not sep or not name.strip():
            raise ConfigError("--lock", f"expected JOINT=VALUE, got {item!r}")
    info = robot_info(args.robot, frame=args.frame, control_dt=args.control_dt, q=q, lock=lock or None)
    from .results import json_safe

    # strict JSON: no Infinity for a joint without limits (null), as metrics.json writes it
    print(json.dumps(json_safe(info), indent=2, allow_nan=False) if args.json else format_robot_info(info))
    return 0


EXIT_CODES = ("exit codes: 0 success; 1 a run ended early (diverged, non-finite, failed — what it computed is"
              " saved); 2 a user or file-system error (bad config, bad file, missing extra, unwritable output,"
              " a size past the limits), one line on stderr; 3 simulate --strict: the run ended but missed its"
              " tracking tolerance or its start drew a warning; 130 interrupted (Ctrl-C)")


def _parser_reproduce(sub) -> None:
    r = sub.add_parser("reproduce", help="reproduce a paper's study (figures and metrics)",
                       description="Reproduce a paper's simulation study into a results folder.")
    r.add_argument("study", choices=STUDIES, help="which study: ge1997 = Ge, Hang & Woon (1997), Figs. 2–10")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--t-final", type=float, default=10.0, help="horizon in seconds (default 10, as in the paper)")
    r.add_argument("--dt", type=float, default=1e-3, help="RK4 step in seconds (default 0.001)")
    r.add_argument("--elbow", choices=("positive", "negative"), default="positive",
                   help="initial elbow branch: sign of q2 (default positive: q(0) = (0, π/2))")
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    r.add_argument("--no-figures", action="store_true", help="skip the figures (metrics and results only)")
    r.add_argument("--learning", choices=("gradient", "composite"), default="gradient",
                   help="composite: add a third case, Case 2 with composite learning")
    r.set_defaults(func=cmd_reproduce)


def _parser_simulate(sub) -> None:
    s = sub.add_parser("simulate", help="run a scenario from a TOML config",
                       description="Run a scenario from a TOML file; writes result.npz, metrics.json and figures.")
    s.add_argument("config", help="scenario TOML file (see configs/)")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--no-figures", action="store_true", help="skip the figures")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="change one field of the config, validated like the file (repeatable), e.g. --set controller.K=20")
    s.add_argument("--strict", action="store_true",
                   help="exit 3 when the run ends but misses metrics.tolerance, or its start drew a warning")
    s.add_argument("--rerun", metavar="FILE.rrd", help="also write a Rerun recording of the run (extra 'rerun')")
    s.set_defaults(func=cmd_simulate)


def _parser_plot(sub) -> None:
    pl = sub.add_parser("plot", help="the figures of a saved result (RESULT.npz) again",
                        description="Re-draw the figures that simulate makes from a saved result file.")
    pl.add_argument("result", help="a result file written by simulate, reproduce, compare or stress (.npz)")
    pl.add_argument("--out", required=True, help="output directory for the figures")
    pl.add_argument("--quiet", action="store_true", help="no summary line (errors still go to stderr)")
    pl.set_defaults(func=cmd_plot)


def _parser_animate(sub) -> None:
    an = sub.add_parser("animate", help="an animation of an arm tracking its reference (GIF or MP4; 3-D for spatial arms)",
                        description="Animate a saved result: links, reference path, tip trace (planar arms in their"
                                    " plane, URDF and MJCF arms in 3-D).")
    an.add_argument("result", help="a result file (.npz) written by simulate, reproduce, compare or stress")
    an.add_argument("--out", required=True, help="the animation file: .gif (Pillow) or .mp4 (needs ffmpeg)")
    an.add_argument("--fps", type=float, default=20.0, help="frames per second of video (default 20)")
    an.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second of video (default 1)")
    an.add_argument("--dpi", type=int, default=80, help="resolution (default 80: 400 × 400 pixels)")
    an.add_argument("--renderer", choices=("auto", "mujoco", "skeleton"), default="auto",
                    help="URDF and MJCF arms: MuJoCo's offscreen renderer (needs a GL backend: EGL or OSMesa, set by"
                         " MUJOCO_GL) or a 3-D skeleton; auto (default): MuJoCo where it can render, else the skeleton")
    an.add_argument("--camera", choices=("path", "arm"), default="path",
                    help="MuJoCo renderer: frame the task path (default: the reference and the tip's trace fill the"
                         " view) or the whole arm")
    an.add_argument("--quiet", action="store_true", help="no progress bar")
    an.set_defaults(func=cmd_animate)


def _parser_view(sub) -> None:
    vw = sub.add_parser("view", help="a saved result as a Rerun recording (.rrd): the arm and every signal on one timeline",
                        description="Write a Rerun recording of a saved result: the arm posed at every sample, the"
                                    " reference and the tip's trace, every signal as a scalar, payload events"
                                    " (extra 'rerun'; open it with `rerun FILE.rrd`).")
    vw.add_argument("result", help="a result file (.npz) written by simulate, reproduce, compare or stress")
    vw.add_argument("--out", required=True, help="the recording file (.rrd)")
    vw.add_argument("--quiet", action="store_true", help="no summary line")
    vw.set_defaults(func=cmd_view)


def _parser_schema(sub) -> None:
    sc = sub.add_parser("schema", help="the JSON Schema of a config file (for editors and validators)",
                        description="Print the JSON Schema of a scenario, sweep or comparison file.")
    sc.add_argument("kind", nargs="?", choices=("scenario", "sweep", "comparison"), default="scenario",
                    help="which file (default: scenario)")
    sc.add_argument("--markdown", action="store_true",
                    help="print the reference of every file kind as Markdown instead (docs/config.md)")
    sc.add_argument("--quiet", action="store_true", help="accepted as by every command (the schema is the output)")
    sc.set_defaults(func=cmd_schema)


def _parser_sweep(sub) -> None:
    w = sub.add_parser("sweep", help="sweep config fields (grid, random, Latin hypercube); resumable",
                       description="Run a parameter sweep; killed and restarted with the same command, it resumes.")
    w.add_argument("sweep", help="sweep TOML file (see configs/sweep_ge1997_gains.toml)")
    w.add_argument("--out", required=True, help="output directory (runs/, results.csv, figures)")
    w.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    w.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask cluster at ADDRESS (e.g. tcp://host:8786; extra 'distributed')")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="change one field of the base scenario, validated like the file (repeatable)")
    w.set_defaults(func=cmd_sweep)


def _parser_compare(sub) -> None:
    c = sub.add_parser("compare", help="run several controllers on one scenario (comparison.csv + figures)",
                       description="Run every controller of a comparison file on its base scenario.")
    c.add_argument("config", help="comparison TOML file (see configs/compare_ge1997.toml)")
    c.add_argument("--out", required=True, help="output directory")
    c.add_argument("--quiet", action="store_true", help="no progress bars")
    c.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="change one field of the base scenario, validated like the file (repeatable)")
    c.set_defaults(func=cmd_compare)


def _parser_plants(sub) -> None:
    pt = sub.add_parser("plants", help="one URDF scenario on every plant (own, MuJoCo, PyBullet, Drake): tracking and"
                        " dynamics consistency side by side",
                        description="Run a scenario unchanged on each plant kind, sampled under the same hold, and"
                        " measure each plant's dynamics against the robot model along the run.")
    pt.add_argument("config", help="scenario TOML file of a URDF arm (e.g. configs/ur5_circle.toml)")
    pt.add_argument("--plants", default=None, metavar="P1,P2,…",
                    help="rows to run: own, mujoco, pybullet, drake, drake-continuous (default: all; a plant whose"
                    " extra is missing is a row that names it)")
    pt.add_argument("--out", default=None, help="also write plants.json and plants.md here")
    pt.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="change one field of the config first, validated like the file (repeatable)")
    pt.add_argument("--quiet", action="store_true", help="no progress bars")
    pt.set_defaults(func=cmd_plants)


def _parser_stress(sub) -> None:
    st = sub.add_parser("stress", help="fixed seeded stress suite (noise, saturation, disturbances, singularity…)",
                        description="Run the stress suite; writes stress.json and one result file per case.")
    st.add_argument("--out", required=True, help="output directory")
    st.add_argument("--quiet", action="store_true", help="no progress bars")
    st.set_defaults(func=cmd_stress)


def _parser_tune(sub) -> None:
    tu = sub.add_parser("tune", help="find the paper's controller's gains for a scenario (Optuna; extra 'tune')",
                        description="Search K, Λ, Γ, Q, N (per row group) for a scenario; the study persists in OUT.")
    tu.add_argument("config", help="scenario TOML file (an optional [tune] table sets the search)")
    tu.add_argument("--trials", type=int, required=True, help="trials to add to the study")
    tu.add_argument("--out", required=True, help="output directory (tune.db, best.toml, trials.csv, history.png)")
    tu.add_argument("--workers", type=int, default=None, help="worker processes sharing the study (default 1)")
    tu.add_argument("--storage", default=None, metavar="URL",
                    help="an Optuna storage URL shared by several tune processes (default: sqlite in OUT)")
    tu.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run the trials on a Dask cluster at ADDRESS (extra 'distributed'; the storage must be"
                         " reachable from its workers)")
    tu.add_argument("--quiet", action="store_true", help="no progress bar")
    tu.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="change one field of the scenario (or of its [tune] table), validated like the file (repeatable)")
    tu.set_defaults(func=cmd_tune)


def _parser_export(sub) -> None:
    ex = sub.add_parser("export", help="the configured controller as C99 source (header + .c, libm only)",
                        description="Write the scenario's controller as self-contained, allocation-free C99.")
    ex.add_argument("config", help="scenario TOML file whose controller is exported")
    ex.add_argument("--out", required=True, help="output directory (adaptarm_controller.h, adaptarm_controller.c)")
    ex.add_argument("--dt", type=float, default=None,
                    help="sample period of adaptarm_step (default: solver.control_dt)")
    ex.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="change one field of the config first, validated like the file (repeatable)")
    ex.add_argument("--quiet", action="store_true", help="no summary line (errors still go to stderr)")
    ex.set_defaults(func=cmd_export)


def _parser_robot(sub) -> None:
    ro = sub.add_parser("robot", help="what an arm is: joints, limits, frames, mass, possible tasks, gains that pass",
                        description="Describe an arm (a registry name, a URDF or an MJCF file) before writing a config.")
    ro.add_argument("robot", metavar="NAME|FILE", help="an example-robot-data arm (ur5, panda, …) or a .urdf/.xml file")
    ro.add_argument("--frame", default=None, help="the end-effector frame (default: read off the URDF tree)")
    ro.add_argument("--control-dt", type=float, default=1e-3,
                    help="control period for the largest passing K (default 0.001 s)")
    ro.add_argument("--q", default=None, metavar="Q1,Q2,…",
                    help="the configuration the gains are computed near (default: neutral, inside the limits)")
    ro.add_argument("--lock", action="append", default=[], metavar="JOINT=VALUE",
                    help="hold a joint fixed at VALUE (rad or m) as robot.lock does (repeatable), e.g. the fingers")
    ro.add_argument("--json", action="store_true", help="print the report as JSON")
    ro.add_argument("--quiet", action="store_true", help="accepted as by every command (the report is the output)")
    ro.set_defaults(func=cmd_robot)


def _parser_bench(sub) -> None:
    b = sub.add_parser("bench", help="speed benchmarks against the numpy reference path (table + bench.json)",
                       description="Measure the compiled paths against the plain-numpy reference in the same run.")
    b.add_argument("--out", required=True, help="output directory (bench.json, bench.md, scaling.png)")
    b.add_argument("--quick", action="store_true", help="fewer repeats and a 100-run sweep (a smoke run)")
    b.add_argument("--sweep-runs", type=int, default=None, help="runs in the sweep benchmark (default 1000)")
    b.add_argument("--workers", type=int, default=None, help="worker processes for the sweep (default: one per core)")
    b.add_argument("--tail-sched", choices=("default", "fifo"), default="default",
                   help="the paced tail loops' scheduling: the process as it is, or SCHED_FIFO priority 80 pinned to one"
                   " core (a real-time control thread's; needs the privilege to set it, else said and not applied)")
    b.add_argument("--tail-steps", type=int, default=None, metavar="N",
                   help="periods of each paced 1 kHz tail-latency loop (default 100000: 100 s per path; 1000000 for"
                   " a long run's p99.99)")
    from .bench import PARTS  # numpy and the project's I/O only: the parser stays light

    b.add_argument("--parts", default=None, metavar="A,B",
                   help=f"run only these parts, of: {', '.join(PARTS)} (first: the first runs from an empty numba"
                   " cache; default: all)")
    b.add_argument("--quiet", action="store_true", help="no progress lines")
    b.set_defaults(func=cmd_bench)


#: the subcommands, in the order `adaptarm --help` lists them: each builds its own parser
SUBCOMMANDS = (_parser_reproduce, _parser_simulate, _parser_plot, _parser_animate, _parser_view, _parser_schema, _parser_sweep,
               _parser_compare, _parser_plants, _parser_stress, _parser_tune, _parser_export, _parser_robot, _parser_bench)


def build_parser() -> argparse.ArgumentParser:
    from ._version import __version__

    p = argparse.ArgumentParser(prog="adaptarm", description="Adaptive neural-network control of robot manipulators in task space.",
                                epilog=EXIT_CODES)
    p.add_argument("--version", action="version", version=f"adaptarm {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return p


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    kind = "note" if category.__name__ in ("CompileNotice", "FallbackWarning") else "warning"
    print(f"adaptarm: {kind}: {message}", file=sys.stderr)


def _quiet_stdout() -> None:
    """Point stdout at the null device, so that the interpreter's last flush at exit meets no closed pipe."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real stdout (an embedding host): nothing to quiet
        pass


def main(argv=None) -> int:
    import warnings

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():  # restored on return: a caller's own hook is left as it was
            warnings.showwarning = _one_line_warning  # library warnings (e.g. a stability margin) as one line
            code = args.func(args)
            sys.stdout.flush()  # here, not at exit: a closed pipe is then met by the handler below
            return code
    except AdaptarmError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"adaptarm: error: {msg}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader of stdout went away (`adaptarm … | head`): nothing to report
        _quiet_stdout()
        return 1
    except OSError as exc:  # a file system refusal (permissions, disk full, a file where a folder should be)
        print(f"adaptarm: error: {os_error_message(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        print("adaptarm: error: out of memory (see the size limits in adaptarm.limits)", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        detail = f": {exc}" if str(exc) else ""
        print(f"adaptarm: interrupted{detail}", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
