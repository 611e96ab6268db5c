"""The physically consistent fit (rnecli.identify.consistent_parameters, the barrier method (R.10)):
strictly consistent, optimal when the optimum is on the boundary of the consistent set (no feasible
point nearby does better: the problem is convex, so that is the global optimum), and equal to the
unconstrained fit when that is consistent already."""

from __future__ import annotations

import numpy as np

from oracle import random_model
from rnecli.dynamics import regressor
from rnecli.identify import (IdentifyOptions, _from_pseudo_inertia, _is_consistent, _pseudo_inertia,
                             consistent_parameters, parameter_layout)


def problem(seed: int, samples: int = 400):
    """A random tree, its normal equations on random states, and the layout of every body + friction."""
    rng = np.random.default_rng(seed)
    model = random_model(rng, n_moving=4, n_fixed=1)
    layout = parameter_layout(model, IdentifyOptions(), None)
    q, qd, qdd = (rng.normal(size=(samples, model.dof)) for _ in range(3))
    Y = regressor(model, q, qd, qdd).reshape(-1, layout.theta_prior.size)[:, layout.free]
    return rng, model, layout, Y.T @ Y


def objective(G, b, prior, D2, theta):
    return theta @ G @ theta - 2 * b @ theta + D2 @ (theta - prior) ** 2


def test_boundary_optimum_is_optimal_and_strictly_consistent():
    rng, model, layout, G = problem(1)
    prior = layout.theta_prior[layout.free]
    # data that "want" an impossible body: body 0 with negative mass, body 1 violating the triangle
    # inequality, and a negative friction coefficient
    wanted = prior.copy()
    wanted[0] = -0.5
    wanted[10 + 4] = 10.0 * abs(wanted[10 + 6]) + 1.0  # I_xx far above I_yy + I_zz
    wanted[-1] = -0.3
    b = G @ wanted
    weight = 1e-6
    theta = consistent_parameters(G, b, prior, layout, weight)
    bodies = np.arange(10 * len(layout.bodies)).reshape(-1, 10)
    assert all(_is_consistent(theta[body]) for body in bodies)
    assert np.all(theta[10 * len(layout.bodies):] >= 0)
    diag = np.diag(G)
    D2 = (diag + 1e-3 * diag.mean()) * weight
    best = objective(G, b, prior, D2, theta)
    # the constraint is active: the unconstrained optimum is far better (it is infeasible)
    unconstrained = np.linalg.solve(G + np.diag(D2), b + D2 * prior)
    assert objective(G, b, prior, D2, unconstrained) < best - 1.0
    # no consistent point near the answer is better: perturb each body's pseudo-inertia inside the cone
    J = _pseudo_inertia(theta[bodies])
    scale = np.abs(theta) + 1e-3
    worse = 0
    for _ in range(300):
        trial = theta + rng.normal(size=theta.size) * scale * 10 ** rng.uniform(-6, -2)
        Jt = _pseudo_inertia(trial[bodies])
        if np.any(np.linalg.eigvalsh(Jt)[:, 0] <= 0) or np.any(trial[10 * len(layout.bodies):] < 0):
            continue  # not consistent: not a competitor
        worse += 1
        assert objective(G, b, prior, D2, trial) >= best - 1e-6 * (1 + abs(best))
    assert worse > 50
    # and moving each body towards the interior along J (a feasible direction) costs, too
    for k in range(len(bodies)):
        inner = theta.copy()
        inner[bodies[k]] = _from_pseudo_inertia(J[k] + 1e-4 * np.trace(J[k]) * np.eye(4))
        assert objective(G, b, prior, D2, inner) >= best - 1e-6 * (1 + abs(best))


def test_consistent_unconstrained_fit_is_returned_as_it_is():
    rng, model, layout, G = problem(2)
    prior = layout.theta_prior[layout.free].copy()
    prior[10 * len(layout.bodies):] = 0.5  # friction well inside
    b = G @ prior
    theta = consistent_parameters(G, b, prior, layout, 1e-6)
    np.testing.assert_allclose(theta, prior, rtol=1e-7, atol=1e-9)
