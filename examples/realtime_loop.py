"""A 1 kHz control loop around the paper's controller, with the plant standing in for a robot.

The controller runs one sample at a time through RealtimeStepper (forward-Euler adaptation,
weights held inside); the "robot" is the 2-link arm integrated with
RK4 over each 1 ms period under a zero-order hold. Prints the tracking error and the median
controller latency.

    python examples/realtime_loop.py [seconds]
"""

import sys
import time

import numpy as np

import adaptarm as aa
from adaptarm.sim.integrators import rk4_step


def main(seconds: float = 10.0) -> dict:
    scn = aa.build_scenario(aa.ge1997_config(2))
    plant = scn.plant
    stepper = aa.RealtimeStepper(scn.controller, dt=1e-3)  # holds the weights
    q, qd = scn.q0.copy(), np.zeros(2)
    errors, lat = [], []
    steps = int(round(seconds / 1e-3))
    for k in range(steps):
        t = k * 1e-3
        if t >= 4.0 and plant.payload == 0.0:
            plant = plant.with_payload(0.5)  # the paper's payload at 4 s
        ref = scn.reference.evaluate(t)
        x_d = ref[0]
        t0 = time.perf_counter()
        tau = stepper.step(q, qd, ref)
        lat.append(time.perf_counter() - t0)
        # the robot: one 1 ms period with the torque held
        y = rk4_step(lambda s, yy: np.concatenate([yy[2:], plant.forward_dynamics(yy[:2], yy[2:], tau)]), t,
                     np.concatenate([q, qd]), 1e-3)
        q, qd = y[:2], y[2:]
        errors.append(np.linalg.norm(x_d - plant.forward_kinematics(q)))
    errors = np.asarray(errors)
    out = {
        "backend": stepper.backend,
        "rms_error": float(np.sqrt(np.mean(errors**2))),
        "rms_error_after_4s": float(np.sqrt(np.mean(errors[int(4 / 1e-3):] ** 2))) if seconds > 4 else float("nan"),
        "step_us_median": float(np.median(lat) * 1e6),
    }
    return out


if __name__ == "__main__":
    r = main(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0)
    print(f"backend {r['backend']}: rms error {r['rms_error']:.4f} m (after 4 s: {r['rms_error_after_4s']:.4f} m), "
          f"controller step median {r['step_us_median']:.1f} µs")
