"""A 1 kHz control loop around the paper's controller, with the plant standing in for a robot.

The controller runs one sample at a time through RealtimeStepper (forward-Euler adaptation,
weights held inside); the "robot" is the 2-link arm integrated with
RK4 over each 1 ms period under a zero-order hold. Prints the tracking error and the controller
step's latency (median, p99, max).

The loop keeps a real-time loop's discipline: the garbage collector frozen and off while it runs
(``gc.freeze``, ``gc.disable``: no collection pause inside a period), τ written into the loop's own
buffer (``step(q, qd, ref, out=tau)``: no array allocated per sample), and with ``--paced`` a
sleep-until schedule to absolute 1 ms deadlines (sleep to 200 µs before each, then spin on the clock),
counting the periods that overran. ``adaptarm bench`` measures the same loop's tail latency.

    python examples/realtime_loop.py [seconds] [--paced]
"""

import gc
import sys
import time

import numpy as np

import adaptarm as aa
from adaptarm.sim.integrators import rk4_step

PERIOD_NS = 1_000_000


def main(seconds: float = 10.0, paced: bool = False) -> dict:
    scn = aa.build_scenario(aa.ge1997_config(2))
    plant = scn.plant
    stepper = aa.RealtimeStepper(scn.controller, dt=1e-3)  # holds the weights
    q, qd = scn.q0.copy(), np.zeros(2)
    tau = np.zeros(2)  # the loop's own torque buffer
    steps = int(round(seconds / 1e-3))
    errors, lat = np.empty(steps), np.empty(steps, dtype=np.int64)
    overruns = 0
    clock = time.perf_counter_ns
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        deadline = clock() + PERIOD_NS
        for k in range(steps):
            t = k * 1e-3
            if t >= 4.0 and plant.payload == 0.0:
                plant = plant.with_payload(0.5)  # the paper's payload at 4 s
            ref = scn.reference.evaluate(t)
            if paced:
                rest = deadline - clock()
                if rest > 200_000:
                    time.sleep((rest - 200_000) * 1e-9)
                while clock() < deadline:
                    pass
            t0 = clock()
            stepper.step(q, qd, ref, out=tau)
            lat[k] = clock() - t0
            # the robot: one 1 ms period with the torque held
            y = rk4_step(lambda s, yy: np.concatenate([yy[2:], plant.forward_dynamics(yy[:2], yy[2:], tau)]), t,
                         np.concatenate([q, qd]), 1e-3)
            q, qd = y[:2], y[2:]
            errors[k] = np.linalg.norm(ref[0] - plant.forward_kinematics(q))
            if paced:
                overruns += clock() > deadline + PERIOD_NS  # this period's work ran into the next one
                deadline += PERIOD_NS
    finally:
        gc.enable()
        gc.unfreeze()
    us = lat / 1e3
    return {
        "backend": stepper.backend,
        "rms_error": float(np.sqrt(np.mean(errors**2))),
        "rms_error_after_4s": float(np.sqrt(np.mean(errors[int(4 / 1e-3):] ** 2))) if seconds > 4 else float("nan"),
        "step_us_median": float(np.median(us)), "step_us_p99": float(np.percentile(us, 99)),
        "step_us_max": float(us.max()), "overruns": int(overruns), "paced": paced,
    }


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--paced"]
    r = main(float(args[0]) if args else 10.0, paced="--paced" in sys.argv[1:])
    print(f"backend {r['backend']}: rms error {r['rms_error']:.4f} m (after 4 s: {r['rms_error_after_4s']:.4f} m), "
          f"controller step median {r['step_us_median']:.1f} µs, p99 {r['step_us_p99']:.1f} µs, max"
          f" {r['step_us_max']:.1f} µs" + (f"; {r['overruns']} overrun periods" if r["paced"] else ""))
