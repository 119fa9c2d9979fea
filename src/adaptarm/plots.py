"""Figures from results. Uses matplotlib's object API with the Agg canvas: no pyplot
state, never ``show()``; every function returns a ``Figure`` or writes a PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ._io import write_figure
from .results import SimulationResult, reference_waypoints

__all__ = [
    "path_figure",
    "error_rows",
    "adaptation_figure",
    "position_tracking",
    "velocity_tracking",
    "control_torques",
    "norm_comparison",
    "learned_model",
    "bound_figure",
    "joints_figure",
    "tracking_error",
    "error_lines",
    "save_figure",
    "scenario_figures",
]


def _new(rows: int, title: str, height: float = 2.2):
    fig = Figure(figsize=(7.0, 0.8 + height * rows))
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    fig.suptitle(title)
    return fig, axes


def _mark_events(ax, result: SimulationResult):
    """A dotted line at each event, labelled (e.g. "payload 0.5 kg at 4 s") for the legend."""
    for ev in result.events:
        what = f"payload {ev['mass']:g} kg" if ev.get("type") == "payload" and "mass" in ev else ev.get("type", "event")
        ax.axvline(ev["t"], color="0.6", lw=0.8, ls=":", label=f"{what} at {ev['t']:g} s")


def _coordinates(result: SimulationResult):
    """``(symbol, unit)`` of each task coordinate: positions in m, orientations in rad (the planar
    angle φ, or the rotation-vector components φ₁…φ₃ of a spatial pose)."""
    m = result.x.shape[1]
    k = int(result.info.get("position_dims", m))
    out = [(f"x_{i + 1}", "m") for i in range(k)]
    if m - k == 1:
        out.append(("\\phi", "rad"))
    else:
        out += [(f"\\phi_{j + 1}", "rad") for j in range(m - k)]
    return out


def _dot(sym: str) -> str:
    """The time derivative's symbol with the dot on the letter, not on its subscript: ``\\dot{x}_1``."""
    base, sep, sub = sym.partition("_")
    return f"\\dot{{{base}}}{sep}{sub}"


def _legend(ax, **kw):
    """A legend beside the axes, off the data (the last period of a curve is never covered)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=kw.pop("fontsize", 8), **kw)


def _status_note(fig, result: SimulationResult):
    if not result.ok:
        fig.text(0.01, 0.01, f"run stopped: {result.status} — {result.message}", color="C3", fontsize=8)


def position_tracking(result: SimulationResult, title: str = "Position tracking") -> Figure:
    """Task positions x_i against desired x_d,i (the paper's Figs. 2 and 5)."""
    m = result.x.shape[1]
    fig, axes = _new(m, title)
    for i, (ax, (sym, unit)) in enumerate(zip(axes, _coordinates(result))):
        ax.plot(result.t, result.x_d[:, i], "k--", lw=1.0, label=f"desired ${sym}^d$")
        ax.plot(result.t, result.x[:, i], "C0", lw=1.2, label=f"${sym}$")
        ax.set_ylabel(f"${sym}$ ({unit})")
        _mark_events(ax, result)
        _legend(ax)
    axes[-1].set_xlabel("time (s)")
    _status_note(fig, result)
    return fig


def velocity_tracking(result: SimulationResult, title: str = "Velocity tracking") -> Figure:
    """Task velocities ẋ_i against ẋ_d,i (Figs. 3 and 6)."""
    m = result.xdot.shape[1]
    fig, axes = _new(m, title)
    for i, (ax, (sym, unit)) in enumerate(zip(axes, _coordinates(result))):
        d = _dot(sym)
        ax.plot(result.t, result.xdot_d[:, i], "k--", lw=1.0, label=f"desired ${d}^d$")
        ax.plot(result.t, result.xdot[:, i], "C1", lw=1.2, label=f"${d}$")
        ax.set_ylabel(f"${d}$ ({unit}/s)")
        _mark_events(ax, result)
        _legend(ax)
    axes[-1].set_xlabel("time (s)")
    _status_note(fig, result)
    return fig


def control_torques(result: SimulationResult, title: str = "Control signals") -> Figure:
    """Joint torques τ_i (Figs. 4 and 7); where the actuators' limits are known (``info["torque_limits"]``)
    the limits are drawn and the samples at a limit shaded."""
    n = result.tau.shape[1]
    fig, axes = _new(n, title)
    limits = result.info.get("torque_limits") if isinstance(result.info, dict) else None
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.tau[:, i], f"C{2 + i % 7}", lw=1.0)
        ax.set_ylabel(f"$\\tau_{i+1}$ (N·m)")
        lim = limits[i] if limits is not None and i < len(limits) else None
        if lim is not None and np.isfinite(lim):
            at = np.abs(result.tau[:, i]) >= (1.0 - 1e-6) * lim
            ax.axhline(lim, color="0.4", lw=0.6, ls="--")
            ax.axhline(-lim, color="0.4", lw=0.6, ls="--")
            if np.any(at):
                ax.fill_between(result.t, 0, 1, where=at, color="C3", alpha=0.15, lw=0,
                                transform=ax.get_xaxis_transform(), label="at the limit")
                _legend(ax)
        _mark_events(ax, result)
    axes[-1].set_xlabel("time (s)")
    _status_note(fig, result)
    return fig


