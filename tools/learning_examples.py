"""What the networks learn, by law and by warm start: the table of docs/learning.md.

    python tools/learning_examples.py [--out results/learning]

Runs ``configs/ge1997_lattice.toml`` (the paper's arm, circle and payload with a lattice layout) with
the gradient laws (5.6)–(5.8), with composite learning (instantaneous, and the memory form with
κ = 0.1, λ_m = 0.2/s), and twice more from the previous run's final
weights (``controller.networks.initial``); and ``configs/ge1997_sines.toml`` with the lattice layout's
networks and gains, gradient and composite (λ_f = 10/s and 2/s), and over 30 s in place of 10; and, with
the extras urdf and mujoco, ``configs/ur5_circle.toml`` (the UR5 pose circle in MuJoCo, 2 kg at 4 s) cold,
twice warm-started and with composite learning, and its layout's best fit on the own plant's model. Prints per run the rms tracking error over 0–4 s and 1–4 s
(the start's 0.2 m offset alone gives ~0.03 m over 0–4 s), the learned-model errors of the last 2 s
(rms ‖D̂_x − D_x‖ / rms ‖D_x‖, the same for C_x, the Coriolis force C_x ẋ and G_x), the held-out errors at
states near the path, the layout's best fit of the plant's own D_x, C_x, G_x at the run's states (what no
law can get below), the wall time of each run,
and the payload estimate with its settling time. Writes ``learning_examples.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _rms(res, a, b):
    m = (res.t >= a) & (res.t < b)
    return float(np.sqrt(np.mean(res.error_norm[m] ** 2)))


def main(argv=None) -> int:
    from adaptarm.experiments import build_scenario, load_config, replace_fields, run_scenario
    from adaptarm.learning import held_out_errors, representation_errors

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/learning")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lattice = load_config(ROOT / "configs" / "ge1997_lattice.toml")
    sines = load_config(ROOT / "configs" / "ge1997_sines.toml")
    sines = replace_fields(sines, {"controller": lattice.controller.model_dump(mode="json")})
    runs = []

    def run(label, cfg, *, checks=True):
        """One run and its row; ``checks`` adds the held-out check and the layout's best fit (the own plant's model)."""
        t0 = time.perf_counter()
        scn = build_scenario(cfg)
        res = run_scenario(scn)
        held = fit = None
        if checks:
            final = scn.events[-1].apply(scn.plant) if scn.events else scn.plant
            held = held_out_errors(scn.controller, final, res)
            loaded = {0.0: scn.plant, **{float(getattr(ev.apply(scn.plant), "payload", 0.0)): ev.apply(scn.plant)
                                         for ev in scn.events}}
            fit = representation_errors(scn.controller, lambda m: loaded[m], res)
        learned = res.info["learned"]
        pay = learned["payload_estimate"][0] if learned["payload_estimate"] else {}
        row = {"run": label, "status": res.status, "rms_0_4": _rms(res, 0, 4), "rms_1_4": _rms(res, 1, 4),
               "rms_4_10": _rms(res, 4, 10), "model_error_last_2s": learned["model_error_last_2s"], "held_out": held,
               "best_fit": fit, "payload_estimate": pay.get("estimate"), "payload_settle_s": pay.get("settle_s"),
               "backend": res.info.get("backend"), "wall_s": time.perf_counter() - t0}
        runs.append(row)
        me = row["model_error_last_2s"]
        checked = (f"held-out D {held['D']:.2f} Cẋ {held['Cv']:.2f} G {held['G']:.3f} | "
                   f"best fit D {fit['D']:.1e} C {fit['C']:.1e} G {fit['G']:.1e} | ") if checks else ""
        print(f"{label:34s} rms 0–4 {row['rms_0_4']:.4f} 1–4 {row['rms_1_4']:.4f} 4–10 {row['rms_4_10']:.4f} m | "
              f"last 2 s D {me['D']:.2f} C {me['C']:.2f} Cẋ {me['Cv']:.2f} G {me['G']:.3f} | {checked}"
              f"payload {row['payload_estimate'] or float('nan'):.3f} kg, settled {row['payload_settle_s']} s | "
              f"{row['backend']} {row['wall_s']:.1f} s", flush=True)
        return res

    path = out / "lattice_gradient.npz"
    run("circle, gradient", lattice).save(path)
    for i in (1, 2):
        warm = replace_fields(lattice, {"controller.networks.initial": str(path)})
        path = out / f"lattice_warm{i}.npz"
        run(f"circle, gradient, warm start {i}", warm).save(path)
    run("circle, composite", replace_fields(lattice, {"controller.learning": "composite"}))
    run("circle, composite with memory", replace_fields(lattice, {
        "controller.learning": "composite", "controller.composite.memory": True, "controller.composite.gain": 0.1,
        "controller.composite.forgetting": 0.2}))
    run("sines, gradient", sines)
    run("sines, composite", replace_fields(sines, {"controller.learning": "composite"}))
    slow_filter = {"controller.learning": "composite", "controller.composite.filter_bandwidth": 2.0}
    run("sines, composite, λ_f = 2/s", replace_fields(sines, slow_filter))
    # the same runs over 30 s (the payload from 4 s on): how far each law gets with more of the path
    run("sines, gradient, 30 s", replace_fields(sines, {"solver.t_final": 30.0}))
    run("sines, composite, λ_f = 2/s, 30 s", replace_fields(sines, {**slow_filter, "solver.t_final": 30.0}))
    # the UR5 pose circle in MuJoCo (2 kg payload at 4 s), if the extras are installed: cold, two warm starts,
    # composite learning (no held-out check or best fit here: the plant is MuJoCo's)
    import importlib.util

    if all(importlib.util.find_spec(m) for m in ("pinocchio", "mujoco")):
        ur5 = load_config(ROOT / "configs" / "ur5_circle.toml")

        path = out / "ur5_cold.npz"
        run("UR5 in MuJoCo, gradient", ur5, checks=False).save(path)
        for i in (1, 2):
            warm = replace_fields(ur5, {"controller.networks.initial": str(path)})
            path = out / f"ur5_warm{i}.npz"
            run(f"UR5 in MuJoCo, warm start {i}", warm, checks=False).save(path)
        run("UR5 in MuJoCo, composite", replace_fields(ur5, {"controller.learning": "composite"}), checks=False)
        # what the config's layout can represent of this arm: the same scenario on the own plant (its model)
        own = build_scenario(replace_fields(ur5, {"solver.plant": "internal"}))
        res = run_scenario(own)
        loaded = {0.0: own.plant, **{float(ev.apply(own.plant).payload): ev.apply(own.plant) for ev in own.events}}
        fit = representation_errors(own.controller, lambda m: loaded[m], res, every=50)
        runs.append({"run": "UR5 own plant, best fit", "best_fit": fit})
        print(f"{'UR5 (own plant), best fit':34s} D {fit['D']:.2f} C {fit['C']:.2f} G {fit['G']:.2f}", flush=True)
    else:
        print("(the UR5 rows need the extras urdf and mujoco)")
    (out / "learning_examples.json").write_text(json.dumps(runs, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
