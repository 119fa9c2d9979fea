"""``adaptarm stress``: a fixed, seeded suite of what breaks adaptive controllers.

Every case is the paper's study changed in one way, run to completion or to a clear stop, saved,
and judged by a stated criterion:

* ``noise_600s_{plain,sigma,emod}`` — 600 s with sensor noise (σ_q = 5 mrad, σ_q̇ = 0.05 rad/s)
  and networks with distinct centres (30/60/30 LHS nodes): plain adaptation drifts, σ- and
  e-modification keep the weights bounded;
* ``saturation`` — torques clipped at (50, 12) N·m, below what Case 2 asks for at joint 1;
* ``disturbance`` — an end-effector force step and sinusoid plus viscous and Coulomb friction;
* ``payload_on_off`` — 0.5 kg on at 4 s and off at 7 s;
* ``workspace_exit`` — a circle that leaves the reachable workspace (through the stretched-arm
  singularity), for the paper's controller and for computed torque (which needs J⁻¹);
* ``divergence`` — destabilising adaptation gains: the run must stop with a status, keep and save
  what it computed;
* ``windup_{off,plain,conditional,augmented}`` — wind-up under saturation: the arm in a horizontal
  plane (g = 0) with actuators limited to (6, 3) N·m, a start 0.2 m off the circle and 5× the
  paper's adaptation gains, 20 s. Plain adaptation keeps integrating an error the clipped torques
  cannot remove, its weights wind up and it ends worse than adaptation off; the saturation-aware
  laws (conditional adaptation, Karason–Annaswamy error augmentation) keep the weights bounded and
  the error at or below adaptation off.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from ..results import load_result, tracking_metrics, write_json
from .config import parse_config
from .ge1997 import ge1997_config_dict
from .scenario import build_scenario, run_scenario

__all__ = ["run_stress", "CASES"]

_LHS_NETS = {
    "D": {"layout": "lhs", "nodes": 30, "sigma2": 1.0, "ranges": [[-1.0, 2.5], [-1.0, 2.5]], "seed": 1},
    "C": {"layout": "lhs", "nodes": 60, "sigma2": 4.0, "ranges": [[-1.0, 2.5], [-1.0, 2.5], [-3.0, 3.0], [-3.0, 3.0]],
          "seed": 2},
    "G": {"layout": "lhs", "nodes": 30, "sigma2": 1.0, "ranges": [[-1.0, 2.5], [-1.0, 2.5]], "seed": 3, "bias": True},
}


def _noise(extra):
    d = ge1997_config_dict(2, t_final=600.0)
    d["controller"].update({"networks": _LHS_NETS, "Gamma": 0.5, "Q": 0.5, "N": 50.0, **extra})
    d["faults"] = {"noise_q": 5e-3, "noise_qd": 5e-2, "seed": 1}
    d["solver"]["record_every"] = 100
    return d


def _w_at(res, t):
    return float(res.weight_norm[min(np.searchsorted(res.t, t), res.t.size - 1)])


def _bounded(res, ctx):
    w1 = res.weight_norm[(res.t >= 60) & (res.t < 300)].max()
    w2 = res.weight_norm[res.t >= 300].max()
    plain = ctx.get("noise_600s_plain")
    ok = res.ok and w2 <= 1.1 * w1 and (plain is None or _w_at(res, 600) < plain["final_weight_norm"])
    return ok, {"w_60_300_max": float(w1), "w_300_600_max": float(w2), "final_weight_norm": _w_at(res, 600)}


def _grows(res, ctx):
    w60, w600 = _w_at(res, 60), _w_at(res, 600)
    return res.ok and w600 > 1.5 * w60, {"w_60": w60, "final_weight_norm": w600}


def _case_saturation():
    d = ge1997_config_dict(2)
    d["faults"] = {"tau_max": [50.0, 12.0]}
    return d


def _crit_saturation(res, ctx):
    m = tracking_metrics(res)
    ok = (res.ok and m["max_torque"][0] <= 50.0 + 1e-9 and m["max_torque"][1] <= 12.0 + 1e-9
          and m["max_torque"][0] >= 50.0 - 1e-9 and m["max_error_after_1s"] < 0.1)
    return ok, {"max_torque": m["max_torque"], "max_error_after_1s": m["max_error_after_1s"], "rms_error": m["rms_error"]}


def _case_disturbance():
    d = ge1997_config_dict(2)
    d["faults"] = {"ext_force_step": [5.0, -5.0], "ext_force_step_time": 5.0, "ext_force_amplitude": [2.0, 2.0],
                   "ext_force_omega": 3.0, "viscous": 0.5, "coulomb": 0.3}
    return d


def _crit_disturbance(res, ctx):
    m = tracking_metrics(res)
    return res.ok and m["rms_error_4_10"] < 0.05, {"rms_error_4_10": m["rms_error_4_10"], "rms_error": m["rms_error"]}


def _case_payload():
    d = ge1997_config_dict(2)
    d["events"] = [{"type": "payload", "t": 4.0, "payload": 0.5}, {"type": "payload", "t": 7.0, "payload": 0.0}]
    return d


def _crit_payload(res, ctx):
    late = res.error_norm[res.t >= 8.0]
    rms = float(np.sqrt(np.mean(late**2)))
    return res.ok and rms < 0.02 and len(res.events) == 2, {"rms_error_8_10": rms, "events": len(res.events)}


def _case_workspace(controller=None):
    d = ge1997_config_dict(2)
    # leaving the workspace is the point of this case: the reachability check is turned off
    d["reference"] = {"type": "circle", "center": [1.4, 0.6], "radius": 0.8, "omega": 1.0, "check_reach": False}
    if controller:
        d["controller"] = controller
    d["solver"]["state_bound"] = 1e3
    return d


def _crit_reported(res, ctx):
    """Ends with a status and a message (or succeeds), saved and reloadable with every sample."""
    back = load_result(ctx["_path"])
    same = back.t.size == res.t.size and back.status == res.status
    cond = res.cond_J[np.isfinite(res.cond_J)]
    info = {"t_reached": float(res.t[-1]), "max_cond_J": float(cond.max()) if cond.size else float("inf"),
            "singular_samples": int(np.sum(~np.isfinite(res.Dx_norm))), "reloaded_samples": int(back.t.size)}
    ok = same and (res.ok or bool(res.message))
    return ok, info


def _case_divergence():
    d = ge1997_config_dict(2)
    d["controller"].update({"Gamma": 2e3, "Q": 2e3, "N": 5e3})
    d["solver"]["state_bound"] = 50.0
    return d


def _crit_divergence(res, ctx):
    back = load_result(ctx["_path"])
    ok = res.status in ("diverged", "nonfinite", "failed") and res.t[-1] < 10.0 and back.t.size == res.t.size and bool(res.message)
    return ok, {"t_reached": float(res.t[-1]), "reloaded_samples": int(back.t.size)}


WINDUP_LIMITS = [6.0, 3.0]


def _windup(saturation="none", adapt=True):
    d = ge1997_config_dict(2, t_final=20.0)
    d["robot"]["g"] = 0.0
    d["initial"] = {"x": [1.2, 0.8]}
    c = d["controller"]
    c.update({"adapt": adapt, "saturation": saturation, "Gamma": 5 * c["Gamma"], "Q": 5 * c["Q"], "N": 5 * c["N"]})
    d["faults"] = {"tau_max": list(WINDUP_LIMITS)}
    d["metrics"] = {"windows": [[0.0, 5.0], [5.0, 20.0]]}
    return d


def _windup_metrics(res):
    late = res.error_norm[res.t >= 5.0]
    return {"rms_error_5_20": float(np.sqrt(np.mean(late**2))) if late.size else float("nan"),
            "max_weight_norm": float(np.nanmax(res.weight_norm)),
            "saturated_fraction": float(np.mean(np.any(np.abs(res.tau) >= np.array(WINDUP_LIMITS) - 1e-12, axis=1)))}


def _crit_windup_off(res, ctx):
    m = _windup_metrics(res)
    return res.ok and m["saturated_fraction"] > 0, m


def _crit_windup_plain(res, ctx):
    m = _windup_metrics(res)
    off = ctx["windup_off"]
    return res.ok and m["max_weight_norm"] > 100.0 and m["rms_error_5_20"] > off["rms_error_5_20"], m


def _crit_windup_aware(res, ctx):
    m = _windup_metrics(res)
    off, plain = ctx["windup_off"], ctx["windup_plain"]
    ok = (res.ok and m["max_weight_norm"] <= 0.05 * plain["max_weight_norm"]
          and m["rms_error_5_20"] <= off["rms_error_5_20"])
    return ok, m


_AWARE = ("max ‖ŵ‖ ≤ 5 % of plain adaptation's and rms error 5–20 s ≤ adaptation off's")

CASES = [
    ("noise_600s_plain", "sensor noise, 600 s, plain adaptation", lambda: _noise({}), _grows,
     "weight norm grows: ‖ŵ(600 s)‖ > 1.5 ‖ŵ(60 s)‖"),
    ("noise_600s_sigma", "sensor noise, 600 s, σ-modification σ = 0.005", lambda: _noise({"sigma_mod": 0.005}), _bounded,
     "bounded: max ‖ŵ‖ on [300, 600] s ≤ 1.1 × max on [60, 300] s, and below plain adaptation's"),
    ("noise_600s_emod", "sensor noise, 600 s, e-modification ν = 0.02", lambda: _noise({"e_mod": 0.02}), _bounded,
     "bounded: max ‖ŵ‖ on [300, 600] s ≤ 1.1 × max on [60, 300] s, and below plain adaptation's"),
    ("saturation", "torques clipped at (50, 12) N·m (Case 2 asks up to 71 N·m at joint 1)", _case_saturation,
     _crit_saturation, "|τ_i| ≤ τmax_i at every sample, joint 1 saturates, max error after 1 s < 0.1 m"),
    ("disturbance", "end-effector force step + sinusoid, viscous and Coulomb friction", _case_disturbance,
     _crit_disturbance, "run completes, rms error 4–10 s < 0.05 m"),
    ("payload_on_off", "0.5 kg on at 4 s, off at 7 s", _case_payload, _crit_payload,
     "both events applied, rms error 8–10 s < 0.02 m"),
    ("workspace_exit_ge1997", "reference leaves the workspace (paper's controller, no J⁻¹)", _case_workspace,
     _crit_reported, "ends with a status and message or succeeds; saved and reloadable"),
    ("workspace_exit_computed_torque", "reference leaves the workspace (computed torque, needs J⁻¹)",
     lambda: _case_workspace({"type": "computed_torque", "Kp": 100.0, "Kd": 20.0}), _crit_reported,
     "ends with a status and message or succeeds; saved and reloadable"),
    ("divergence", "destabilising adaptation gains (Γ = Q = 2e3, N = 5e3), state bound 50", _case_divergence,
     _crit_divergence, "stops early with status diverged/nonfinite/failed and a message; partial result saved"),
    ("windup_off", "wind-up setting (g = 0, |τ| ≤ (6, 3) N·m, start 0.2 m off, 5× gains), adaptation off",
     lambda: _windup(adapt=False), _crit_windup_off, "completes with saturated samples (the reference for the others)"),
    ("windup_plain", "wind-up setting, the paper's laws", lambda: _windup(), _crit_windup_plain,
     "winds up: max ‖ŵ‖ > 100 and rms error 5–20 s worse than adaptation off"),
    ("windup_conditional", "wind-up setting, conditional adaptation", lambda: _windup("conditional"),
     _crit_windup_aware, _AWARE),
    ("windup_augmented", "wind-up setting, Karason–Annaswamy error augmentation", lambda: _windup("augmented"),
     _crit_windup_aware, _AWARE),
]


def run_stress(out_dir, progress=None) -> dict:
    """Run the suite into ``out_dir``: ``stress.json``, one ``.npz`` per case; returns the summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries, ctx = [], {}
    for name, desc, make, crit, crit_text in CASES:
        cfg = parse_config(dict(copy.deepcopy(make()), name=f"stress:{name}"))
        res = run_scenario(build_scenario(cfg), progress=progress(name) if progress else None)
        path = res.save(out / f"{name}.npz")
        ctx["_path"] = path
        passed, metrics = crit(res, ctx)
        m = tracking_metrics(res, cfg.metrics.windows)
        entry = {"name": name, "description": desc, "status": res.status, "message": res.message,
                 "passed": bool(passed), "criterion": crit_text,
                 "metrics": {"rms_error": m["rms_error"], "max_error": m["max_error"], "t_reached": m["t_final"],
                             **metrics}}
        ctx[name] = entry["metrics"]
        entries.append(entry)
    summary = {"cases": entries, "passed": sum(e["passed"] for e in entries),
               "failed": sum(not e["passed"] for e in entries)}
    write_json(out / "stress.json", summary)
    return summary
