"""Every arm of the installed robot registry with a 3-D task, as it comes: the table of docs/robots.md.

    python tools/registry_runs.py [--t-final 4] [--out registry_runs.json] [--write-docs docs/robots.md]

For each arm of ``adaptarm.robots.registry.arm_names()`` (no joint locked): the default end-effector
frame, or — for a robot that branches into several chains (two arms, a hand's fingers) — its chain
ends, tool-like names first; the start is the neutral configuration with any joint outside its
limits moved to the middle of them, else bent toward the middle of the joint ranges. The first
(frame, start) whose position Jacobian is well conditioned (cond < 1e3) and whose circle passes the
reachability check is taken (at most 12 tries). The plants step at 1 ms (MuJoCo; the own plant's
RK4), or at 0.1 ms for an arm whose lightest joint inertia D_ii is below 1e-3 kg·m² (a hand's
fingers); the MuJoCo controller runs at 1 kHz. The task is a 3-D
position circle of 4 cm radius through the start (ω = π/2 rad/s; in the x-y plane, else x-z, else
y-z, the first the reachability check passes), the controller the paper's with
the shipped ``configs/ur5_position_circle.toml`` gains (K = 600, Λ = 10, Γ = Q = 1, N = 1000, 10
nodes per element network, kinematic null-space projector) scaled down where the arm's sampled-data
margins at 1 ms need it: K and the adaptation gains to at most half of their limits. Each arm runs
on the project's own plant (continuous mode) and in MuJoCo (sampled, 1 kHz); the table gives the rms
position error after the first second, or the one-line refusal.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- registry-runs:begin -->", "<!-- registry-runs:end -->"


def _starts(arm):
    """Deterministic candidate starts: the neutral configuration (joints outside their limits moved
    to the middle), then bent versions of it (every joint 0.4 rad toward the middle of its range, or
    +0.4 rad where it has none), then the middle of every range."""
    lo, hi = arm.joint_limits()
    q0 = np.asarray(arm.neutral(), dtype=float).copy()
    bad = ~((q0 > lo) & (q0 < hi))
    q0[bad] = 0.5 * (lo[bad] + hi[bad])
    mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), q0 + 0.4)
    out = [q0]
    for step in (0.4, 0.8):
        out.append(np.clip(q0 + np.sign(mid - q0 + 1e-9) * np.minimum(step, np.abs(mid - q0) + step * (mid == q0)),
                           lo, hi))
    out.append(np.where(np.isfinite(mid), mid, q0))
    return out


_TOOLISH = ("tool", "tcp", "hand", "gripper", "ee", "tip", "flange", "wrist")


def _candidates(name):
    """``(frame or None, arm)`` to try: the default frame, or the chain ends of a branching robot,
    tool-like names first."""
    from adaptarm.errors import ConfigError
    from adaptarm.robots.pinocchio_robot import PinocchioRobot
    from adaptarm.robots.registry import branch_frames, example_robot

    try:
        yield None, PinocchioRobot.from_example(name)
        return
    except ConfigError as exc:
        if exc.field != "robot.frame":
            raise
    frames = branch_frames(example_robot(name))
    frames.sort(key=lambda f: (not any(k in f.lower() for k in _TOOLISH), f))
    for frame in frames:
        yield frame, PinocchioRobot.from_example(name, frame=frame)


def _config(name, frame, q0, plant, t_final, K, scale_adapt, physics_dt=None, axes=(0, 1)):
    robot = {"model": "urdf", "name": name, "task": "position"}
    if frame is not None:
        robot["frame"] = frame
    solver = {"plant": plant, "t_final": t_final}
    if physics_dt is not None:  # the plant's step: MuJoCo's, or the own plant's RK4 step
        solver["physics_dt" if plant == "mujoco" else "dt"] = physics_dt
    return {"name": f"{name}_{plant}", "robot": robot, "initial": {"q": [float(v) for v in q0]},
            "reference": {"type": "circle", "center": "start",
                          "offset": [-0.04 if i == axes[0] else 0.0 for i in range(3)], "radius": 0.04,
                          "omega": float(np.pi / 2), "axes": list(axes)},
            "controller": {"K": float(K), "Lambda": 10.0, "Gamma": 1.0 * scale_adapt, "Q": 1.0 * scale_adapt,
                           "N": 1000.0 * scale_adapt, "networks": {"D": {"nodes": 10}, "C": {"nodes": 10},
                                                                   "G": {"nodes": 10}}},
            "solver": solver}


def run_arm(name, t_final):
    from adaptarm.errors import AdaptarmError, ConfigError
    from adaptarm.experiments import build_scenario, parse_config, run_scenario
    from adaptarm.stability import sampled_margins

    row = {"arm": name}
    first = None
    try:
        tries = 0
        for frame, arm in _candidates(name):
            for q0 in _starts(arm):
                c = float(np.linalg.cond(arm.jacobian(q0)))
                if not (np.isfinite(c) and c < 1e3) or tries >= 12:
                    continue
                tries += 1
                for axes in ((0, 1), (0, 2), (1, 2)):  # the horizontal plane first, then the vertical ones
                    try:
                        scn = build_scenario(parse_config(_config(name, frame, q0, "internal", t_final, 600.0, 1.0,
                                                                  axes=axes)))
                    except ConfigError as exc:
                        if exc.field != "reference":
                            raise
                        first = first or exc
                        continue
                    break
                else:
                    continue
                break
            else:
                continue
            break
        else:
            raise first or ConfigError("robot.frame", "no chain end with a well-conditioned 3-D Jacobian at the start")
        row.update(frame=arm.frame, frame_chosen=frame is not None, joints=arm.n_joints)
        K, scale = 600.0, 1.0
        for mg in sampled_margins(scn.plant, scn.controller, scn.reference, scn.q0, scn.qd0, t_final, 1e-3):
            if mg.field == "controller.K" and mg.used > 0.5:
                K *= 0.5 / mg.used
            if mg.field == "controller.Gamma" and mg.used > 0.5:
                scale *= 0.5 / mg.used
        light = float(np.min(np.diag(scn.plant.mass_matrix(scn.q0))))
        physics_dt = 1e-4 if light < 1e-3 else None  # light links (fingers): a finer plant step
        row.update(K=K, adapt_scale=scale, q0=[float(v) for v in q0], physics_dt=physics_dt or 1e-3, axes=list(axes))
    except AdaptarmError as exc:
        row["refused"] = str(exc).splitlines()[0]
        return row
    for plant in ("internal", "mujoco"):
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = run_scenario(build_scenario(parse_config(_config(name, frame, q0, plant, t_final, K, scale,
                                                                       physics_dt, axes))))
            late = res.t >= 1.0
            pd = 3
            err = np.sqrt(np.mean(np.sum(res.e[late, :pd] ** 2, axis=1))) if np.any(late) else float("nan")
            row[plant] = {"status": res.status, "rms_after_1s": float(err), "seconds": time.perf_counter() - t0,
                          "backend": res.info.get("backend")}
        except AdaptarmError as exc:
            row[plant] = {"refused": str(exc).splitlines()[0]}
    return row


def _cell(r):
    if "refused" in r:
        return "refused: " + r["refused"].replace("|", "\\|")
    if r["status"] != "success":
        return f"{r['status']}"
    return f"{1000 * r['rms_after_1s']:.2f} mm"


def table(rows, t_final) -> str:
    ran = sum(1 for r in rows if all(r.get(p, {}).get("status") == "success" for p in ("internal", "mujoco")))
    lines = [f"{ran} of {len(rows)} arms run to the end on both plants ({t_final:g} s, 4 cm circle through the start; rms"
             " position error after 1 s). Made by `python tools/registry_runs.py --write-docs docs/robots.md`.", "",
             "| arm | joints | frame | K | own plant | MuJoCo |", "|---|---|---|---|---|---|"]
    for r in rows:
        if "refused" in r:
            lines.append(f"| {r['arm']} | | | | refused: {r['refused'].replace('|', '/')} | |")
            continue
        frame = r["frame"] + (" (chosen: several chains)" if r["frame_chosen"] else "")
        lines.append(f"| {r['arm']} | {r['joints']} | {frame} | {r['K']:.4g} | {_cell(r['internal'])} |"
                     f" {_cell(r['mujoco'])} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=4.0)
    ap.add_argument("--out", default=None, help="write the rows as JSON here")
    ap.add_argument("--write-docs", default=None, help="replace the table between the markers of this file")
    ap.add_argument("--only", nargs="*", default=None, help="these arms only")
    args = ap.parse_args(argv)
    from adaptarm.robots.registry import arm_names

    rows = []
    for name in args.only or arm_names():
        row = run_arm(name, args.t_final)
        rows.append(row)
        print(json.dumps(row), flush=True)
    text = table(rows, args.t_final)
    print(text)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))
    if args.write_docs:
        doc = Path(args.write_docs)
        body = doc.read_text()
        if BEGIN not in body or END not in body:
            print(f"{doc}: no {BEGIN} … {END} markers", file=sys.stderr)
            return 2
        head, rest = body.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        doc.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
