"""Figures from results. Uses matplotlib's object API with the Agg canvas: no pyplot
state, never ``show()``; every function returns a ``Figure`` or writes a PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ._io import write_figure
from .results import SimulationResult

__all__ = [
    "position_tracking",
    "velocity_tracking",
    "control_torques",
    "norm_comparison",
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
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    _status_note(fig, result)
    return fig


def velocity_tracking(result: SimulationResult, title: str = "Velocity tracking") -> Figure:
    """Task velocities ẋ_i against ẋ_d,i (Figs. 3 and 6)."""
    m = result.xdot.shape[1]
    fig, axes = _new(m, title)
    for i, (ax, (sym, unit)) in enumerate(zip(axes, _coordinates(result))):
        ax.plot(result.t, result.xdot_d[:, i], "k--", lw=1.0, label=f"desired $\\dot{{{sym}}}^d$")
        ax.plot(result.t, result.xdot[:, i], "C1", lw=1.2, label=f"$\\dot{{{sym}}}$")
        ax.set_ylabel(f"$\\dot{{{sym}}}$ ({unit}/s)")
        _mark_events(ax, result)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    _status_note(fig, result)
    return fig


def control_torques(result: SimulationResult, title: str = "Control signals") -> Figure:
    """Joint torques τ_i (Figs. 4 and 7)."""
    n = result.tau.shape[1]
    fig, axes = _new(n, title)
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.tau[:, i], f"C{2 + i % 7}", lw=1.0)
        ax.set_ylabel(f"$\\tau_{i+1}$ (N·m)")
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
    ax.legend(loc="best", fontsize=9)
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
    ax.legend(loc="best", fontsize=8)
    return fig


def save_figure(fig: Figure, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    return write_figure(fig, path)


def scenario_figures(result: SimulationResult, out_dir, name: str) -> list[Path]:
    """The standard set for one run: position, velocity, torques and the three norm comparisons."""
    out_dir = Path(out_dir)
    made = [
        save_figure(position_tracking(result, f"{name}: position tracking"), out_dir / "position.png"),
        save_figure(velocity_tracking(result, f"{name}: velocity tracking"), out_dir / "velocity.png"),
        save_figure(control_torques(result, f"{name}: control signals"), out_dir / "torques.png"),
        save_figure(tracking_error({name: result}, f"{name}: tracking error"), out_dir / "error.png"),
    ]
    if np.any(np.isfinite(result.signals["Dx_hat_norm"])):
        for which in "DCG":
            made.append(save_figure(norm_comparison(result, which), out_dir / f"norm_{which}.png"))
    return made
