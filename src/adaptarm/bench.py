"""Benchmarks behind ``adaptarm bench``: the paper's study on both paths, per-step latency,
a 1,000-run sweep, and how cost grows with network size and joints.

Every ratio is measured in the same run against the project's plain-numpy reference path.
Times are medians over repeated runs after compilation (kernels are cached on disk, so
only a first-ever run compiles). Nothing here is asserted by the tests.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from ._io import atomic_write, write_figure

__all__ = ["run_bench", "PARTS"]

#: the bench's parts, in the order they run (``adaptarm bench --parts``)
PARTS = ("paper", "lhs", "step", "c-step", "arms-step", "arms", "mjcf", "learning", "first", "tail", "sweep", "scaling")


def _machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "numpy": np.__version__,
            "platform": platform.platform()}
    try:
        import numba

        info["numba"] = numba.__version__
    except ImportError:
        info["numba"] = None
    return info


def _paper_case2(repeats: int, numpy_repeats: int) -> dict:
    from .experiments import build_scenario, ge1997_config
    from .sim import simulate

    scn = build_scenario(ge1997_config(2))
    kw = dict(q0=scn.q0, qd0=scn.qd0, t_final=10.0, dt=1e-3, events=scn.events)
    simulate(scn.plant, scn.controller, scn.reference, backend="numba", **kw)  # load/compile
    fast_t, fast = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        fast = simulate(scn.plant, scn.controller, scn.reference, backend="numba", **kw)
        fast_t.append(time.perf_counter() - t0)
    slow_t, slow = [], None
    for _ in range(numpy_repeats):
        t0 = time.perf_counter()
        slow = simulate(scn.plant, scn.controller, scn.reference, backend="numpy", **kw)
        slow_t.append(time.perf_counter() - t0)
    diff = 0.0
    for k in slow.signals:
        a, b = slow.signals[k], fast.signals[k]
        if np.any(np.isfinite(a)):
            diff = max(diff, float(np.nanmax(np.abs(a - b))))
    return {"paper_case2_s": statistics.median(fast_t), "paper_case2_numpy_s": statistics.median(slow_t),
            "paper_case2_speedup": statistics.median(slow_t) / statistics.median(fast_t),
            "paper_case2_max_abs_diff": diff, "paper_case2_rhs_evaluations": fast.info["rhs_evaluations"]}


LHS_NETWORKS = {
    "D": {"layout": "lhs", "nodes": 100, "sigma2": 1.0, "ranges": [[-1.0, 2.5], [-1.0, 2.5]], "seed": 1},
    "C": {"layout": "lhs", "nodes": 200, "sigma2": 4.0, "ranges": [[-1.0, 2.5], [-1.0, 2.5], [-3.0, 3.0], [-3.0, 3.0]],
          "seed": 2},
    "G": {"layout": "lhs", "nodes": 100, "sigma2": 1.0, "ranges": [[-1.0, 2.5], [-1.0, 2.5]], "seed": 3},
}


def _lhs_case2(repeats: int, numpy_repeats: int) -> dict:
    """Case 2 with Latin-hypercube centres: every Gaussian distinct (100/200/100 nodes, 1,400 weights)."""
    from .experiments import build_scenario, ge1997_config_dict, parse_config
    from .sim import simulate

    d = ge1997_config_dict(2)
    d["controller"]["networks"] = LHS_NETWORKS
    scn = build_scenario(parse_config(d))
    kw = dict(q0=scn.q0, qd0=scn.qd0, t_final=10.0, dt=1e-3, events=scn.events)
    simulate(scn.plant, scn.controller, scn.reference, backend="numba", **kw)
    fast_t, slow_t = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fast = simulate(scn.plant, scn.controller, scn.reference, backend="numba", **kw)
        fast_t.append(time.perf_counter() - t0)
    for _ in range(numpy_repeats):
        t0 = time.perf_counter()
        slow = simulate(scn.plant, scn.controller, scn.reference, backend="numpy", **kw)
        slow_t.append(time.perf_counter() - t0)
    diff = max(float(np.nanmax(np.abs(slow.signals[k] - fast.signals[k]))) for k in slow.signals
               if np.any(np.isfinite(slow.signals[k])))
    return {"lhs_case2_s": statistics.median(fast_t), "lhs_case2_numpy_s": statistics.median(slow_t),
            "lhs_case2_speedup": statistics.median(slow_t) / statistics.median(fast_t), "lhs_case2_max_abs_diff": diff}


def _trajectory(controller, rows: int, q0=None):
    """A moving trajectory of ``rows`` samples at 1 kHz: a 0.5 Hz sway of every joint around ``q0`` and a
    4 cm circle in the task — ``(q, q̇, x_d, ẋ_d, ẍ_d)``, one row per sample, every row new to the step."""
    n = controller.n
    rng = np.random.default_rng(0)
    q0 = rng.uniform(0.2, 1.2, n) if q0 is None else np.asarray(q0, float)
    phase = rng.uniform(0, 2 * np.pi, n)
    t = np.arange(rows) * 1e-3
    w = 2 * np.pi * 0.5
    qs = q0 + 0.3 * np.sin(w * t[:, None] + phase)
    qds = 0.3 * w * np.cos(w * t[:, None] + phase)
    x0 = controller.kinematics.forward_kinematics(q0)
    c, s_ = np.cos(w * t), np.sin(w * t)
    xd = np.repeat(x0[None, :], t.size, axis=0)
    vd, ad = np.zeros_like(xd), np.zeros_like(xd)
    xd[:, 0] += 0.04 * c
    xd[:, 1] += 0.04 * s_
    vd[:, 0], vd[:, 1] = -0.04 * w * s_, 0.04 * w * c
    ad[:, 0], ad[:, 1] = -0.04 * w * w * c, -0.04 * w * w * s_
    return qs, qds, xd, vd, ad


def _step_latency(controller, steps: int, backend: str, q0=None) -> np.ndarray:
    """Wall time of each ``RealtimeStepper.step`` along a moving trajectory (:func:`_trajectory`): every call a
    new q, q̇ and reference, as a real 1 kHz loop sees them — no kinematics cache can answer. The trajectory
    is made before timing."""
    from .controllers import RealtimeStepper

    st = RealtimeStepper(controller, dt=1e-3, backend=backend)
    qs, qds, xd, vd, ad = _trajectory(controller, steps + 200, q0)
    out = np.empty(steps)
    pc = time.perf_counter_ns
    for i in range(200):  # warm caches (not timed)
        st.step(qs[i], qds[i], (xd[i], vd[i], ad[i]))
    for i in range(steps):
        k = 200 + i
        ref = (xd[k], vd[k], ad[k])
        t0 = pc()
        st.step(qs[k], qds[k], ref)
        out[i] = pc() - t0
    return out / 1e3  # µs


#: the percentiles a tail-latency row reports
#: the signals the loose diffs leave out: the numpy path's C_x of a URDF arm (a central-difference J̇, ~1e-6
#: relative) and the compiled cond J (a Jacobi SVD, ~1e-9), pinned loosely by the tests
LOOSE_SIGNALS = ("Cx_norm", "Cx_err", "Cxv_norm", "Cxv_err", "cond_J")

TAIL = (("median", 50.0), ("p99", 99.0), ("p99_9", 99.9), ("p99_99", 99.99), ("max", 100.0))


def _tail_stats(prefix: str, us: np.ndarray) -> dict:
    return {f"{prefix}_{name}_us": float(np.percentile(us, p)) for name, p in TAIL}


def _paced_python(controller, steps: int, q0, period_ns: int = 1_000_000) -> dict:
    """The real-time step as a real 1 kHz loop runs it: a sleep-until schedule (sleep to 200 µs before each
    deadline, then spin on the clock), the garbage collector frozen and off for the loop (``gc.freeze``,
    ``gc.disable``), τ written into the loop's own buffer (``step(…, out=buf)``), the inputs rows of a
    precomputed 2 s trajectory. Returns the step's latency percentiles, the wake-ups' lateness, and what the step
    allocates: ``tracemalloc`` over 2,000 unpaced steps, the peak above the start (transient objects: the
    step's clock and numba's argument handling), the bytes still held at the end (the current clock's float),
    and what 2,000 more steps add to that (the growth of a long loop: 0 when nothing accumulates)."""
    import gc
    import tracemalloc

    from .controllers import RealtimeStepper

    st = RealtimeStepper(controller, dt=1e-3, backend="numba")
    rows = 2000
    qs, qds, xd, vd, ad = _trajectory(controller, rows, q0)
    refs = [(xd[k], vd[k], ad[k]) for k in range(rows)]
    qv, qdv = [qs[k] for k in range(rows)], [qds[k] for k in range(rows)]  # views made once, not per step
    buf = np.zeros(controller.n)
    for k in range(rows):
        st.step(qv[k], qdv[k], refs[k], out=buf)
    tracemalloc.start()
    start = tracemalloc.get_traced_memory()[0]
    tracemalloc.reset_peak()
    for k in range(rows):
        st.step(qv[k], qdv[k], refs[k], out=buf)
    held, peak = tracemalloc.get_traced_memory()
    for k in range(rows):  # as many steps again: what they leave behind is the growth of a long loop
        st.step(qv[k], qdv[k], refs[k], out=buf)
    grown = tracemalloc.get_traced_memory()[0] - held
    tracemalloc.stop()
    lat = np.empty(steps, dtype=np.int64)
    late = np.empty(steps, dtype=np.int64)
    clock, sleep, step = time.perf_counter_ns, time.sleep, st.step
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        deadline = clock() + period_ns
        for i in range(steps):
            k = i % rows
            rest = deadline - clock()
            if rest > 200_000:
                sleep((rest - 200_000) * 1e-9)
            while clock() < deadline:
                pass
            a = clock()
            step(qv[k], qdv[k], refs[k], out=buf)
            b = clock()
            lat[i] = b - a
            late[i] = a - deadline
            deadline += period_ns
    finally:
        gc.enable()
        gc.unfreeze()
    out = _tail_stats("step", lat / 1e3)
    out.update(_tail_stats("wake_late", late / 1e3))
    out.update(alloc_peak_bytes=int(peak - start), alloc_held_bytes=int(held - start), alloc_growth_bytes=int(grown),
               overruns=int(np.count_nonzero(lat + np.maximum(late, 0) > period_ns)))
    return out


def _latency(steps: int) -> dict:
    from .experiments import build_scenario, ge1997_config

    ctl = build_scenario(ge1997_config(2)).controller
    fast = _step_latency(ctl, steps, "numba")
    slow = _step_latency(ctl, max(steps // 10, 200), "numpy")
    return {"step_us_median_2link": float(np.median(fast)), "step_us_p99_2link": float(np.percentile(fast, 99)),
            "step_us_median_2link_numpy": float(np.median(slow)),
            "step_speedup_2link": float(np.median(slow) / np.median(fast))}


_C_HARNESS = r"""
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "adaptarm_controller.h"
static int cmp(const void *a, const void *b) { double d = *(const double *)a - *(const double *)b; return (d > 0) - (d < 0); }
static double at(const double *v, long n, double p) { return v[(long)(p * (double)(n - 1))]; }
static double us_between(struct timespec a, struct timespec b) { return (b.tv_sec - a.tv_sec) * 1e6 + (b.tv_nsec - a.tv_nsec) * 1e-3; }
/* bench STEPS [PERIOD_NS]: adaptarm_step along a moving trajectory; with PERIOD_NS, paced by clock_nanosleep to
 * absolute deadlines (a real-time loop's schedule: clock_nanosleep to 200 µs before each, then a spin). Prints the median, p99, p99.9, p99.99 and max latency (µs),
 * then the largest wake-up lateness (µs) and a checksum. */
int main(int argc, char **argv)
{
    long steps = argc > 1 ? atol(argv[1]) : 100000, period = argc > 2 ? atol(argv[2]) : 0, i;
    double *us = malloc(sizeof(double) * (size_t)steps), q[ADAPTARM_N], qd[ADAPTARM_N], xd[ADAPTARM_M], vd[ADAPTARM_M],
           ad[ADAPTARM_M], tau[ADAPTARM_N], x0[ADAPTARM_M], J[ADAPTARM_M * ADAPTARM_N], w = 2 * 3.141592653589793 * 0.5,
           sink = 0.0, late = 0.0;
    struct timespec next;
    adaptarm_state s;
    int j;
    adaptarm_init(&s);
    for (j = 0; j < ADAPTARM_N; ++j) q[j] = 0.7;
    adaptarm_kinematics(q, x0, J);
    clock_gettime(CLOCK_MONOTONIC, &next);
    for (i = -200; i < steps; ++i) {  /* a 0.5 Hz sway of every joint and a circle: every call new */
        struct timespec a, b;
        double t = (i + 200) * 1e-3;
        for (j = 0; j < ADAPTARM_N; ++j) {
            q[j] = 0.7 + 0.3 * sin(w * t + j);
            qd[j] = 0.3 * w * cos(w * t + j);
        }
        for (j = 0; j < ADAPTARM_M; ++j) { xd[j] = x0[j]; vd[j] = 0.0; ad[j] = 0.0; }
        xd[0] += 0.04 * cos(w * t); xd[1] += 0.04 * sin(w * t);
        vd[0] = -0.04 * w * sin(w * t); vd[1] = 0.04 * w * cos(w * t);
        ad[0] = -0.04 * w * w * cos(w * t); ad[1] = -0.04 * w * w * sin(w * t);
        if (period > 0) {  /* sleep to 200 µs before the deadline, then spin on the clock (as the Python loop) */
            struct timespec wake, now;
            next.tv_nsec += period;
            while (next.tv_nsec >= 1000000000L) { next.tv_nsec -= 1000000000L; next.tv_sec += 1; }
            wake = next;
            wake.tv_nsec -= 200000L;
            if (wake.tv_nsec < 0) { wake.tv_nsec += 1000000000L; wake.tv_sec -= 1; }
            clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &wake, NULL);
            do clock_gettime(CLOCK_MONOTONIC, &now); while (us_between(now, next) > 0.0);
        }
        clock_gettime(CLOCK_MONOTONIC, &a);
        adaptarm_step(&s, q, qd, xd, vd, ad, tau);
        clock_gettime(CLOCK_MONOTONIC, &b);
        sink += tau[0];
        if (i >= 0) {
            us[i] = us_between(a, b);
            if (period > 0 && us_between(next, a) > late) late = us_between(next, a);
        }
    }
    qsort(us, (size_t)steps, sizeof(double), cmp);
    printf("%.6g %.6g %.6g %.6g %.6g %.6g %.3g\n", at(us, steps, 0.5), at(us, steps, 0.99), at(us, steps, 0.999),
           at(us, steps, 0.9999), us[steps - 1], late, sink);
    free(us);
    return 0;
}
"""


def _exported_c(steps: int) -> dict:
    """The C99 export of the paper's controller (2-link, 100/200/100 nodes): its ``adaptarm_step``
    timed in C along a moving trajectory (``cc -O2``), median and p99 — no Python in the loop."""
    import tempfile

    from .experiments import build_scenario, ge1997_config

    ctl = build_scenario(ge1997_config(2)).controller
    with tempfile.TemporaryDirectory() as tmp:
        exe = _build_c_harness(ctl, tmp)
        if exe is None:
            return {"exported_c_step_us_median_2link": None,
                    "exported_c_step_us_median_2link_note": "no C compiler on the PATH"}
        med, p99 = _run_c_harness(exe, steps)[:2]
    return {"exported_c_step_us_median_2link": med, "exported_c_step_us_p99_2link": p99}


def _build_c_harness(controller, folder: str):
    """The controller exported to C (``export_c``) and :data:`_C_HARNESS` around it, built with ``cc -O2`` in
    ``folder``; the executable's path, or None without a C compiler."""
    import shutil
    import subprocess

    from .controllers.export_c import export_c

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    _, c = export_c(controller, folder, 1e-3)
    main = Path(folder) / "bench.c"
    main.write_text(_C_HARNESS)
    exe = Path(folder) / "bench"
    subprocess.run([cc, "-std=c99", "-O2", "-I", folder, str(main), str(c), "-lm", "-o", str(exe)], check=True,
                   capture_output=True)
    return exe