_NORMS = {
    "D": ("Dx_norm", "Dx_hat_norm", "$\\|D_x(q)\\|_F$", "$\\|\\hat D_x(q)\\|_F$", "kg"),
    "C": ("Cx_norm", "Cx_hat_norm", "$\\|C_x(q,\\dot q)\\|_F$", "$\\|\\hat C_x(q,\\dot q)\\|_F$", "kg/s"),
    "G": ("Gx_norm", "Gx_hat_norm", "$\\|G_x(q)\\|$", "$\\|\\hat G_x(q)\\|$", "N"),
}


def norm_comparison(result: SimulationResult, which: str, title: str | None = None) -> Figure:
    """‖D_x‖ vs ‖D̂_x‖, ‖C_x‖ vs ‖Ĉ_x‖ or ‖G_x‖ vs ‖Ĝ_x‖ (Figs. 8–10); Frobenius norms for matrices."""
    true_key, hat_key, true_lbl, hat_lbl, unit = _NORMS[which]
    fig, axes = _new(1, title or f"Comparison of {true_lbl} with {hat_lbl}", height=3.0)
    ax = axes[0]
    ax.plot(result.t, result.signals[true_key], "k", lw=1.2, label=true_lbl)
    ax.plot(result.t, result.signals[hat_key], "C3--", lw=1.2, label=hat_lbl)
    m = result.x.shape[1]
    if int(result.info.get("position_dims", m)) != m:
        unit = "SI units; rows mix positions and orientations"
    ax.set_ylabel(f"{true_lbl} ({unit})")
    ax.set_xlabel("time (s)")
    _mark_events(ax, result)
    _legend(ax, fontsize=9)
    _status_note(fig, result)
    return fig


ERROR_FLOOR = 1e-12
"""Errors below this (m) are drawn at it on the log-scale error figures (an exact zero has no logarithm)."""


def error_lines(ax, results: dict) -> None:
    """‖x_d − x‖ of each named result on ``ax``, log scale, with the first result's events marked.

    Values under :data:`ERROR_FLOOR` are drawn at the floor, far below any error a run reaches in
    floating point on the paper's scale, so no line is flattened by the drawing.
    """
    first = None
    for i, (name, res) in enumerate(results.items()):
        ax.semilogy(res.t, np.maximum(res.error_norm, ERROR_FLOOR), f"C{i}", lw=1.1, label=name)
        first = first or res
    if first is not None:
        _mark_events(ax, first)
    ax.set_ylabel("$\\|x_d - x\\|$ (m)")


def tracking_error(results: dict, title: str = "Tracking error") -> Figure:
    """‖e(t)‖ = ‖x_d − x‖ of the task position (m), log scale, one line per named result."""
    fig, axes = _new(1, title, height=3.0)
    ax = axes[0]
    error_lines(ax, results)
    ax.set_xlabel("time (s)")
    _legend(ax)
    return fig


def path_figure(result: SimulationResult, title: str = "Path") -> Figure:
    """The tip's path x against the reference x_d in task space: 2-D for a planar task, 3-D for a
    spatial one (the position coordinates)."""
    k = int(result.info.get("position_dims", result.x.shape[1]))
    fig = Figure(figsize=(6.0, 5.0))
    FigureCanvasAgg(fig)
    fig.suptitle(title)
    if k >= 3:
        ax = fig.add_subplot(projection="3d")
        ax.plot(*result.x_d[:, :3].T, "k--", lw=0.9, label="reference $x_d$")
        ax.plot(*result.x[:, :3].T, "C0", lw=1.0, label="tip $x$")
        ax.plot(*result.x[:1, :3].T, "o", color="C0", ms=4, label="start")
        wp = reference_waypoints(result, 3)
        if wp is not None:
            ax.plot(*wp.T, "s", color="k", mfc="none", ms=6, label="waypoints")
        ax.set_xlabel("$x_1$ (m)")
        ax.set_ylabel("$x_2$ (m)")
        ax.set_zlabel("$x_3$ (m)")
        ax.legend(loc="upper left", fontsize=8)
    else:
        ax = fig.subplots()
        ax.plot(result.x_d[:, 0], result.x_d[:, 1], "k--", lw=0.9, label="reference $x_d$")
        ax.plot(result.x[:, 0], result.x[:, 1], "C0", lw=1.0, label="tip $x$")
        ax.plot(result.x[:1, 0], result.x[:1, 1], "o", color="C0", ms=4, label="start")
        wp = reference_waypoints(result, 2)
        if wp is not None:
            ax.plot(wp[:, 0], wp[:, 1], "s", color="k", mfc="none", ms=6, label="waypoints")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("$x_1$ (m)")
        ax.set_ylabel("$x_2$ (m)")
        _legend(ax)
    _status_note(fig, result)
    return fig


