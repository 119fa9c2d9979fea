"""Size limits checked before any work starts, so a mistyped number is refused at once.

A run is estimated up front — integration steps, recorded samples and the memory they take,
network nodes — and refused past these limits with the estimate in the message
(:class:`~adaptarm.errors.ConfigError`, exit 2 on the command line). They are far above what
any study needs (the paper's is 1e4 steps, 1e4 samples, 400 nodes) and below what this kind
of machine (24 GiB) can hold or finish in a day.

=====================  ==========  ==============================================================
limit                  value       what it bounds
=====================  ==========  ==============================================================
``MAX_STEPS``          2e8         integration steps of one run (t_final / dt; 55 h at 1 ms)
``MAX_RECORD_BYTES``   4 GiB       recorded signals of one run (samples × bytes per sample)
``MAX_NODES``          1e6         Gaussian nodes of one matrix's networks (sum over elements)
``MAX_RUNS``           1e6         runs of one sweep (see :mod:`adaptarm.experiments.sweep`)
``MAX_CONFIG_BYTES``   1 MiB       size of a TOML config, sweep or comparison file
``MAX_TOML_DEPTH``     32          nesting of tables and arrays in such a file
``MAX_NAME_CHARS``     128         a scenario, sweep, comparison or controller name
``MAX_TRAJECTORY_*``   64 MiB/1e6  a trajectory file (``reference.type = "file"``): bytes, samples
=====================  ==========  ==============================================================
"""

from __future__ import annotations

import math

from . import signals
from .errors import ConfigError

__all__ = ["MAX_STEPS", "MAX_RECORD_BYTES", "MAX_NODES", "MAX_RUNS", "MAX_CONFIG_BYTES", "MAX_TOML_DEPTH", "MAX_NAME_CHARS", "MAX_TRAJECTORY_BYTES", "MAX_TRAJECTORY_SAMPLES",
           "check_run_size", "check_noise_size", "MAX_NOISE_ROWS"]

MAX_STEPS = 200_000_000
MAX_RECORD_BYTES = 4 * 2**30
MAX_NODES = 1_000_000
MAX_RUNS = 1_000_000
MAX_CONFIG_BYTES = 2**20
MAX_TOML_DEPTH = 32
MAX_NAME_CHARS = 128
MAX_TRAJECTORY_BYTES = 64 * 2**20
MAX_TRAJECTORY_SAMPLES = 1_000_000

# bytes per recorded sample: the numeric columns (from the signal table) plus a margin of about
# 112 bytes per signal for the numpy path's per-sample work
_SAMPLE_OVERHEAD = len(signals.TABLE) * 112


def _human(nbytes: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if nbytes < 1024 or unit == "TiB":
            return f"{nbytes:.3g} {unit}"
        nbytes /= 1024
    return f"{nbytes:.3g} TiB"  # pragma: no cover


def check_run_size(t_final: float, dt: float, record_every: int, n: int, m: int, *, dt_field: str = "solver.dt"):
    """Refuse a run whose step count or recording would exceed the limits; returns ``(steps, samples, bytes)``.
    The ratio is compared as a float first, so ``t_final / dt`` past the float range (``1e12 / 1e-300``) is
    refused in the same words instead of overflowing."""
    ratio = t_final / dt if dt > 0 else math.inf
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise ConfigError(dt_field, f"t_final / dt = {t_final:g} / {dt:g} is {ratio:.3g} steps, more than the"
                          f" {MAX_STEPS:.0e} a run may take; lengthen dt or shorten t_final")
    steps = math.ceil(ratio - 1e-9)
    if steps > MAX_STEPS:
        raise ConfigError(dt_field, f"t_final / dt = {t_final:g} / {dt:g} is {steps:.3g} steps, more than the"
                          f" {MAX_STEPS:.0e} a run may take; lengthen dt or shorten t_final")
    samples = steps // max(1, int(record_every)) + 2
    width = signals.sample_width(n, m)
    nbytes = samples * (8 * width + _SAMPLE_OVERHEAD)
    if nbytes > MAX_RECORD_BYTES:
        raise ConfigError("solver.record_every", f"recording {samples:.3g} samples would take about {_human(nbytes)},"
                          f" more than the {_human(MAX_RECORD_BYTES)} allowed; raise record_every")
    return steps, samples, nbytes


#: rows of a fault's noise table a run may draw (``faults.noise_dt``): 8 bytes × 2n per row
MAX_NOISE_ROWS = 50_000_000


def check_noise_size(t_final: float, noise_dt: float, n: int) -> None:
    """Refuse a noise table (one row per ``faults.noise_dt`` over the run) past :data:`MAX_NOISE_ROWS` rows
    or 2 GiB, before it is drawn."""
    rows = t_final / noise_dt if noise_dt > 0 else math.inf
    if not math.isfinite(rows) or rows > MAX_NOISE_ROWS or rows * 16 * n > 2 * 2**30:
        raise ConfigError("faults.noise_dt", f"t_final / noise_dt = {t_final:g} / {noise_dt:g} is {rows:.3g} noise"
                          f" samples, more than the {MAX_NOISE_ROWS:.0e} (or 2 GiB) a run may draw; lengthen noise_dt")