def _run_c_harness(exe, steps: int, period_ns: int = 0, preexec=None) -> list[float]:
    """``[median, p99, p99.9, p99.99, max, wake-up lateness]`` (µs) of the built harness; ``preexec`` runs in the
    child before the harness starts (its scheduling)."""
    import subprocess

    args = [str(exe), str(steps)] + ([str(period_ns)] if period_ns else [])
    run = subprocess.run(args, check=True, capture_output=True, text=True, preexec_fn=preexec)
    return [float(v) for v in run.stdout.split()[:6]]


def _ur5_controller():
    from .controllers import RBFTaskSpaceController
    from .rbf import make_network
    from .robots.pinocchio_robot import PinocchioRobot

    ur = PinocchioRobot.from_example("ur5", task="pose")
    q0 = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
    ur = ur.with_orientation_reference(ur.rotation(q0))
    nets = (make_network(6, 6, 6, layout="lhs", nodes=100, ranges=[[-3, 3]] * 6, seed=0),
            make_network(6, 6, 12, layout="lhs", nodes=200, ranges=[[-3, 3]] * 12, seed=1),
            make_network(6, 1, 6, layout="lhs", nodes=100, ranges=[[-3, 3]] * 6, seed=2))
    return RBFTaskSpaceController(ur, *nets)


