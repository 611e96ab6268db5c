"""The joint-torque regressor (rnecli.dynamics.regressor) against Pinocchio's
computeJointTorqueRegressor, and Y θ against rnecli's own inverse dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from oracle import pinocchio_model, random_description, random_model, record
from rnecli.dynamics import inverse_dynamics, model_parameters, parameter_names, regressor
from rnecli.dynamics.regressor import (body_parameters, inertial_from_parameters, known_torque,
                                       regressor_full)
from rnecli.model import build_model

@pytest.mark.parametrize("seed", range(6))
def test_regressor_equals_pinocchio_on_random_trees(seed):
    pin = pytest.importorskip("pinocchio")
    rng = np.random.default_rng(100 + seed)
    model = random_model(rng, n_moving=7, n_fixed=3, prismatic_fraction=0.3)
    pm, v_index = pinocchio_model(model)
    data = pm.createData()
    n, T = model.n_joints, 6
    q, qd, qdd = (rng.normal(size=(T, n)) for _ in range(3))
    gravity = rng.normal(size=3) * 5
    pm.gravity.linear = gravity
    Y = regressor_full(model, q, qd, qdd, gravity=gravity, friction=False)
    # Pinocchio's joints were added in model.forward_order: joint i's velocity index and its body's
    # block of ten columns are both at v_index[i].
    columns = (10 * v_index[:, None] + np.arange(10)).ravel()
    for t in range(T):
        qq, vv, aa = np.empty(n), np.empty(n), np.empty(n)
        qq[v_index], vv[v_index], aa[v_index] = q[t], qd[t], qdd[t]
        reference = pin.computeJointTorqueRegressor(pm, data, qq, vv, aa)[v_index][:, columns]
        scale = np.abs(reference).max()
        assert np.abs(Y[t] - reference).max() <= 1e-10 * scale
        record("regressor vs pinocchio", Y[t] / scale, reference / scale)

@pytest.mark.parametrize("mimic", [False, True])
def test_y_theta_equals_inverse_dynamics(mimic):
    rng = np.random.default_rng(7)
    description = random_description(rng, n_moving=6, n_fixed=2, mimic=mimic)
    for joint in description.joints:  # armature is a known term, outside Y
        joint.armature = float(rng.uniform(0, 0.1)) if joint.kind != "fixed" else 0.0
    model = build_model(description)
    T = 50
    q, qd, qdd = (rng.normal(size=(T, model.dof)) for _ in range(3))
    qd[::7] = 0.0  # sign(0) = 0: a joint at rest carries no Coulomb friction, in both
    gravity = (0.3, -1.0, -9.7)
    Y = regressor(model, q, qd, qdd, gravity=gravity)
    assert Y.shape == (T, model.dof, 12 * model.n_joints)
    assert len(parameter_names(model)) == Y.shape[2]
    tau = inverse_dynamics(model, q, qd, qdd, gravity=gravity).tau
    ours = Y @ model_parameters(model) + known_torque(model, qdd)
    np.testing.assert_allclose(ours, tau, rtol=0, atol=1e-12 * np.abs(tau).max())

def test_parameters_round_trip():
    rng = np.random.default_rng(3)
    model = random_model(rng)
    theta = body_parameters(model.mass, model.com, model.inertia)
    m, c, inertia = inertial_from_parameters(theta)
    np.testing.assert_allclose(m, model.mass, rtol=1e-15)
    np.testing.assert_allclose(c, model.com, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(inertia, model.inertia, rtol=1e-12, atol=1e-14)

def test_regressor_is_linear_in_the_parameters():
    """Y does not depend on θ: two models differing only in inertia give the same Y, and Y θ follows θ."""
    rng = np.random.default_rng(11)
    model = random_model(rng, n_moving=5, n_fixed=1)
    other = model.replace(mass=model.mass * 1.7, com=model.com + 0.05, damping=model.damping + 1.0)
    q, qd, qdd = (rng.normal(size=(8, model.dof)) for _ in range(3))
    np.testing.assert_array_equal(regressor(model, q, qd, qdd), regressor(other, q, qd, qdd))
    tau = inverse_dynamics(other, q, qd, qdd).tau
    Y = regressor(model, q, qd, qdd)
    np.testing.assert_allclose(Y @ model_parameters(other), tau, rtol=0, atol=1e-12 * np.abs(tau).max())
