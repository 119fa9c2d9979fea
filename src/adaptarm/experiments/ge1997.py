"""The paper's simulation study (Section VI): the 2-link arm tracking a circle.

``x_d = (1 + 0.2 cos πt, 1 + 0.2 sin πt)``; start at rest at ``x(0) = (1, 1)``
(``q(0) = (0, π/2)`` with the default ``elbow = "positive"``); ``K = 10 I``,
``Λ = 5 I``, ``k_s = 0``; 100-node networks for each element of D_x and G_x and
200-node networks for C_x, every μ = 0 and σ² = 10; payload 0.5 kg put on at 4 s;
10 s. Case 1: adaptation off (weights stay zero — effectively PD). Case 2:
adaptation on with Γ_k = 0.02 I, Q_k = 0.1 I, N_k = 5 I.

:func:`reproduce` runs both cases and writes the paper's Figs. 2–10 (in its
numbering) and ``metrics.json``.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..plots import control_torques, learned_model, norm_comparison, position_tracking, save_figure, velocity_tracking
from ..results import tracking_metrics, write_json
from .config import ScenarioConfig, parse_config
from .scenario import build_scenario, run_scenario

__all__ = ["ge1997_config_dict", "ge1997_config", "reproduce", "CASES"]

CASES = {"nonadaptive": 1, "adaptive": 2}


def ge1997_config_dict(case: int, *, t_final: float = 10.0, dt: float = 1e-3, elbow: str = "positive") -> dict:
    """The study as a plain config mapping (what ``configs/ge1997_case{1,2}.toml`` contain)."""
    if case not in (1, 2):
        raise ValueError("case must be 1 (nonadaptive) or 2 (adaptive)")
    return {
        "name": "ge1997_case1" if case == 1 else "ge1997_case2",
        "description": (
            "Ge, Hang & Woon (1997), Section VI, Case 1: non-adaptive (weights fixed at zero)"
            if case == 1
            else "Ge, Hang & Woon (1997), Section VI, Case 2: adaptive RBF control"
        ),
        "robot": {"model": "ge1997_two_link", "P": [1.66, 0.42, 0.63, 3.75, 1.25], "l1": 1.0, "l2": 1.0, "g": 9.8, "payload": 0.0},
        "initial": {"x": [1.0, 1.0], "elbow": elbow},
        "reference": {"type": "circle", "center": [1.0, 1.0], "radius": 0.2, "omega": math.pi},
        "events": [{"type": "payload", "t": 4.0, "payload": 0.5}],
        "controller": {
            "type": "ge1997",
            "adapt": case == 2,
            "K": 10.0,
            "Lambda": 5.0,
            "ks": 0.0,
            "Gamma": 0.02,
            "Q": 0.1,
            "N": 5.0,
            "networks": {
                "D": {"layout": "paper", "nodes": 100, "sigma2": 10.0},
                "C": {"layout": "paper", "nodes": 200, "sigma2": 10.0},
                "G": {"layout": "paper", "nodes": 100, "sigma2": 10.0},
            },
        },
        "solver": {"method": "rk4", "dt": dt, "t_final": t_final},
        "metrics": {"windows": [[0.0, 4.0], [4.0, 10.0]]},
    }


def ge1997_config(case: int, **kw) -> ScenarioConfig:
    return parse_config(ge1997_config_dict(case, **kw))


FIGURES = {
    "nonadaptive": [("fig02.png", position_tracking, "Fig. 2 — Position tracking without adaptation"),
                    ("fig03.png", velocity_tracking, "Fig. 3 — Velocity tracking without adaptation"),
                    ("fig04.png", control_torques, "Fig. 4 — Control signals without adaptation")],
    "adaptive": [("fig05.png", position_tracking, "Fig. 5 — Position tracking with adaptation"),
                 ("fig06.png", velocity_tracking, "Fig. 6 — Velocity tracking with adaptation"),
                 ("fig07.png", control_torques, "Fig. 7 — Control signals with adaptation")],
}


#: Case 2's controller with composite learning (``reproduce --learning composite``): κ and λ_f of the
#: prediction-error term, chosen inside the step-size margin checked before the run
COMPOSITE = {"learning": "composite", "composite": {"gain": 1.0, "filter_bandwidth": 10.0}}


def reproduce(out_dir, *, t_final: float = 10.0, dt: float = 1e-3, elbow: str = "positive", progress=None,
              figures: bool = True, learning: str = "gradient") -> dict:
    """Run Cases 1 and 2, write ``fig02.png`` … ``fig10.png`` (unless ``figures=False``), per-case
    results and ``metrics.json``. ``learning="composite"`` adds a third case, ``composite``: Case 2 with
    composite learning (:data:`COMPOSITE`), its run, metrics and ``learned_composite.png``, and its line
    in ``error.png``.

    ``progress(case_name)`` may return a callback ``(t, t_final)`` for each run.
    Returns the metrics mapping written to ``metrics.json``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cases, runs = {}, {}
    written: list[str] = []

    def figure(fig, name):
        save_figure(fig, out / name)
        written.append(name)

    cases_run = dict(CASES, **({"composite": 2} if learning == "composite" else {}))
    for name, case in cases_run.items():
        cfg = ge1997_config(case, t_final=t_final, dt=dt, elbow=elbow)
        if name == "composite":
            d = cfg.model_dump(mode="json")
            d["name"] = "ge1997_case2_composite"
            d["controller"].update(COMPOSITE)
            cfg = parse_config(d)
        scn = build_scenario(cfg)
        res = run_scenario(scn, progress=progress(name) if progress else None)
        res.save(out / f"{name}.npz")
        written.append(f"{name}.npz")
        cases[name] = tracking_metrics(res, cfg.metrics.windows)
        if case == 2:  # the adaptive cases
            cases[name]["learned"] = res.info.get("learned")
        runs[f"Case {case} ({name})"] = res
        if not figures:
            continue
        if name == "composite":
            figure(learned_model(res, "What the networks learned (composite learning)"), "learned_composite.png")
            continue
        for fname, fn, title in FIGURES[name]:
            figure(fn(res, title), fname)
        if name == "adaptive":
            figure(norm_comparison(res, "D", "Fig. 8 — $\\|D_x\\|_F$ vs $\\|\\hat D_x\\|_F$ (adaptive)"), "fig08.png")
            figure(norm_comparison(res, "C", "Fig. 9 — $\\|C_x\\|_F$ vs $\\|\\hat C_x\\|_F$ (adaptive)"), "fig09.png")
            figure(norm_comparison(res, "G", "Fig. 10 — $\\|G_x\\|$ vs $\\|\\hat G_x\\|$ (adaptive)"), "fig10.png")
            figure(learned_model(res, "What the networks learned (adaptive)"), "learned.png")
    if figures:
        from ..plots import tracking_error

        figure(tracking_error(runs, "Tracking error ‖x_d − x‖, both cases"), "error.png")
    metrics = {
        "study": "Ge, Hang & Woon (1997), Section VI",
        "norms": "Frobenius for D_x, C_x; Euclidean for G_x",
        "t_final": t_final,
        "dt": dt,
        "elbow": elbow,
        "learning": learning,
        "cases": cases,
        "files": sorted(written + ["metrics.json"]),
    }
    write_json(out / "metrics.json", metrics)
    return metrics