def _panda_controller():
    from .controllers import NullSpace, RBFTaskSpaceController
    from .rbf import make_network
    from .robots.pinocchio_robot import PinocchioRobot

    # all 7 arm joints (fingers locked), 6-D pose task: a redundant arm, with the kinematic
    # null-space posture term in the law
    lock = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
    pa = PinocchioRobot.from_example("panda", task="pose", lock=lock)
    q0 = np.array([0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8])
    pa = pa.with_orientation_reference(pa.rotation(q0))
    nets = (make_network(6, 6, 7, layout="lhs", nodes=100, ranges=[[-3, 3]] * 7, seed=0),
            make_network(6, 6, 14, layout="lhs", nodes=200, ranges=[[-3, 3]] * 14, seed=1),
            make_network(6, 1, 7, layout="lhs", nodes=100, ranges=[[-3, 3]] * 7, seed=2))
    return RBFTaskSpaceController(pa, *nets, null_space=NullSpace(7, q0, stiffness=10.0, damping=5.0)), q0


def _latency_ur5(steps: int) -> dict:
    """UR5 and Panda (all 7 joints, null-space term), 6-D pose task, 100/200/100-node networks, along a moving
    trajectory: the compiled law with x and J from the compiled spatial chain."""
    try:
        ctl = _ur5_controller()
        panda, pq0 = _panda_controller()
    except Exception as exc:  # the robots extra is optional: say why the figure is missing
        return {"step_us_median_ur5": None, "step_us_median_ur5_note": f"{type(exc).__name__}: {exc}"}
    q0 = np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])
    fast = _step_latency(ctl, steps, "numba", q0)
    slow = _step_latency(ctl, max(steps // 10, 200), "numpy", q0)
    pf = _step_latency(panda, steps, "numba", pq0)
    return {"step_us_median_ur5": float(np.median(fast)), "step_us_p99_ur5": float(np.percentile(fast, 99)),
            "step_us_median_ur5_numpy": float(np.median(slow)), "ur5_weights": ctl.n_weights,
            "step_us_median_panda": float(np.median(pf)), "step_us_p99_panda": float(np.percentile(pf, 99))}


#: the real-time priority of ``adaptarm bench --tail-sched fifo`` (SCHED_FIFO, 1–99; a user's control thread
#: usually runs at 80 or so, below the kernel's own interrupt threads)
FIFO_PRIORITY = 80


class _Scheduling:
    """The paced loops' scheduling: ``"default"`` (the process as it is) or ``"fifo"`` — SCHED_FIFO at
    :data:`FIFO_PRIORITY`, pinned to one core (the last this process may run on), as a real-time deployment
    runs its control thread. ``apply()`` (in the calling process, or as a child's ``preexec_fn``) and
    ``restore()``; where the system refuses (no privilege), :attr:`what` says so and the loops run as they are."""

    def __init__(self, kind: str = "default"):
        self.kind, self.cpu, self.what = kind, None, "the default scheduler"
        if kind == "fifo":
            self.cpu = max(os.sched_getaffinity(0))
            try:  # the one way to know whether the system allows it: try, then undo
                before = os.sched_getscheduler(0), os.sched_getparam(0)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
                os.sched_setscheduler(0, before[0], before[1])
                self.what = f"SCHED_FIFO priority {FIFO_PRIORITY}, pinned to CPU {self.cpu}"
            except (OSError, AttributeError) as exc:
                self.kind = "default"
                self.what = f"the default scheduler (SCHED_FIFO refused: {exc})"

    def apply(self):
        if self.kind == "fifo":
            self._saved = os.sched_getaffinity(0), os.sched_getscheduler(0), os.sched_getparam(0)
            os.sched_setaffinity(0, {self.cpu})
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))

    def restore(self):
        if self.kind == "fifo":
            cpus, policy, param = self._saved
            os.sched_setscheduler(0, policy, param)
            os.sched_setaffinity(0, cpus)


def _tail_latency(steps: int, sched: str = "default") -> dict:
    """Tail latency in a paced 1 kHz loop (``steps`` consecutive periods each): the UR5 and the 7-joint Panda
    (:func:`_latency_ur5`'s controllers) through the Python step (:func:`_paced_python`) and through the same
    controller exported to C, paced by ``clock_nanosleep`` to absolute deadlines; and the unpaced C step of the
    UR5's controller, the reference the Python step's median is a ratio to. ``sched``: the paced loops'
    scheduling (:class:`_Scheduling`; ``tail_sched`` in the result says what ran)."""
    import tempfile

    try:
        arms = {"ur5": (_ur5_controller(), np.array([0.0, -1.2, 1.6, -1.97, -1.57, 0.0])), "panda": _panda_controller()}
    except Exception as exc:  # the robots extra is optional: say why the figures are missing
        return {"tail_ur5_step_p99_99_us": None, "tail_ur5_step_p99_99_us_note": f"{type(exc).__name__}: {exc}"}
    rt = _Scheduling(sched)
    out = {"tail_steps": steps, "tail_sched": rt.what}
    for name, (ctl, q0) in arms.items():
        rt.apply()
        try:
            out.update({f"tail_{name}_{k}": v for k, v in _paced_python(ctl, steps, q0).items()})
        finally:
            rt.restore()
        with tempfile.TemporaryDirectory() as tmp:
            exe = _build_c_harness(ctl, tmp)
            if exe is None:
                out[f"tail_{name}_c_step_p99_99_us_note"] = "no C compiler on the PATH"
                continue
            if name == "ur5":
                free = _run_c_harness(exe, 50_000)
                out["c_step_us_median_ur5"] = free[0]
            v = _run_c_harness(exe, steps, 1_000_000, preexec=rt.apply if rt.kind == "fifo" else None)
            out.update({f"tail_{name}_c_step_{k}_us": x for (k, _), x in zip(TAIL, v[:5])})
            out[f"tail_{name}_c_wake_late_max_us"] = v[5]
    return out


