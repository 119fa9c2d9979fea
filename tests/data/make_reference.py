"""Regenerate ``ge1997_reference.npz``: the paper's study (both cases, 10 s, RK4, dt = 1 ms) on the
numpy reference path, every 10th sample of the signals the study reports, and the final state
(q, q̇ and all 1,400 weights).

Run from the repository root: ``python tests/data/make_reference.py``. The file pins the study's
trajectories and weights (``tests/test_reference_run.py``); regenerate it only when a change to
the equations is intended, and say so in the commit.
"""

from pathlib import Path

import numpy as np

from adaptarm import __version__
from adaptarm.experiments import build_scenario, ge1997_config
from adaptarm.sim import simulate

SIGNALS = ("e", "tau", "r", "Fx", "Dx_hat_norm", "Cx_hat_norm", "Gx_hat", "weight_norm")


def main():
    out = {}
    for case in (1, 2):
        scn = build_scenario(ge1997_config(case))
        res = simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=10.0, dt=1e-3,
                       events=scn.events, backend="numpy")
        assert res.ok, res.message
        out[f"case{case}.t"] = res.t[::10]
        for k in SIGNALS:
            out[f"case{case}.{k}"] = res.signals[k][::10]
        out[f"case{case}.final_state"] = res.final_state
    out["provenance"] = np.array(f"adaptarm {__version__}, numpy path, RK4 dt=1e-3, 10 s, every 10th sample")
    path = Path(__file__).with_name("ge1997_reference.npz")
    np.savez_compressed(path, **out)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
