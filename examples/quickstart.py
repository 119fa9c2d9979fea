"""The paper's Case 2 through the library API (the README's example).

    python examples/quickstart.py
"""

import numpy as np

import adaptarm as aa


def main(t_final: float = 10.0) -> dict:
    plant = aa.Ge1997TwoLink()  # the true arm (the controller never sees D, C, G)
    kin = aa.Ge1997TwoLink()  # the controller's kinematics: x(q), J(q) only
    ctl = aa.RBFTaskSpaceController(
        kin,
        aa.make_network(2, 2, 2, layout="paper", nodes=100, sigma2=10.0),  # {Ξ(q)} for D_x
        aa.make_network(2, 2, 4, layout="paper", nodes=200, sigma2=10.0),  # {Z(z)} for C_x, z = [q; q̇]
        aa.make_network(2, 1, 2, layout="paper", nodes=100, sigma2=10.0),  # {H(q)} for G_x
        K=10.0, Lambda=5.0, Gamma=0.02, Q=0.1, N=5.0,
    )
    res = aa.simulate(plant, ctl, aa.Ge1997Circle(), q0=[0.0, np.pi / 2], t_final=t_final, dt=1e-3,
                      events=[aa.PayloadChange(4.0, 0.5)])
    return aa.tracking_metrics(res)


if __name__ == "__main__":
    m = main()
    print(f"rms error {m['rms_error']:.4f} m, after the payload {m['rms_error_4_10']:.4f} m [{m['status']}]")