def _mj_step_alone(base: dict, repeats: int) -> float:
    """The reference of the MuJoCo rows: 10,000 ``mj_step`` calls (10 s at 1 ms) on the UR5 circle's own MuJoCo
    model from its start, from one compiled loop that does nothing else (``compiled.loop_sampled.mj_steps``);
    the best of ``repeats``."""
    from .experiments import build_scenario, parse_config

    cfg = parse_config(base)
    return _mj_steps_of(cfg, build_scenario(cfg), repeats)


def _mj_steps_of(cfg, scn, repeats: int) -> float:
    """The MuJoCo rows' reference for any config: ``t_final`` of ``mj_step`` calls on the run's own plant (a MuJoCo
    plant or a Gymnasium environment) from its start, from one compiled loop that does nothing else; best of
    ``repeats``."""
    from .compiled.loop_sampled import mj_steps
    from .sim.kinds import plant_kind

    plant = plant_kind(cfg.solver.plant).build(cfg.solver, scn.plant, getattr(scn.plant, "path", None))
    try:
        steps = int(round(float(cfg.solver.t_final) / float(plant.physics_dt)))
        plant.reset(scn.q0, scn.qd0)
        io = plant.compiled_io(float(getattr(plant, "control_dt", None) or cfg.solver.control_dt or 1e-3))
        best = None
        for _ in range(repeats + 1):  # the first call compiles or loads the loop
            plant.reset(scn.q0, scn.qd0)
            t0 = time.perf_counter()
            mj_steps(io.addr, steps)
            wall = time.perf_counter() - t0
            best = wall if best is None else min(best, wall)
        return best
    finally:
        close = getattr(plant, "close", None)
        if close is not None:
            close()


class _MjcfWithoutChain:
    """Within it, MJCF arms have no compiled spatial chain (``chain_spatial.from_robot`` answers None for them): the
    sampled loop as it ran before they had one — the periods in Python, x, J and the recorded analysis through
    MuJoCo's Python bindings (``MujocoArm``), each controller step compiled (its x and J from Python)."""

    def __enter__(self):
        from .compiled import chain_spatial

        self._cs, self._real = chain_spatial, chain_spatial._mujoco_arrays
        chain_spatial._BUILT.clear()
        chain_spatial._mujoco_arrays = lambda arm: (None, "an MJCF arm without its chain (adaptarm bench's baseline)")
        return self

    def __exit__(self, *exc):
        self._cs._mujoco_arrays = self._real
        self._cs._BUILT.clear()
        return False


#: the MJCF rows of ``adaptarm bench``: (key, shipped config)
MJCF_ROWS = (("pusher", "pusher_circle.toml"), ("arm3", "arm3_circle.toml"))


def _mjcf_arms(repeats: int) -> dict:
    """MJCF arms, 10 s each: ``configs/pusher_circle.toml`` (Gymnasium's Pusher-v5, 7 joints, 100 Hz, stepped as
    ``mj_step`` in the kernel) and ``configs/arm3_circle.toml`` (an MJCF-only arm in MuJoCo, 1 kHz, a payload at
    5 s): the compiled loop; the Python loop it replaces (:class:`_MjcfWithoutChain`: how these configs ran
    before); the numpy path; ``mj_step`` alone on the same plant. Best of ``repeats`` each."""
    from .experiments import build_scenario, load_config, parse_config, run_scenario

    out = {}
    for key, name in MJCF_ROWS:
        try:
            cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / name)
            base = cfg.model_dump(mode="json")

            def timed(backend, base=base):
                best, res = None, None
                d = json.loads(json.dumps(base))
                d["solver"]["backend"] = backend
                for _ in range(repeats):
                    scn = build_scenario(parse_config(d))
                    t0 = time.perf_counter()
                    res = run_scenario(scn)
                    wall = time.perf_counter() - t0
                    best = wall if best is None else min(best, wall)
                return best, res

            timed("numba")  # load the kernels
            fast, a = timed("numba")
            with _MjcfWithoutChain():
                before, c = timed("numba")
            slow, b = timed("numpy")
            diff = max(float(np.nanmax(np.abs(a.signals[k] - b.signals[k])) / max(1.0, float(np.nanmax(np.abs(b.signals[k])))))
                       for k in a.signals if k not in LOOSE_SIGNALS and np.any(np.isfinite(b.signals[k])))
            mj = _mj_steps_of(cfg, build_scenario(cfg), repeats)
            out.update({f"mjcf_{key}_s": fast, f"mjcf_{key}_python_loop_s": before, f"mjcf_{key}_numpy_s": slow,
                        f"mjcf_{key}_speedup": before / fast, f"mjcf_{key}_over_numpy": slow / fast,
                        f"mjcf_{key}_mj_step_alone_s": mj, f"mjcf_{key}_over_mj_step": fast / mj,
                        f"mjcf_{key}_max_rel_diff": diff, f"mjcf_{key}_loops": [a.info.get("loop"), c.info.get("loop")]})
        except Exception as exc:  # the mujoco / gym extras are optional
            out.update({f"mjcf_{key}_s": None, f"mjcf_{key}_s_note": f"{type(exc).__name__}: {str(exc).splitlines()[0]}"})
    return out


def _plain_c_case2(repeats: int) -> dict:
    """The reference of the paper's rows: examples/c/ge1997_case2.c — the exported law, the 2-link plant and RK4
    entirely in C — built with ``cc -O2`` and run ``repeats`` times (each a whole 10 s study, process start
    included, ~1 ms); the median wall time."""
    import shutil
    import subprocess
    import tempfile

    from .controllers.export_c import export_c
    from .experiments import build_scenario, ge1997_config

    cc = shutil.which("cc") or shutil.which("gcc")
    src = Path(__file__).resolve().parents[2] / "examples" / "c" / "ge1997_case2.c"
    if cc is None or not src.is_file():
        return {"plain_c_case2_s": None, "plain_c_case2_s_note": "no C compiler, or no examples/c in this install"}
    with tempfile.TemporaryDirectory() as tmp:
        _, c = export_c(build_scenario(ge1997_config(2)).controller, tmp, 1e-3)
        exe = Path(tmp) / "case2"
        subprocess.run([cc, "-std=c99", "-O2", "-I", tmp, str(src), str(c), "-lm", "-o", str(exe)], check=True,
                       capture_output=True)
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run([str(exe)], check=True, capture_output=True)
            walls.append(time.perf_counter() - t0)
    return {"plain_c_case2_s": statistics.median(walls)}


