"""Writes configs/data/panda_demo.csv: a recorded-style flange trajectory for the Panda replay example.

A figure-eight in the horizontal plane with a slow rise, faded in from rest over the first 2 s, as a
recording would come off an arm: sampled at irregular intervals (5–15 ms) and with 0.5 mm of sensor
noise on every coordinate (seeded, so the shipped file is this script's output). Coordinates are
displacements from the first sample; the config moves them to the arm's start (``origin = "start"``).

    python tools/make_panda_demo.py
"""

from pathlib import Path

import numpy as np


def main() -> None:
    rng = np.random.default_rng(20261217)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.015, 2000))])
    t = t[t <= 10.0]
    fade = np.where(t < 2.0, 0.5 * (1.0 - np.cos(np.pi * t / 2.0)), 1.0)
    x = fade * 0.05 * np.sin(0.5 * np.pi * t)
    y = fade * 0.03 * np.sin(1.0 * np.pi * t)
    z = fade * 0.02 * (1.0 - np.cos(0.25 * np.pi * t))
    pos = np.column_stack([x, y, z]) + rng.normal(scale=5e-4, size=(t.size, 3))
    out = Path(__file__).resolve().parents[1] / "configs" / "data" / "panda_demo.csv"
    lines = ["t,x,y,z"] + [f"{a:.6f},{b:.6f},{c:.6f},{d:.6f}" for a, (b, c, d) in zip(t, pos)]
    out.write_text("\n".join(lines) + "\n")
    print(f"{out}: {t.size} samples over {t[-1]:.2f} s")


if __name__ == "__main__":
    main()
