"""Issue 16 item 10: derivatives that do not mislead.

* ``central`` q̈ stays second order on jittered (non-uniform) timestamps, and is bit for bit the
  plain 3-point formula on uniform ones;
* the noise of a derived q̈ is estimated and warned about, with the torque uncertainty it causes;
* a smooth Coulomb model tanh(q̇/V) (``--coulomb-velocity``).
"""

from __future__ import annotations

import numpy as np
import pytest

from rnecli.trajectory import central_differences


def signal(t):
    """A smooth motion with its exact first and second derivatives, (T, 2)."""
    f = np.column_stack([np.sin(3 * t) + 0.2 * t**3, np.cos(2 * t + 0.3)])
    d1 = np.column_stack([3 * np.cos(3 * t) + 0.6 * t**2, -2 * np.sin(2 * t + 0.3)])
    d2 = np.column_stack([-9 * np.sin(3 * t) + 1.2 * t, -4 * np.cos(2 * t + 0.3)])
    return f, d1, d2


def jittered_grid(n, dt, jitter, seed=0):
    """n samples, steps dt·(1 ± jitter) uniformly at random."""
    rng = np.random.default_rng(seed)
    return np.concatenate([[0.0], np.cumsum(dt * (1 + rng.uniform(-jitter, jitter, n - 1)))])


def plain_three_point(t, f):
    """The classic 3-point non-uniform f'' (first order where h1 ≠ h2), interior samples only."""
    h1, h2 = (t[1:-1] - t[:-2])[:, None], (t[2:] - t[1:-1])[:, None]
    return 2.0 * (h2 * (f[:-2] - f[1:-1]) + h1 * (f[2:] - f[1:-1])) / (h1 * h2 * (h1 + h2))


def test_central_second_derivative_at_1khz_with_20_percent_jitter_is_close_to_uniform():
    """The issue's case: ±20 % jitter at 1 kHz gave 84× the error of uniform steps. Now the error
    is of the same size as on uniform steps (ratio < 3), and far below the plain 3-point one."""
    n, dt = 2001, 1e-3
    uniform = np.arange(n) * dt
    jittered = jittered_grid(n, dt, 0.2)
    errors = {}
    for name, t in (("uniform", uniform), ("jittered", jittered)):
        f, _, d2 = signal(t)
        _, a = central_differences(t, f)
        errors[name] = np.abs(a - d2)[1:-1].max()
    f, _, d2 = signal(jittered)
    plain = np.abs(plain_three_point(jittered, f) - d2[1:-1]).max()
    ratio = errors["jittered"] / errors["uniform"]
    assert ratio < 3.0, (ratio, errors)
    assert plain / errors["jittered"] > 20, (plain, errors)


def test_central_is_second_order_under_jitter():
    """The measured convergence order on ±20 % jittered grids (least-squares slope of log error
    against log dt over six halvings): 2 for q̈ (RMS and max, ends included) and q̇; the plain
    3-point q̈ measures 1 on the same grids."""
    errors, plain, steps = [], [], []
    for n in (201, 401, 801, 1601, 3201, 6401):
        t = jittered_grid(n, 2.0 / (n - 1), 0.2, seed=n)
        f, d1, d2 = signal(t)
        v, a = central_differences(t, f)
        errors.append((np.sqrt(np.mean((a - d2) ** 2)), np.abs(a - d2).max(), np.abs(v - d1).max()))
        plain.append(np.abs(plain_three_point(t, f) - d2[1:-1]).max())
        steps.append(2.0 / (n - 1))
    orders = np.polyfit(np.log(steps), np.log(np.array(errors)), 1)[0]
    assert np.all((orders > 1.85) & (orders < 2.25)), orders
    plain_order = np.polyfit(np.log(steps), np.log(plain), 1)[0]
    assert 0.8 < plain_order < 1.2, plain_order


def test_central_on_uniform_steps_is_the_plain_three_point_formula_bit_for_bit():
    t = np.arange(1000) * 1e-3 + 12.0  # k·dt: steps equal only to rounding
    f, _, _ = signal(t)
    _, a = central_differences(t, f)
    np.testing.assert_array_equal(a[1:-1], plain_three_point(t, f))


@pytest.mark.parametrize("T", [4, 5, 6])
def test_central_is_exact_for_cubics_on_a_random_grid(T):
    """With the correction, the interior f'' is exact for a cubic on any grid (the plain 3-point one
    is not): small inputs included."""
    rng = np.random.default_rng(T)
    t = np.cumsum(rng.uniform(0.01, 0.05, T))
    f = (1.0 - t + 0.5 * t**2 + 2.0 * t**3)[:, None]
    _, a = central_differences(t, f)
    np.testing.assert_allclose(a[:, 0], 1.0 + 12.0 * t, rtol=0, atol=1e-7)