def _learning(repeats: int) -> dict:
    """Composite learning on the paper's arm with the lattice layout (``configs/ge1997_lattice.toml``, 10 s at 1 ms,
    RK4, payload at 4 s): the instantaneous form and the memory form (242 weights per task row: a 242 × 242 Θ_k
    each), compiled over the whole 10 s (median of ``repeats``; the memory form once) and on the numpy path over
    the first second (instantaneous) or 0.2 s (memory) — its time per simulated second, ×10, is the 10 s figure
    the speed-up divides — and the two paths' largest relative difference over that common stretch."""
    from .experiments import build_scenario, load_config, replace_fields
    from .sim import simulate

    try:
        base = load_config(Path(__file__).resolve().parents[2] / "configs" / "ge1997_lattice.toml")
    except Exception as exc:  # the shipped configs are not part of every install
        return {"learning_composite_s": None, "learning_composite_s_note": f"{type(exc).__name__}: {exc}"}
    out = {}
    forms = (("composite", {"controller.learning": "composite"}, repeats, 1.0),
             ("memory", {"controller.learning": "composite", "controller.composite.memory": True,
                         "controller.composite.gain": 0.1, "controller.composite.forgetting": 0.2}, 1, 0.2))
    for key, fields, reps, t_numpy in forms:
        scn = build_scenario(replace_fields(base, fields))

        def run(backend, t_final, scn=scn):
            t0 = time.perf_counter()
            res = simulate(scn.plant, scn.controller, scn.reference, q0=scn.q0, t_final=t_final, dt=1e-3,
                           events=scn.events, backend=backend)
            return time.perf_counter() - t0, res

        run("numba", 0.01)  # compile outside the timing
        fast = sorted(run("numba", 10.0)[0] for _ in range(reps))[reps // 2]
        wall_np, slow = run("numpy", t_numpy)
        _, short = run("numba", t_numpy)
        diff = max(float(np.nanmax(np.abs(slow.signals[k] - short.signals[k])) / max(1.0, float(np.nanmax(np.abs(slow.signals[k])))))
                   for k in slow.signals if k not in LOOSE_SIGNALS and np.any(np.isfinite(slow.signals[k])))
        out.update({f"learning_{key}_s": fast, f"learning_{key}_numpy_per_s": wall_np / t_numpy,
                    f"learning_{key}_speedup": 10.0 * wall_np / t_numpy / fast, f"learning_{key}_max_rel_diff": diff})
    return out


def _first_runs(ur5: bool) -> dict:
    """What a new user's first commands cost, numba compiling from an empty cache: ``adaptarm reproduce ge1997``
    (the README's main job) and, with ``ur5`` and the extras ``urdf`` and ``mujoco``, ``adaptarm simulate
    configs/ur5_circle.toml`` — each a fresh process with ``NUMBA_CACHE_DIR`` an empty folder, wall time from
    process start to exit, then the same command again on the cache it filled (``…_warm_s``): the difference
    is what compiling cost."""
    import importlib.util
    import subprocess
    import sys

    config = Path(__file__).resolve().parents[2] / "configs" / "ur5_circle.toml"
    cases = [("first_reproduce", ["reproduce", "ge1997"])]
    note = {}
    if not ur5:
        note["first_ur5_mujoco_s_note"] = "skipped (--quick)"
    elif not (config.is_file() and all(importlib.util.find_spec(m) for m in ("pinocchio", "mujoco"))):
        note["first_ur5_mujoco_s_note"] = "needs the extras urdf and mujoco and configs/ in this install"
    else:
        cases.append(("first_ur5_mujoco", ["simulate", str(config)]))
    out = dict(note)
    for key, argv in cases:
        with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as results:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            for suffix in ("_s", "_warm_s"):
                t0 = time.perf_counter()
                done = subprocess.run([sys.executable, "-m", "adaptarm", *argv, "--out", results], env=env,
                                      capture_output=True, text=True)
                wall = time.perf_counter() - t0
                if done.returncode != 0:
                    out[key + "_s_note"] = f"exit {done.returncode}: {done.stderr.strip().splitlines()[-1:]}"
                    break
                out[key + suffix] = wall
    return out


def _real_arms(repeats: int) -> dict:
    """``configs/ur5_circle.toml`` (UR5, MuJoCo plant, 10 s at 1 kHz) on the compiled and the numpy
    path of the sampled loop, with and without the per-sample task-space analysis, and the same
    scenario on the project's own plant (Pinocchio ABA, RK4 sub-steps) in sampled mode, and in the
    paper's continuous mode on both paths."""
    try:
        from .experiments import build_scenario, load_config, parse_config, run_scenario

        base = load_config(Path(__file__).resolve().parents[2] / "configs" / "ur5_circle.toml").model_dump(mode="json")
    except Exception as exc:  # the robots / mujoco extras are optional, and so are the shipped configs
        return {"ur5_circle_mujoco_s": None, "ur5_circle_mujoco_s_note": f"{type(exc).__name__}: {exc}"}

    def timed(reference=None, **solver):
        d = json.loads(json.dumps(base))
        d["solver"].update(solver)
        if reference is not None:
            d["reference"] = reference
        scn = build_scenario(parse_config(d))
        best, res = None, None
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = run_scenario(scn)
            wall = time.perf_counter() - t0
            best = wall if best is None else min(best, wall)
        return best, res

    try:
        timed(backend="numba")  # load kernels
        out = {}
        fast, a = timed(backend="numba")
        slow, b = timed(backend="numpy")
        # relative to each signal's scale; ‖C_x‖ (numpy's J̇ by central differences) and cond J (the
        # compiled Jacobi SVD) are pinned more loosely by the tests
        diff = max(float(np.nanmax(np.abs(a.signals[k] - b.signals[k])) / max(1.0, float(np.nanmax(np.abs(b.signals[k])))))
                   for k in a.signals if k not in LOOSE_SIGNALS and np.any(np.isfinite(a.signals[k])))
        out.update(ur5_circle_mujoco_s=fast, ur5_circle_mujoco_numpy_s=slow, ur5_circle_mujoco_speedup=slow / fast,
                   ur5_circle_mujoco_max_rel_diff=diff)
        # the same circle as a 1,000-waypoint quintic spline: the compiled piecewise-polynomial reference
        c, rho, w = np.asarray(base["reference"]["center"], float), base["reference"]["radius"], base["reference"]["omega"]
        tk = np.linspace(0.0, base["solver"]["t_final"], 1000)
        pts = np.tile(c, (tk.size, 1))
        pts[:, 0] += rho * np.cos(w * tk)
        pts[:, 1] += rho * np.sin(w * tk)
        spline = {"type": "spline", "points": pts.tolist(), "times": tk.tolist()}
        timed(reference=spline, backend="numba")  # build once (the quintic's solve), as every row
        spl, _ = timed(reference=spline, backend="numba")
        out.update(ur5_spline1000_mujoco_s=spl, ur5_spline1000_over_circle=spl / fast)
        fast_na, _ = timed(backend="numba", record_analysis=False)
        slow_na, _ = timed(backend="numpy", record_analysis=False)
        out.update(ur5_circle_mujoco_no_analysis_s=fast_na, ur5_circle_mujoco_no_analysis_numpy_s=slow_na,
                   ur5_circle_mujoco_no_analysis_speedup=slow_na / fast_na)
        mj = _mj_step_alone(base, repeats)
        out.update(mj_step_alone_10s=mj, ur5_circle_mujoco_no_analysis_over_mj_step=fast_na / mj,
                   ur5_circle_mujoco_over_mj_step=fast / mj)
        # the own plant sampled: whole periods in one kernel (compiled.loop_sampled.sampled_model), against the
        # Python loop it replaces (ModelPlant: Pinocchio's ABA under RK4 sub-steps, one compiled controller step)
        timed(plant="internal", mode="sampled", backend="numba")  # load the kernel
        own, o = timed(plant="internal", mode="sampled", backend="numba")
        own_na, _ = timed(plant="internal", mode="sampled", backend="numba", record_analysis=False)
        own_py, op = timed(plant="internal", mode="sampled", backend="numpy")
        odiff = max(float(np.nanmax(np.abs(o.signals[k] - op.signals[k])) / max(1.0, float(np.nanmax(np.abs(op.signals[k])))))
                    for k in o.signals if k not in LOOSE_SIGNALS and np.any(np.isfinite(op.signals[k])))
        out.update(ur5_own_plant_s=own, ur5_own_plant_no_analysis_s=own_na, ur5_own_plant_numpy_s=own_py,
                   ur5_own_plant_speedup=own_py / own, ur5_own_plant_max_rel_diff=odiff)
        # the paper's continuous co-simulation on the own plant: one compiled kernel (compiled spatial chain)
        timed(plant="internal", mode="continuous", backend="numba")  # load the kernel
        cont, c = timed(plant="internal", mode="continuous", backend="numba")
        cont_np, cn = timed(plant="internal", mode="continuous", backend="numpy")
        cdiff = max(float(np.nanmax(np.abs(c.signals[k] - cn.signals[k])) / max(1.0, float(np.nanmax(np.abs(cn.signals[k])))))
                    for k in c.signals if k not in LOOSE_SIGNALS and np.any(np.isfinite(cn.signals[k])))
        out.update(ur5_own_plant_continuous_s=cont, ur5_own_plant_continuous_numpy_s=cont_np,
                   ur5_own_plant_continuous_speedup=cont_np / cont, ur5_own_plant_continuous_max_rel_diff=cdiff,
                   ur5_own_plant_sampled_over_continuous=own / cont)
        return out
    except Exception as exc:
        return {"ur5_circle_mujoco_s": None, "ur5_circle_mujoco_s_note": f"{type(exc).__name__}: {exc}"}


def _sweep(runs: int, workers: int) -> dict:
    from .experiments.ge1997 import ge1997_config
    from .experiments.sweep import SweepConfig, run_point, run_sweep, sweep_points

    cfg = SweepConfig.model_validate({
        "name": f"bench_{runs}", "base": "(in memory)", "sampling": {"method": "lhs", "samples": runs, "seed": 1},
        "parameters": [{"field": "controller.K", "low": 2.0, "high": 40.0, "log": True},
                       {"field": "controller.Lambda", "low": 1.0, "high": 10.0},
                       {"field": "controller.Gamma", "low": 0.005, "high": 0.1, "log": True}],
    })
    base = ge1997_config(2).model_dump(mode="json")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        summary = run_sweep(cfg, base, d, workers=workers, progress=False)
        wall = time.perf_counter() - t0
    # the same points one after another in this process, each a whole sweep point (build, run, metrics, its
    # record written): what the sweep would take with no worker start-up, scheduling or collation
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        for point in sweep_points(cfg):
            run_point(base, point, d)
        serial = time.perf_counter() - t0
    return {f"sweep_{runs}_s": wall, "sweep_workers": workers, "sweep_statuses": summary["statuses"],
            "sweep_serial_s": serial, "sweep_over_ideal": wall / (serial / workers)}


def _scaling(steps: int) -> dict:
    """Per-step controller cost against nodes per element (2-link, distinct LHS nodes) and joints."""
    from .controllers import RBFTaskSpaceController
    from .rbf import make_network
    from .robots import CartesianPointMass, Ge1997TwoLink, PlanarArm

    rows_nodes = []
    arm = Ge1997TwoLink()
    for nodes in (10, 30, 100, 300, 1000):
        nets = (make_network(2, 2, 2, layout="lhs", nodes=nodes, ranges=[[-3, 3]] * 2, seed=0),
                make_network(2, 2, 4, layout="lhs", nodes=2 * nodes, ranges=[[-3, 3]] * 4, seed=1),
                make_network(2, 1, 2, layout="lhs", nodes=nodes, ranges=[[-3, 3]] * 2, seed=2))
        ctl = RBFTaskSpaceController(arm, *nets)
        rows_nodes.append({"nodes_per_element": nodes, "weights": ctl.n_weights,
                           "numba_us": float(np.median(_step_latency(ctl, steps, "numba"))),
                           "numpy_us": float(np.median(_step_latency(ctl, max(steps // 10, 200), "numpy")))})
    rows_joints = []
    for n in (2, 3, 6):
        if n == 2:
            kin, backend = Ge1997TwoLink(), "numba"
        elif n == 3:
            kin, backend = PlanarArm((0.5, 0.4, 0.3), (1.0, 1.0, 1.0), task="pose"), "numba"
        else:  # UR5 pose task (Pinocchio kinematics + compiled law), or a 6-D point mass without it
            try:
                ctl = _ur5_controller()
                rows_joints.append({"joints": 6, "weights": ctl.n_weights, "robot": "ur5",
                                    "numpy_us": float(np.median(_step_latency(ctl, max(steps // 10, 200), "numpy"))),
                                    "numba_us": float(np.median(_step_latency(ctl, steps, "numba")))})
                continue
            except Exception:
                kin, backend = CartesianPointMass(mass=1.0, dim=6), "numpy"
        nets = (make_network(n, n, n, layout="lhs", nodes=100, ranges=[[-2, 2]] * n, seed=0),
                make_network(n, n, 2 * n, layout="lhs", nodes=200, ranges=[[-2, 2]] * (2 * n), seed=1),
                make_network(n, 1, n, layout="lhs", nodes=100, ranges=[[-2, 2]] * n, seed=2))
        ctl = RBFTaskSpaceController(kin, *nets)
        row = {"joints": n, "weights": ctl.n_weights,
               "numpy_us": float(np.median(_step_latency(ctl, max(steps // 10, 200), "numpy")))}
        row["numba_us"] = float(np.median(_step_latency(ctl, steps, "numba"))) if backend == "numba" else None
        rows_joints.append(row)
    return {"scaling_nodes": rows_nodes, "scaling_joints": rows_joints}


def _plot(out: Path, sc: dict) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    a1, a2 = fig.subplots(1, 2)
    nodes = [r["nodes_per_element"] for r in sc["scaling_nodes"]]
    a1.loglog(nodes, [r["numba_us"] for r in sc["scaling_nodes"]], "C0-o", label="compiled")
    a1.loglog(nodes, [r["numpy_us"] for r in sc["scaling_nodes"]], "C3-s", label="numpy")
    a1.set_xlabel("nodes per element (D, G; C has twice as many)")
    a1.set_ylabel("controller step (µs)")
    a1.set_title("2-link, distinct LHS centres")
    a1.legend()
    j = [r["joints"] for r in sc["scaling_joints"]]
    a2.semilogy(j, [r["numpy_us"] for r in sc["scaling_joints"]], "C3-s", label="numpy")
    jj = [(r["joints"], r["numba_us"]) for r in sc["scaling_joints"] if r["numba_us"] is not None]
    a2.semilogy([a for a, _ in jj], [b for _, b in jj], "C0-o", label="compiled")
    a2.set_xlabel("joints (= task dimension)")
    a2.set_title("100/200/100 nodes per element")
    a2.legend()
    fig.tight_layout()
    return write_figure(fig, out / "scaling.png")


def _table(res: dict) -> str:
    targets = [("paper_case2_s", "≤ 0.10 s", lambda v: v <= 0.10), ("paper_case2_speedup", "≥ 250", lambda v: v >= 250),
               ("paper_case2_over_plain_c", "< 1 (over examples/c/ge1997_case2.c, same run)", lambda v: v < 1),
               ("paper_case2_max_abs_diff", "≤ 1e-9", lambda v: v <= 1e-9),
               ("lhs_case2_s", "≤ 0.089 s (2.5 × faster than 0.222 s, version 0.1.0 here)", lambda v: v <= 0.089),
               ("lhs_case2_speedup", "(over numpy, same run)", lambda v: True),
               ("lhs_case2_max_abs_diff", "≤ 1e-9", lambda v: v <= 1e-9),
               ("step_us_median_2link", "≤ 10 µs", lambda v: v <= 10), ("step_us_p99_2link", "≤ 30 µs", lambda v: v <= 30),
               ("exported_c_step_us_median_2link", "(reported: the C export's step, timed in C)", lambda v: True),
               ("exported_c_step_us_p99_2link", "(reported)", lambda v: True),
               ("step_us_median_ur5", "≤ 6 µs (moving q)", lambda v: v <= 6),
               ("step_us_p99_ur5", "≤ 25 µs (moving q)", lambda v: v <= 25),
               ("step_us_median_panda", "≤ 8 µs (moving q)", lambda v: v <= 8),
               ("ur5_step_over_c", "≤ 3 (UR5 step's median over the same controller's C step, same run)",
                lambda v: v <= 3)]
    for arm in ("ur5", "panda"):  # the paced 1 kHz loop (GC frozen and off, τ into the loop's buffer)
        targets += [(f"tail_{arm}_step_p99_99_us", f"≤ 50 µs ({arm}, Python step, paced 1 kHz)", lambda v: v <= 50),
                    (f"tail_{arm}_step_max_us", "(reported)", lambda v: True),
                    (f"tail_{arm}_alloc_peak_bytes", "(reported: transient, tracemalloc)", lambda v: True),
                    (f"tail_{arm}_alloc_growth_bytes", "0 (2,000 more steps hold no more, tracemalloc)",
                     lambda v: v == 0),
                    (f"tail_{arm}_c_step_p99_99_us", f"≤ 10 µs ({arm}, exported C step, paced 1 kHz)",
                     lambda v: v <= 10),
                    (f"tail_{arm}_c_step_max_us", "(reported)", lambda v: True)]
    for key, name in MJCF_ROWS:
        targets += [(f"mjcf_{key}_s", f"(reported: configs/{name}, 10 s, compiled loop)", lambda v: True),
                    (f"mjcf_{key}_speedup", "≥ 5 (over the Python loop it replaces, same run)", lambda v: v >= 5),
                    (f"mjcf_{key}_over_mj_step", "(reported: over mj_step alone on the same plant, same run)",
                     lambda v: True),
                    (f"mjcf_{key}_max_rel_diff", "≤ 1e-9 (against numpy, but ‖C_x‖, cond J)", lambda v: v <= 1e-9)]
    targets += [("learning_composite_s", "(reported: composite learning, lattice layout, 10 s compiled)", lambda v: True),
                ("learning_composite_speedup", "≥ 10 (compiled over numpy, per simulated second)", lambda v: v >= 10),
                ("learning_composite_max_rel_diff", "≤ 1e-9 (the first second on both paths)", lambda v: v <= 1e-9),
                ("learning_memory_s", "(reported: the memory form, 242 × 242 Θ_k per row, 10 s compiled)", lambda v: True),
                ("learning_memory_speedup", "≥ 10 (compiled over numpy, per simulated second)", lambda v: v >= 10),
                ("learning_memory_max_rel_diff", "≤ 1e-9 (the first 0.2 s on both paths)", lambda v: v <= 1e-9)]
    targets += [("first_reproduce_s", "≤ 60 s (adaptarm reproduce ge1997, empty numba cache, process start to exit)",
                 lambda v: v <= 60),
                ("first_reproduce_warm_s", "(reported: the same command on the cache it filled)", lambda v: True),
                ("first_ur5_mujoco_s", "(reported: adaptarm simulate configs/ur5_circle.toml, empty cache)", lambda v: True),
                ("first_ur5_mujoco_warm_s", "(reported: the same, cached)", lambda v: True)]
    targets += [("ur5_circle_mujoco_s", "≤ 0.4 s (10 s at 1 kHz, analysis recorded)", lambda v: v <= 0.4),
                ("ur5_circle_mujoco_speedup", "≥ 5 (compiled over numpy)", lambda v: v >= 5),
                ("ur5_circle_mujoco_no_analysis_s", "≤ 0.25 s (analysis off)", lambda v: v <= 0.25),
                ("ur5_spline1000_over_circle", "≤ 1.2 (a 1,000-knot spline against the circle)", lambda v: v <= 1.2),
                ("ur5_circle_mujoco_no_analysis_speedup", "≥ 5 (compiled over numpy)", lambda v: v >= 5),
                ("ur5_circle_mujoco_max_rel_diff", "≤ 1e-9 (but ‖C_x‖, cond J)", lambda v: v <= 1e-9),
                ("ur5_circle_mujoco_no_analysis_over_mj_step", "≤ 1.6 (over mj_step alone, same run)",
                 lambda v: v <= 1.6),
                ("ur5_circle_mujoco_over_mj_step", "(reported: analysis recorded, over mj_step alone)", lambda v: True),
                ("ur5_own_plant_continuous_s", "≤ 0.2 s (continuous, analysis recorded)", lambda v: v <= 0.2),
                ("ur5_own_plant_continuous_speedup", "≥ 10 (compiled over numpy)", lambda v: v >= 10),
                ("ur5_own_plant_continuous_max_rel_diff", "≤ 1e-9 (but ‖C_x‖, cond J)", lambda v: v <= 1e-9),
                ("ur5_own_plant_s", "≤ 2 s", lambda v: v <= 2.0),
                ("ur5_own_plant_no_analysis_s", "≤ 2 s", lambda v: v <= 2.0),
                ("ur5_own_plant_sampled_over_continuous", "≤ 1.2 (sampled over continuous, same run)",
                 lambda v: v <= 1.2),
                ("ur5_own_plant_max_rel_diff", "≤ 1e-9 (but ‖C_x‖, cond J)", lambda v: v <= 1e-9)]
    sweep_key = next((k for k in res if k.startswith("sweep_") and k.endswith("_s") and k[6:-2].isdigit()), None)
    if sweep_key:
        runs = int(sweep_key[len("sweep_"):-len("_s")])
        if runs == 1000:
            targets.append((sweep_key, "≤ 15 s (1,000 runs)", lambda v: v <= 15))
        else:  # a smaller (or larger) sweep is held to the 1,000-run target in proportion
            limit = 15.0 * runs / 1000
            targets.append((sweep_key, f"≤ {limit:.3g} s ({runs:,} runs: the 1,000-run target of 15 s × {runs / 1000:g})",
                            lambda v, limit=limit: v <= limit))
    targets.append(("sweep_over_ideal", "≤ 1.15 (sweep wall over the same runs one by one ÷ workers, same run)",
                    lambda v: v <= 1.15))
    lines = ["| figure | measured | target | met |", "|---|---|---|---|"]
    for key, target, ok in targets:
        v = res.get(key)
        if v is None and res.get("parts") and key + "_note" not in res:
            continue  # a part that was not asked for
        if v is None:
            lines.append(f"| `{key}` | not measured ({res.get(key + '_note', 'n/a')}) | {target} | – |")
        else:
            lines.append(f"| `{key}` | {v:.3g} | {target} | {'yes' if ok(v) else 'no'} |")
    if res.get("tail_sched"):
        lines.append(f"| tail loops' scheduling | {res['tail_sched']} | | |")
    lines.append("")
    ur5 = (f"; UR5 step {res['step_us_median_ur5_numpy']:.0f} µs (×{res['step_us_median_ur5_numpy'] / res['step_us_median_ur5']:.0f})"
           if res.get("step_us_median_ur5") else "")
    lhs = f"; LHS Case 2 {res['lhs_case2_numpy_s']:.2f} s" if res.get("lhs_case2_numpy_s") else ""
    if res.get("paper_case2_numpy_s") and res.get("step_us_median_2link_numpy"):
        lines.append(f"numpy reference: paper Case 2 {res['paper_case2_numpy_s']:.2f} s{lhs}; "
                     f"2-link step {res['step_us_median_2link_numpy']:.1f} µs (×{res['step_speedup_2link']:.0f}){ur5}")
    if res.get("ur5_circle_mujoco_s"):
        lines.append(f"ur5_circle in MuJoCo (10 s, 1 kHz): compiled {res['ur5_circle_mujoco_s']:.2f} s, numpy"
                     f" {res['ur5_circle_mujoco_numpy_s']:.2f} s; without the task-space analysis"
                     f" {res['ur5_circle_mujoco_no_analysis_s']:.2f} s and {res['ur5_circle_mujoco_no_analysis_numpy_s']:.2f} s;"
                     f" own plant (sampled, one kernel) {res['ur5_own_plant_s']:.2f} s ({res['ur5_own_plant_no_analysis_s']:.2f} s"
                     f" without the analysis), its Python loop {res.get('ur5_own_plant_numpy_s', float('nan')):.2f} s")
    if res.get("ur5_own_plant_continuous_s"):  # part "arms"
        lines.append(f"ur5_circle on the own plant, continuous (the paper's co-simulation, analysis recorded): compiled"
                     f" {res['ur5_own_plant_continuous_s']:.3f} s, numpy {res['ur5_own_plant_continuous_numpy_s']:.2f} s")
    if res.get("step_us_median_ur5") and res.get("step_us_median_panda"):  # part "arms-step"
        lines.append(f"real-time step along a moving trajectory: UR5 {res['step_us_median_ur5']:.1f} µs median,"
                     f" {res['step_us_p99_ur5']:.1f} µs p99; Panda (7 joints, null-space term) {res['step_us_median_panda']:.1f} µs,"
                     f" {res['step_us_p99_panda']:.1f} µs p99")
    if "scaling_nodes" not in res:
        return "\n".join(lines)
    lines.append("")
    lines.append("| nodes per element | weights | compiled step (µs) | numpy step (µs) |")
    lines.append("|---|---|---|---|")
    for r in res["scaling_nodes"]:
        lines.append(f"| {r['nodes_per_element']} | {r['weights']} | {r['numba_us']:.2f} | {r['numpy_us']:.1f} |")
    lines.append("")
    lines.append("| joints | weights | compiled step (µs) | numpy step (µs) |")
    lines.append("|---|---|---|---|")
    for r in res["scaling_joints"]:
        nb = f"{r['numba_us']:.2f}" if r["numba_us"] is not None else "–"
        lines.append(f"| {r['joints']} | {r['weights']} | {nb} | {r['numpy_us']:.1f} |")
    return "\n".join(lines)


def run_bench(out_dir, *, quick: bool = False, sweep_runs: int | None = None, workers: int | None = None,
              tail_steps: int | None = None, tail_sched: str = "default", only=None, progress=None) -> dict:
    """Run every benchmark (or the parts named in ``only``, of :data:`PARTS`), write ``bench.json``, ``bench.md``
    and ``scaling.png``; return the results.

    ``progress(message)`` is called before each part (what it measures) and after it (its wall time).
    ``tail_steps``: the periods of each paced 1 kHz loop of the tail-latency part (default 100,000, 100 s each;
    10⁶ for the p99.99 of a long run); ``tail_sched``: their scheduling, ``"default"`` or ``"fifo"``
    (SCHED_FIFO on one pinned core, where the system allows it).
    """
    from . import compiled
    from .errors import MissingExtraError

    if not compiled.available():
        raise MissingExtraError("adaptarm bench", "fast")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = {"machine": _machine(), "quick": quick, "parts": list(only) if only is not None else None}
    runs, n_workers = sweep_runs or (100 if quick else 1000), workers or os.cpu_count() or 1
    c2, n2 = (3, 1) if quick else (7, 3)
    ra = 1 if quick else 3
    tail = tail_steps or (5_000 if quick else 100_000)  # periods of 1 ms: 100 s of paced loop per path
    parts = [
        ("paper", f"paper Case 2, 10 s RK4: compiled ×{c2}, numpy reference ×{n2}; the same study in plain C ×{c2}",
         lambda: {**_paper_case2(c2, n2), **_plain_c_case2(c2)}),
        ("lhs", f"Case 2 with Latin-hypercube centres (1,400 distinct weights): compiled ×{c2}, numpy ×{n2}",
         lambda: _lhs_case2(c2, n2)),
        ("step", f"real-time step, 2-link: {20_000 if quick else 200_000:,} steps per path",
         lambda: _latency(20_000 if quick else 200_000)),
        ("c-step", f"the C99 export's step, 2-link, timed in C: {20_000 if quick else 200_000:,} steps",
         lambda: _exported_c(20_000 if quick else 200_000)),
        ("arms-step", f"real-time step along a moving trajectory, UR5 and Panda (compiled spatial chain): {5_000 if quick else 50_000:,} steps per path",
         lambda: _latency_ur5(5_000 if quick else 50_000)),
        ("arms", f"ur5_circle in MuJoCo and on the own plant, compiled and numpy, ×{ra}", lambda: _real_arms(ra)),
        ("mjcf", f"MJCF arms (Pusher-v5 through Gymnasium's model, an MJCF-only arm in MuJoCo): compiled loop, the"
         f" Python loop it replaces, numpy, mj_step alone, ×{ra}", lambda: _mjcf_arms(ra)),
        ("learning", f"composite learning (instantaneous ×{c2}, memory form ×1) on the lattice layout, 10 s compiled;"
         " numpy over 1 s and 0.2 s", lambda: _learning(c2)),
        ("first", "first runs from an empty numba cache: adaptarm reproduce ge1997" + ("" if quick else ", the UR5 circle in MuJoCo")
         + " (fresh processes), then each again on its cache", lambda: _first_runs(not quick)),
        ("tail", f"tail latency in a paced 1 kHz loop, UR5 and Panda, Python step and exported C step: {tail:,} periods each"
         + (" under SCHED_FIFO" if tail_sched == "fifo" else ""), lambda: _tail_latency(tail, tail_sched)),
        ("sweep", f"sweep of {runs:,} runs of the paper's study on {n_workers} worker(s)", lambda: _sweep(runs, n_workers)),
        ("scaling", f"step cost against network size and joints, {2_000 if quick else 20_000:,} steps each",
         lambda: _scaling(2_000 if quick else 20_000)),
    ]
    if only is not None:
        parts = [part for part in parts if part[0] in only]
    say = progress or (lambda msg: None)
    for i, (_, what, run) in enumerate(parts, 1):
        say(f"[{i}/{len(parts)}] {what} …")
        t0 = time.perf_counter()
        res.update(run())
        say(f"[{i}/{len(parts)}] done in {time.perf_counter() - t0:.1f} s")
    if res.get("paper_case2_s") and res.get("plain_c_case2_s"):
        res["paper_case2_over_plain_c"] = res["paper_case2_s"] / res["plain_c_case2_s"]
    if res.get("step_us_median_ur5") and res.get("c_step_us_median_ur5"):
        res["ur5_step_over_c"] = res["step_us_median_ur5"] / res["c_step_us_median_ur5"]
    if "scaling_nodes" in res:
        res["scaling_plot"] = str(_plot(out, res))
    atomic_write(out / "bench.json", json.dumps(res, indent=2) + "\n")  # the measurements first: kept whatever follows
    table = _table(res)
    atomic_write(out / "bench.md", table + "\n")
    res["table"] = table
    return res