def error_rows(result: SimulationResult, title: str = "Error per task row") -> Figure:
    """|e_i(t)| of every task row on a log scale: positions (m) and, for a pose, orientations (rad)
    on their own axes."""
    coords = _coordinates(result)
    k = int(result.info.get("position_dims", result.x.shape[1]))
    groups = [(range(k), "m")] + ([(range(k, len(coords)), "rad")] if len(coords) > k else [])
    fig, axes = _new(len(groups), title, height=2.6)
    e = np.abs(result.signals["e"])
    for ax, (rows, unit) in zip(axes, groups):
        for i in rows:
            ax.semilogy(result.t, np.maximum(e[:, i], ERROR_FLOOR), f"C{i % 10}", lw=1.0, label=f"$|e_{{{coords[i][0]}}}|$")
        ax.set_ylabel(f"$|e_i|$ ({unit})")
        _mark_events(ax, result)
        _legend(ax)
    axes[-1].set_xlabel("time (s)")
    _status_note(fig, result)
    return fig


def bound_figure(result: SimulationResult, title: str = "Error inside its bound") -> Figure:
    """Each constrained task row's error e_i(t) inside its bound ±ρ_i(t) (the funnel, or the
    barrier's ±k_b), with the samples outside it marked (``controller.constraints``)."""
    coords = _coordinates(result)
    b = result.signals["bound"]
    rows = [i for i in range(b.shape[1]) if np.any(np.isfinite(b[:, i]))]
    fig, axes = _new(max(len(rows), 1), title, height=2.4)
    e = result.signals["e"]
    for ax, i in zip(axes, rows):
        ax.fill_between(result.t, -b[:, i], b[:, i], color="C7", alpha=0.18, lw=0, label="bound")
        ax.plot(result.t, b[:, i], "C7", lw=0.8)
        ax.plot(result.t, -b[:, i], "C7", lw=0.8)
        ax.plot(result.t, e[:, i], f"C{i % 10}", lw=1.0, label=f"$e_{{{coords[i][0]}}}$")
        out = np.abs(e[:, i]) >= b[:, i]
        if np.any(out):
            ax.plot(result.t[out], e[out, i], "rx", ms=3, label=f"outside ({int(out.sum())} samples)")
        ax.set_ylabel(f"$e_{{{coords[i][0]}}}$")
        _mark_events(ax, result)
        _legend(ax)
    axes[-1].set_xlabel("time (s)")
    _status_note(fig, result)
    return fig


def joints_figure(result: SimulationResult, title: str = "Joints against their limits") -> Figure:
    """Each limited joint's position as a fraction of its range, (q − lower)/(upper − lower): the limits
    at 0 and 1, the margin kept (``controller.joint_limits``) shaded, samples outside marked."""
    jl = result.info["joint_limits"]
    lo = np.array([np.nan if v is None else v for v in jl["lower"]], dtype=float)
    hi = np.array([np.nan if v is None else v for v in jl["upper"]], dtype=float)
    names = jl.get("names") or [f"joint {i + 1}" for i in range(lo.size)]
    fig, axes = _new(1, title, height=3.2)
    ax = axes[0]
    q = result.signals["q"]
    for i in np.flatnonzero(np.isfinite(lo) & np.isfinite(hi)):
        frac = (q[:, i] - lo[i]) / (hi[i] - lo[i])
        ax.plot(result.t, frac, f"C{i % 10}", lw=1.0, label=names[i])
        out = (frac < 0) | (frac > 1)
        if np.any(out):
            ax.plot(result.t[out], frac[out], "rx", ms=3)
    span = hi - lo
    m = float(jl.get("margin", 0.0))
    if m > 0 and np.any(np.isfinite(span)):
        band = m / float(np.nanmin(span))
        ax.axhspan(0.0, band, color="C3", alpha=0.12, lw=0, label="margin (narrowest joint)")
        ax.axhspan(1.0 - band, 1.0, color="C3", alpha=0.12, lw=0)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_ylabel("(q − lower)/(upper − lower)")
    ax.set_xlabel("time (s)")
    _mark_events(ax, result)
    _legend(ax)
    _status_note(fig, result)
    return fig


