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


# ----- the noise of derived accelerations ---------------------------------------------------------

from pathlib import Path  # noqa: E402

from click.testing import CliRunner  # noqa: E402

from rnecli.analysis.noise import DerivativeNoise, noise_gain  # noqa: E402
from rnecli.cli import main  # noqa: E402
from rnecli.loaders import load_robot  # noqa: E402
from rnecli.pipeline import TorqueOptions, compute_torques, torque_chunks  # noqa: E402
from rnecli.trajectory import Trajectory, savgol_derivatives  # noqa: E402

DATA = Path(__file__).parent.parent / "sample_data"
ARM = [f"arm7_joint{k}" for k in range(1, 8)]


def arm_motion(noise=0.0, n=3001, dt=1e-3, seed=0):
    t = np.arange(n) * dt
    q = np.column_stack([0.3 * np.sin(1.3 * t + k) + 0.2 * k for k in range(7)])
    return t, q + noise * np.random.default_rng(seed).standard_normal(q.shape)


def write_csv(path, t, q):
    lines = ["time," + ",".join(f"position/{n}" for n in ARM)]
    lines += [",".join(repr(float(x)) for x in (t[i], *q[i])) for i in range(t.size)]
    path.write_text("\n".join(lines) + "\n")


def run_cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_noisy_positions_warn_with_the_torque_uncertainty_and_a_window(tmp_path):
    """1e-4 rad of noise at 1 kHz: one warning naming the noise, the torque uncertainty and a
    Savitzky–Golay window; the clean motion gives none."""
    for name, noise in (("clean", 0.0), ("noisy", 1e-4)):
        write_csv(tmp_path / f"{name}.csv", *arm_motion(noise))
    clean = run_cli("torques", DATA / "arm7.urdf", tmp_path / "clean.csv", "-o", tmp_path / "c.csv")
    noisy = run_cli("torques", DATA / "arm7.urdf", tmp_path / "noisy.csv", "-o", tmp_path / "n.csv")
    assert clean.exit_code == 0 and noisy.exit_code == 0
    assert "noisy positions" not in clean.output
    lines = [line for line in noisy.output.splitlines() if "noisy positions" in line]
    assert len(lines) == 1 and lines[0].startswith("rnecli: warning: ")
    assert "torque uncertainty of ±" in lines[0] and "--derive savgol --window" in lines[0]
    quiet = run_cli("torques", DATA / "arm7.urdf", tmp_path / "noisy.csv", "-o", tmp_path / "q.csv", "-q")
    assert quiet.output == ""


def test_the_noise_estimates_match_the_truth():
    """σ_q within 10 % of the noise put in; σ_τ within 15 % of the actual spread of noisy − clean
    torques per joint (M at configurations spread over the run, RMS)."""
    model = load_robot(DATA / "arm7.urdf")
    t, clean = arm_motion()
    _, noisy = arm_motion(1e-4)
    options = TorqueOptions()
    a = compute_torques(model, Trajectory(t, tuple(ARM), clean), options)
    b = compute_torques(model, Trajectory(t, tuple(ARM), noisy), options)
    observer = DerivativeNoise(model, options)
    pieces = [Trajectory(t[s:s + 1000], tuple(ARM), noisy[s:s + 1000]) for s in range(0, t.size, 1000)]
    for chunk in torque_chunks(model, pieces, options):  # in chunks, as a run streams
        observer.on_chunk(chunk)
    sigma_q = observer.position_noise()
    np.testing.assert_allclose(sigma_q, 1e-4, rtol=0.1)
    sigma_tau = observer.torque_noise(noise_gain("central") * sigma_q / 1e-3**2)
    actual = np.std(b.result.tau - a.result.tau, axis=0)
    np.testing.assert_allclose(sigma_tau, actual, rtol=0.15)


def test_noise_gains_are_the_methods_own():
    """central: √6; savgol: measured on white noise matches the weights' norm (interior samples)."""
    assert noise_gain("central") == pytest.approx(np.sqrt(6.0))
    rng = np.random.default_rng(3)
    noise = rng.standard_normal((20000, 1))
    _, second = savgol_derivatives(np.arange(20000.0), noise, 21, 3)
    assert np.std(second[100:-100]) == pytest.approx(noise_gain("savgol", 21, 3), rel=0.03)
    _, second = central_differences(np.arange(20000.0), noise)
    assert np.std(second[100:-100]) == pytest.approx(noise_gain("central"), rel=0.03)
    assert 2.0 < noise_gain("spline") < 20.0


# ----- smooth Coulomb friction ---------------------------------------------------------------------


def friction_params(tmp_path):
    params = tmp_path / "friction.toml"
    params.write_text("".join(f"[joint.{n}]\nfriction = {0.5 + 0.1 * k}\ndamping = 0.2\n" for k, n in enumerate(ARM)))
    return params


def test_smooth_coulomb_is_friction_tanh_of_velocity_over_v(tmp_path):
    """τ(V) − τ(no friction) = b q̇ + c·tanh(q̇/V) exactly (3.62); V = 0 is c·sign(q̇)."""
    from rnecli.dynamics import inverse_dynamics

    model = load_robot(DATA / "arm7.urdf", friction_params(tmp_path))
    rng = np.random.default_rng(4)
    q, qd, qdd = (rng.uniform(-1, 1, (50, 7)) for _ in range(3))
    qd[:10] *= 1e-3  # near zero velocity
    rigid = inverse_dynamics(model, q, qd, qdd, friction=False).tau
    b, c = model.damping[model.independent], model.friction[model.independent]
    for V, shape in ((0.02, np.tanh(qd / 0.02)), (0.0, np.sign(qd))):
        tau = inverse_dynamics(model, q, qd, qdd, coulomb_velocity=V).tau
        np.testing.assert_allclose(tau - rigid, b * qd + c * shape, rtol=0, atol=1e-12)


def test_coulomb_velocity_on_the_command_line(tmp_path):
    """--coulomb-velocity changes only the friction near zero velocity, is recorded in the
    metadata, and removes the 2·friction jumps that noise makes at rest."""
    import json

    params = friction_params(tmp_path)
    t, q = arm_motion(n=2001)
    q[:, 0] = 0.1 + 1e-6 * np.random.default_rng(5).standard_normal(t.size)  # joint 1 at rest, noisy
    write_csv(tmp_path / "rest.csv", t, q)
    sharp, smooth = tmp_path / "sharp.csv", tmp_path / "smooth.csv"
    common = ["torques", DATA / "arm7.urdf", tmp_path / "rest.csv", "--params", params, "-q", "--components"]
    assert run_cli(*common, "-o", sharp).exit_code == 0
    assert run_cli(*common, "-o", smooth, "--coulomb-velocity", "0.05").exit_code == 0
    a = np.genfromtxt(sharp, delimiter=",", names=True)["frictionarm7_joint1"]
    b = np.genfromtxt(smooth, delimiter=",", names=True)["frictionarm7_joint1"]
    assert np.ptp(a) > 0.95 and np.ptp(b) < 0.1 * np.ptp(a)  # sign flips: ±0.5 N·m jumps; tanh: a small ripple
    meta = json.loads((tmp_path / "smooth.csv.meta.json").read_text())
    assert meta["coulomb_velocity"] == 0.05
    assert "coulomb_velocity" not in json.loads((tmp_path / "sharp.csv.meta.json").read_text())
