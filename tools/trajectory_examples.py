"""The shipped trajectory examples, adaptive and with adaptation off: the table of the README and docs/trajectories.md.

    python tools/trajectory_examples.py [--out results/trajectories]

Runs ``configs/ur5_pick_place.toml`` (UR5 in MuJoCo, six-waypoint pose spline, 1 kg picked at
3.5 s), ``configs/panda_replay.toml`` (Panda in MuJoCo replaying a noisy, irregularly sampled CSV)
and ``configs/ge1997_sines.toml`` (the paper's arm on a sum of sines), each as shipped and with
``controller.adapt = false``, and prints the rms position error over each example's stated window
(after the payload for the pick-and-place, the second half for the replay, after the payload for
the sines), the rms orientation error over the same window for the pose task, and the ratio
off/adaptive. Writes ``trajectory_examples.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = [("ur5_pick_place", (3.5, 10.0), "after the payload (3.5–10 s)"),
            ("panda_replay", (5.0, 10.0), "second half (5–10 s)"),
            ("ge1997_sines", (4.0, 10.0), "after the payload (4–10 s)")]


def _window_rms(res, a, b):
    t = res.t
    sel = (t >= a) & (t <= b)
    k = int(res.info.get("position_dims", res.signals["x"].shape[1]))
    pos = float(np.sqrt(np.mean(res.error_norm[sel] ** 2)))
    e = res.signals["e"]
    ori = float(np.sqrt(np.mean(np.sum(e[sel, k:] ** 2, axis=1)))) if e.shape[1] > k else None
    return pos, ori


def main(argv=None) -> int:
    from adaptarm.experiments import build_scenario, load_config, replace_fields, run_scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/trajectories")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for name, (a, b), what in EXAMPLES:
        cfg = load_config(ROOT / "configs" / f"{name}.toml")
        row = {"window": [a, b], "window_text": what}
        for label, c in (("adaptive", cfg), ("off", replace_fields(cfg, {"controller.adapt": False}))):
            res = run_scenario(build_scenario(c))
            pos, ori = _window_rms(res, a, b)
            row[label] = {"status": res.status, "rms_position_m": pos, "rms_orientation_rad": ori,
                          "reference": {k: v for k, v in res.info.get("reference", {}).items() if k != "waypoints"}}
        row["off_over_adaptive"] = row["off"]["rms_position_m"] / row["adaptive"]["rms_position_m"]
        rows[name] = row
    (out / "trajectory_examples.json").write_text(json.dumps(rows, indent=1))
    print("| example | window | rms position, adaptive | rms orientation, adaptive | adaptation off | off / adaptive |")
    print("|---|---|---|---|---|---|")
    for name, r in rows.items():
        ad, off = r["adaptive"], r["off"]
        ori = f"{ad['rms_orientation_rad'] * 1000:.2f} mrad" if ad["rms_orientation_rad"] is not None else "–"
        print(f"| `{name}` | {r['window_text']} | {ad['rms_position_m'] * 1000:.2f} mm | {ori} |"
              f" {off['rms_position_m'] * 1000:.1f} mm | {r['off_over_adaptive']:.1f}× |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
