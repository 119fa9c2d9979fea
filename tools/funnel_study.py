"""The funnel at scale: the 1,000 randomized UR5 runs of ``configs/sweep_ur5_funnel.toml``, with the funnel and
with the paper's law on the same points, and the error envelopes.

    python tools/funnel_study.py [--runs N] [--workers W] [--out results/funnel_study]

Each point of the shipped sweep (its seeded random sampling: payload 0–2 kg at a random time, a start
offset of up to ±0.02 rad per joint, a fresh sensor-noise draw; the real UR5's torque limits) runs twice,
``controller.constraints.enforce`` true and false, with everything else equal. Per run it keeps the
metrics of ``adaptarm.results.tracking_metrics`` (``bound_violations``: samples where some position axis
is outside the funnel; ``joint_limit_violations``) and the envelope max_i |e_i(t)|/ρ_i(t) every 10 ms.
Writes ``study.json`` (every run's metrics), ``table.md`` (the counts) and ``envelopes.png`` (the median,
the 99th percentile and the largest normalised error over the runs against time, both laws) into
``--out``. ``--runs N`` runs the first N points only (the table says how many ran).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "configs" / "sweep_ur5_funnel.toml"
EVERY = 10  # envelope samples: every 10th recorded sample (10 ms)


def _one(job):
    """One run: ``(index, enforce, metrics, envelope)``."""
    import warnings

    from adaptarm.experiments import build_scenario, parse_config, replace_fields, run_scenario
    from adaptarm.results import tracking_metrics

    i, enforce, base, point = job
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the margins' 88 % note, once per run
        cfg = replace_fields(parse_config(base), {**point, "controller.constraints.enforce": enforce})
        res = run_scenario(build_scenario(cfg))
    m = tracking_metrics(res, cfg.metrics.windows)
    b = res.signals["bound"]
    with np.errstate(invalid="ignore"):
        env = np.nanmax(np.abs(res.signals["e"]) / b, axis=1)[::EVERY]
    keep = {k: m[k] for k in ("status", "rms_error", "max_error_after_1s", "bound_violations", "bound_peak",
                              "joint_limit_violations", "joint_margin_min") if k in m}
    keep["max_torque"] = m["max_torque"]
    return i, enforce, keep, env.astype(np.float32), res.t[::EVERY]


def main(argv=None) -> int:
    from adaptarm.experiments.sweep import load_sweep, sweep_points

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=None, help="run the first N points of the sweep (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="results/funnel_study")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sweep, base = load_sweep(SWEEP)
    points = sweep_points(sweep)[: args.runs]
    jobs = [(i, enforce, base, p) for i, p in enumerate(points) for enforce in (True, False)]
    runs = {True: [None] * len(points), False: [None] * len(points)}
    env = {True: [None] * len(points), False: [None] * len(points)}
    t_env = None
    wall0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for k, (i, enforce, m, e, t) in enumerate(pool.map(_one, jobs, chunksize=4)):
            runs[enforce][i], env[enforce][i], t_env = m, e, t
            if (k + 1) % 100 == 0:
                print(f"{k + 1}/{len(jobs)} runs, {time.perf_counter() - wall0:.0f} s", file=sys.stderr)
    wall = time.perf_counter() - wall0
    rows = []
    for enforce, label in ((True, "funnel (enforce = true)"), (False, "the paper's law (enforce = false)")):
        ms = runs[enforce]
        ok = sum(m["status"] == "success" for m in ms)
        viol = [m["bound_violations"] for m in ms]
        rows.append({"law": label, "runs": len(ms), "success": ok,
                     "runs_with_violations": int(sum(v > 0 for v in viol)), "samples_outside": int(sum(viol)),
                     "worst_bound_peak": float(max(m["bound_peak"] for m in ms)),
                     "median_bound_peak": float(np.median([m["bound_peak"] for m in ms])),
                     "runs_with_joint_violations": int(sum(m.get("joint_limit_violations", 0) > 0 for m in ms)),
                     "median_rms_error_mm": 1000 * float(np.median([m["rms_error"] for m in ms])),
                     "worst_max_error_after_1s_mm": 1000 * float(max(m["max_error_after_1s"] for m in ms)),
                     "peak_torque_Nm": [float(v) for v in np.max([m["max_torque"] for m in ms], axis=0)]})
    lines = [f"{len(points)} randomized runs of configs/sweep_ur5_funnel.toml per law (seed {sweep.sampling.seed}),"
             f" {wall:.0f} s wall on {args.workers} workers", "",
             "| law | runs | success | runs outside the funnel | samples outside | worst peak \\|e\\|/ρ | median peak"
             " | runs past a joint limit | median rms error (mm) | worst max error after 1 s (mm) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['law']} | {r['runs']} | {r['success']} | {r['runs_with_violations']} | {r['samples_outside']}"
                     f" | {r['worst_bound_peak']:.3f} | {r['median_bound_peak']:.3f} | {r['runs_with_joint_violations']}"
                     f" | {r['median_rms_error_mm']:.2f} | {r['worst_max_error_after_1s_mm']:.2f} |")
    (out / "table.md").write_text("\n".join(lines) + "\n")
    (out / "study.json").write_text(json.dumps({"rows": rows, "points": points, "runs": {
        "funnel": runs[True], "unconstrained": runs[False]}, "wall_s": wall}, indent=1))
    _figure(t_env, env, out / "envelopes.png", len(points))
    print("\n".join(lines))
    return 0


def _figure(t, env, path, n):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.2), layout="constrained")
    ax = fig.add_subplot()
    for enforce, colour, label in ((False, "C3", "the paper's law"), (True, "C0", "funnel")):
        E = np.array([e for e in env[enforce]], dtype=float)
        ax.fill_between(t, np.percentile(E, 1, axis=0), np.percentile(E, 99, axis=0), color=colour, alpha=0.2, lw=0,
                        label=f"{label}: 1–99 % of runs")
        ax.plot(t, np.median(E, axis=0), colour, lw=1.2, label=f"{label}: median")
        ax.plot(t, E.max(axis=0), colour, lw=0.7, ls="--", label=f"{label}: largest")
    ax.axhline(1.0, color="k", lw=1.0)
    ax.text(t[-1], 1.02, "funnel edge", ha="right", va="bottom", fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("max$_i$ |e$_i$(t)| / ρ$_i$(t)  (position axes)")
    ax.set_title(f"UR5, MuJoCo, real torque limits: {n} randomized runs per law")
    ax.legend(fontsize=7, ncol=2, loc="lower left")
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