def adaptation_figure(result: SimulationResult, title: str = "Adaptation") -> Figure:
    """‖ŵ‖ (every network weight) and V_r = ½ rᵀ D_x r (the error part of the Lyapunov function
    (5.9), from the plant's own D_x; log scale) over time."""
    fig, axes = _new(2, title, height=2.4)
    axes[0].plot(result.t, result.signals["weight_norm"], "C4", lw=1.1, label="$\\|\\hat w\\|$")
    axes[0].set_ylabel("$\\|\\hat w\\|$")
    vr = result.signals["V_r"]
    if np.any(np.isfinite(vr)):
        axes[1].semilogy(result.t, np.maximum(vr, ERROR_FLOOR), "C5", lw=1.1, label="$V_r = \\frac{1}{2} r^T D_x r$")
    else:
        axes[1].text(0.5, 0.5, "V_r not recorded (solver.record_analysis = false)", ha="center", va="center",
                     transform=axes[1].transAxes, fontsize=9)
    axes[1].set_ylabel("$V_r$ (J)")
    for ax in axes:
        _mark_events(ax, result)
        _legend(ax)
    axes[-1].set_xlabel("time (s)")
    _status_note(fig, result)
    return fig


def learned_model(result: SimulationResult, title: str = "What the networks learned") -> Figure:
    """The learned model's relative error at the current state, ‖D̂_x − D_x‖/‖D_x‖, ‖Ĉ_x − C_x‖/‖C_x‖ and
    ‖Ĝ_x − G_x‖/‖G_x‖ (log scale; C_x vanishes at rest, where its ratio is not drawn), above the tracking
    error ‖x_d − x‖ on the same time axis."""
    fig, axes = _new(2, title, height=2.4)
    S = result.signals
    for k, colour in (("D", "C0"), ("C", "C1"), ("G", "C2")):
        err, nrm = S.get(f"{k}x_err"), S[f"{k}x_norm"]
        if err is None:
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(nrm > 1e-9 * np.nanmax(nrm, initial=0.0), err / nrm, np.nan)
        axes[0].semilogy(result.t, np.maximum(rel, ERROR_FLOOR), colour, lw=1.0,
                         label=f"$\\|\\hat {k}_x - {k}_x\\| / \\|{k}_x\\|$")
    axes[0].set_ylabel("relative error")
    error_lines(axes[1], {"tracking error": result})
    _mark_events(axes[0], result)
    for ax in axes:
        _legend(ax)
    axes[-1].set_xlabel("time (s)")
    _status_note(fig, result)
    return fig


def save_figure(fig: Figure, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    return write_figure(fig, path)


def scenario_figures(result: SimulationResult, out_dir, name: str) -> list[Path]:
    """The standard set for one run: position, velocity, torques (limits shaded), error, path, error
    per task row, ‖ŵ‖ and V_r, the three norm comparisons, the error inside its bound (with
    ``controller.constraints``) and what the networks learned."""
    out_dir = Path(out_dir)
    made = [
        save_figure(position_tracking(result, f"{name}: position tracking"), out_dir / "position.png"),
        save_figure(velocity_tracking(result, f"{name}: velocity tracking"), out_dir / "velocity.png"),
        save_figure(control_torques(result, f"{name}: control signals"), out_dir / "torques.png"),
        save_figure(tracking_error({name: result}, f"{name}: tracking error"), out_dir / "error.png"),
        save_figure(path_figure(result, f"{name}: path"), out_dir / "path.png"),
        save_figure(error_rows(result, f"{name}: error per task row"), out_dir / "error_rows.png"),
        save_figure(adaptation_figure(result, f"{name}: weights and V_r"), out_dir / "adaptation.png"),
    ]
    if np.any(np.isfinite(result.signals["Dx_hat_norm"])):
        for which in "DCG":
            made.append(save_figure(norm_comparison(result, which), out_dir / f"norm_{which}.png"))
    if result.info.get("joint_limits"):
        made.append(save_figure(joints_figure(result, f"{name}: joints against their limits"), out_dir / "joints.png"))
    if np.any(np.isfinite(result.signals.get("bound", np.full(1, np.nan)))):
        made.append(save_figure(bound_figure(result, f"{name}: error inside its bound"), out_dir / "bound.png"))
    if np.any(np.isfinite(result.signals.get("Dx_err", np.full(1, np.nan)))):
        made.append(save_figure(learned_model(result, f"{name}: what the networks learned"), out_dir / "learned.png"))
    return made
