"""Task-space dynamics (eq. 4.2–4.6): consistency with joint space, Properties 1 and 2."""

import numpy as np
import pytest

from adaptarm.errors import SingularityError
from adaptarm.robots import Ge1997TwoLink, PlanarArm
from adaptarm.taskspace import task_force, task_space_dynamics

H = 1e-6

MODELS = {
    "ge1997": Ge1997TwoLink(payload=0.5),
    "planar3_pose": PlanarArm((0.5, 0.4, 0.3), (2.0, 1.5, 1.0), payload=0.4, task="pose"),
}


def well_conditioned_states(model, rng, count=5):
    out = []
    while len(out) < count:
        q = rng.uniform(-np.pi, np.pi, model.n_joints)
        if np.linalg.cond(model.jacobian(q)) < 20:
            out.append((q, rng.normal(size=model.n_joints)))
    return out


@pytest.mark.parametrize("name", MODELS)
def test_task_space_equation_of_motion(name, rng):
    """D_x ẍ + C_x ẋ + G_x = F_x with ẍ = Jq̈ + J̇q̇, q̈ from joint-space dynamics and F_x = J^{-T}τ."""
    model = MODELS[name]
    for q, qd in well_conditioned_states(model, rng):
        tau = rng.normal(size=model.n_joints) * 5
        qdd = model.forward_dynamics(q, qd, tau)
        J, Jd = model.jacobian(q), model.jacobian_dot(q, qd)
        xd, xdd = J @ qd, J @ qdd + Jd @ qd
        ts = task_space_dynamics(model, q, qd)
        np.testing.assert_allclose(ts.Dx @ xdd + ts.Cx @ xd + ts.Gx, task_force(model, q, tau), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", MODELS)
def test_properties_1_and_2_in_task_space(name, rng):
    """D_x SPD (Property 1); Ḋ_x − 2C_x skew-symmetric (Property 2), Ḋ_x by central differences."""
    model = MODELS[name]
    for q, qd in well_conditioned_states(model, rng):
        ts = task_space_dynamics(model, q, qd)
        assert np.linalg.eigvalsh(ts.Dx).min() > 0
        Dxd = (task_space_dynamics(model, q + H * qd, qd).Dx - task_space_dynamics(model, q - H * qd, qd).Dx) / (2 * H)
        N = Dxd - 2 * ts.Cx
        scale = max(1.0, np.abs(Dxd).max())
        np.testing.assert_allclose(N, -N.T, atol=1e-6 * scale)


def test_singularity_is_reported():
    model = Ge1997TwoLink()
    q = np.array([0.3, 0.0])  # stretched arm: J singular
    with pytest.raises(SingularityError, match="singular"):
        task_space_dynamics(model, q, np.zeros(2))
    ts = task_space_dynamics(model, q, np.zeros(2), on_singular="nan")
    assert ts.singular and np.all(np.isnan(ts.Dx))
    with pytest.raises(SingularityError):
        task_force(model, q, np.ones(2))


def test_task_wider_than_the_arm_refused():
    arm = PlanarArm((0.5, 0.4), (1.0, 1.0), task="pose")  # 3-D task on 2 joints
    with pytest.raises(SingularityError, match="at least as many joints as task rows"):
        task_space_dynamics(arm, np.zeros(2), np.zeros(2))
