"""The shared stages of a big run, made faster, give the same bits as their plain definitions:
the report's integrals (one row-order trapezoid sum per chunk, the outside-the-limits indicator
among them, a uniform step as one scalar), friction's per-column products in wide rows, and central
differences with their denominators repeated across the columns. Each runs in numpy and, where a C
compiler is there, compiled (rnecli/analysis/compiled.py, rnecli/compiled_differences.py,
rnecli/dynamics/compiled_friction.py): both against the same plain definitions."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from rnecli import trajectory as trajectory_module
from rnecli.analysis import accumulate
from rnecli.dynamics import inverse, inverse_dynamics

from rnecli.analysis.accumulate import SUB_BLOCK, ReportAccumulator
from rnecli.columns import TRANSPOSE_BLOCK, WIDE_ROW_SAMPLES, from_columns, scale_columns, to_columns
from rnecli.dynamics import InverseDynamicsResult
from rnecli.dynamics.inverse import coulomb_shape, friction_torque
from rnecli.loaders import load_robot
from rnecli.pipeline import TorqueChunk
from rnecli.session import DegreesHint
from rnecli.streaming import Trapezoid
from rnecli.trajectory import Trajectory, central_differences

ARM = Path(__file__).resolve().parents[1] / "sample_data" / "arm7.urdf"
LIBRARIES = (accumulate.LIBRARY, trajectory_module.DIFFERENCES, inverse.FRICTION)


@pytest.fixture(params=["numpy", "compiled"])
def path(request, monkeypatch):
    """The stages in numpy, or compiled (built in the session's cache, and checked, on first use)."""
    if request.param == "compiled" and shutil.which("cc") is None:
        pytest.skip("no C compiler (cc) on this machine")
    monkeypatch.setenv("RNECLI_KERNEL", request.param)
    for library in LIBRARIES:
        library.forget()
    yield request.param
    for library in LIBRARIES:
        assert request.param == "numpy" or library.library is None or library.library.loaded is not None, \
            library.status()
        library.forget()


def _python_trapezoid(t, f, chunks):
    """∫ f dt as the report defines it, one Python float at a time: per chunk a sum in row order
    (from +0) over its intervals (the one from the previous chunk's last sample first), then added
    to the total."""
    total = [0.0] * f.shape[1]
    for a, b in chunks:
        for j in range(f.shape[1]):
            s = 0.0
            for i in range(max(a, 1), b):
                s += (float(f[i - 1, j]) + float(f[i, j])) * (0.5 * (float(t[i]) - float(t[i - 1])))
            total[j] += s
    return np.array(total)


@pytest.mark.parametrize("uniform", [True, False])
def test_report_integrals_are_the_row_order_sums(uniform, path):
    model = load_robot(ARM)
    n = model.dof
    rng = np.random.default_rng(5)
    T = 3 * SUB_BLOCK + 900
    # 0.25 s steps are exact (the scalar path); jittered steps take the per-row weights.
    t = np.arange(T) * 0.25 if uniform else np.cumsum(rng.uniform(0.2, 0.3, T))
    lower = np.asarray(model.lower[model.independent], float)
    upper = np.asarray(model.upper[model.independent], float)
    centre = np.where(np.isfinite(lower + upper), 0.5 * (lower + upper), 0.0)
    q = np.tile(centre, (T, 1))
    # Outside the limits in some sub-blocks and not in others, across sub-block and chunk edges.
    for a, b in ((10, 40), (SUB_BLOCK - 3, SUB_BLOCK + 5), (2 * SUB_BLOCK + 100, 2 * SUB_BLOCK + 101), (T - 2, T)):
        q[a:b, 3] = upper[3] + 0.1
        q[a:b, 5] = lower[5] - 0.2
    qd = rng.normal(size=(T, n))
    tau = rng.normal(size=(T, n)) * 5.0
    tau[100:200] = -0.0
    chunks = [(0, 5000), (5000, 5001), (5001, 9000), (9000, T)]
    accumulator = ReportAccumulator(model)
    for a, b in chunks:
        trajectory = Trajectory(time=t[a:b], joint_names=model.independent_names, position=q[a:b],
                                velocity=qd[a:b], acceleration=qd[a:b])
        accumulator.on_chunk(TorqueChunk(trajectory, InverseDynamicsResult(tau[a:b], None, None, None, None)))
    report = accumulator.finish()
    power = tau * qd
    outside = ((q < lower) | (q > upper)).astype(float)
    net, positive = _python_trapezoid(t, power, chunks), _python_trapezoid(t, np.maximum(power, 0.0), chunks)
    squares = _python_trapezoid(t, tau * tau, chunks)
    time_outside = _python_trapezoid(t, outside, chunks)
    assert time_outside[3] > 0 and time_outside[5] > 0 and time_outside[0] == 0.0
    for j, joint in enumerate(report.joints):
        assert joint.net_work_J == net[j]
        assert joint.positive_work_J == positive[j]
        assert joint.rms_effort == float(np.sqrt(squares[j] / (t[-1] - t[0])))
        assert joint.time_outside_position_limits_s == time_outside[j]


def test_uniform_step_trapezoid_is_the_whole_expression():
    rng = np.random.default_rng(2)
    t = np.arange(9000) * 0.125
    f = rng.normal(size=(t.size, 5))
    trapezoid = Trapezoid(5)
    trapezoid.update(t, f)
    whole = (0.5 * np.diff(t)[:, None] * (f[:-1] + f[1:])).sum(axis=0)
    assert trapezoid.total.tobytes() == (np.zeros(5) + whole).tobytes()


@pytest.mark.parametrize("rows", [0, 1, WIDE_ROW_SAMPLES - 1, WIDE_ROW_SAMPLES, 3 * WIDE_ROW_SAMPLES + 17])
def test_scale_columns_is_broadcasting(rows):
    rng = np.random.default_rng(rows)
    values = rng.normal(size=(rows, 7))
    values[::3] = -0.0
    coefficients = np.array([0.1, -2.0, 0.0, 3.5, 1e-300, np.inf, -0.0])
    with np.errstate(invalid="ignore"):
        expected = values * coefficients
        assert scale_columns(values, coefficients).tobytes() == expected.tobytes()
        strided = np.asfortranarray(values)  # not C-contiguous: the plain product
        assert scale_columns(strided, coefficients).tobytes() == expected.tobytes()
        out = values.copy()
        assert scale_columns(out, coefficients, out=out).tobytes() == expected.tobytes()


@pytest.mark.parametrize("rows", [0, 1, TRANSPOSE_BLOCK, TRANSPOSE_BLOCK + 1, 3 * TRANSPOSE_BLOCK + 17])
@pytest.mark.parametrize("width", [0, 1, 7, 42])
def test_blocked_transposes_are_copies(rows, width):
    rng = np.random.default_rng(rows + width)
    values = rng.normal(size=(rows, width))
    values[::5] = np.nan  # copies keep every bit pattern
    values[1::7] = -0.0
    columns = to_columns(values)
    assert columns.flags.c_contiguous and columns.tobytes() == values.T.copy().tobytes()
    assert to_columns(values[::2]).tobytes() == values[::2].T.copy().tobytes()  # strided rows too
    out = np.empty((rows, width))
    assert from_columns(list(columns), out) is out and out.tobytes() == values.tobytes()


def test_friction_is_its_definition():
    model = load_robot(ARM)
    rng = np.random.default_rng(9)
    qd = rng.normal(size=(2 * WIDE_ROW_SAMPLES + 5, model.n_joints))
    qd[::4] = 0.0
    qd[1::4] = -0.0
    for velocity in (0.0, 0.01):
        expected = model.damping * qd + model.friction * coulomb_shape(qd, velocity)
        assert friction_torque(model, qd, velocity).tobytes() == expected.tobytes()


def test_central_differences_interior_is_the_three_point_formula(path):
    t = np.arange(10_000) * 0.001 + 3.0  # steps equal to rounding: no uneven-step correction
    rng = np.random.default_rng(4)
    f = np.cumsum(rng.normal(size=(t.size, 7)), axis=0)
    first, second = central_differences(t, f)
    h1 = (t[1:-1] - t[:-2])[:, None]
    h2 = (t[2:] - t[1:-1])[:, None]
    denom = h1 * h2 * (h1 + h2)
    d10, d21 = f[1:-1] - f[:-2], f[2:] - f[1:-1]
    assert first[1:-1].tobytes() == ((h2 * h2 * d10 + h1 * h1 * d21) / denom).tobytes()
    assert second[1:-1].tobytes() == ((2.0 * (h1 * d21 - h2 * d10)) / denom).tobytes()
    if path == "compiled":
        assert trajectory_module.DIFFERENCES.library is not None
        assert trajectory_module.DIFFERENCES.library.loaded is not None


def test_friction_in_the_dynamics_is_its_definition(path):
    """τ with friction is τ without it plus b·q̇ + c·sign(q̇), bit for bit (±0 and at-rest joints included)."""
    model = load_robot(ARM)
    rng = np.random.default_rng(11)
    T = 9000
    q, qd, qdd = (rng.normal(size=(T, model.dof)) for _ in range(3))
    qd[::5] = 0.0
    qd[1::5] = -0.0
    rigid = inverse_dynamics(model, q, qd, qdd, friction=False).tau
    tau = inverse_dynamics(model, q, qd, qdd).tau
    assert tau.tobytes() == (rigid + (model.damping * qd + model.friction * coulomb_shape(qd))).tobytes()
    if path == "compiled":
        assert inverse.FRICTION.library is not None and inverse.FRICTION.library.loaded is not None


def test_degrees_hint_peak_is_the_largest_absolute_position():
    model = load_robot(ARM)
    rng = np.random.default_rng(1)
    q = rng.normal(size=(500, model.dof)) * 4.0
    hint = DegreesHint(model)
    trajectory = Trajectory(time=np.arange(500.0), joint_names=model.independent_names, position=q,
                            velocity=np.zeros_like(q))
    chunk = TorqueChunk(trajectory, InverseDynamicsResult(np.zeros_like(q), None, None, None, None))
    hint.on_chunk(chunk)
    expected = np.maximum(0.0, np.abs(q).max(axis=0))
    assert hint.peak.tobytes() == expected.tobytes()
    # Reading the report's position peaks instead of a pass of its own: the same figures.
    from rnecli.analysis.accumulate import ReportAccumulator

    report = ReportAccumulator(model)
    shared = DegreesHint(model, report)
    assert shared.peak.tobytes() == np.zeros(model.dof).tobytes()  # before any sample
    for a, b in ((0, 123), (123, 500)):
        part = TorqueChunk(Trajectory(time=np.arange(a, b, dtype=float), joint_names=model.independent_names,
                                      position=q[a:b], velocity=np.zeros_like(q[a:b])),
                           InverseDynamicsResult(np.zeros_like(q[a:b]), None, None, None, None))
        report.on_chunk(part)
        shared.on_chunk(part)
    assert np.array_equal(shared.peak, expected)


@pytest.mark.parametrize("columns", [1, 2, 7, 28])
def test_column_sums_are_numpys_row_order_sums(columns):
    from rnecli.columns import column_sums

    rng = np.random.default_rng(columns)
    for rows in (1, 2, 3, 100, 4097):
        values = rng.normal(size=(rows, columns)) * np.exp(rng.uniform(-30.0, 30.0, (rows, columns)))
        values[::5] = -0.0
        assert column_sums(values).tobytes() == values.sum(axis=0).tobytes()
        if columns >= 2:  # row order itself, one Python float at a time
            python = [sum((float(v) for v in values[:, j]), 0.0) for j in range(columns)]
            assert column_sums(values).tobytes() == np.array(python).tobytes()


def test_residual_figures_are_their_definitions():
    model = load_robot(ARM)
    n = model.dof
    rng = np.random.default_rng(8)
    T = 2 * SUB_BLOCK + 77
    t = np.arange(T) * 0.001
    q = np.zeros((T, n))
    tau = rng.normal(size=(T, n))
    measured = tau + rng.normal(size=(T, n)) * np.exp(rng.uniform(-8.0, 8.0, n))
    accumulator = ReportAccumulator(model)
    chunks = [(0, 3000), (3000, T)]
    for a, b in chunks:
        trajectory = Trajectory(time=t[a:b], joint_names=model.independent_names, position=q[a:b],
                                velocity=q[a:b], acceleration=q[a:b], effort=measured[a:b])
        accumulator.on_chunk(TorqueChunk(trajectory, InverseDynamicsResult(tau[a:b], None, None, None, None)))
    report = accumulator.finish()
    residual = measured - tau
    squares = sum((residual[a:b] * residual[a:b]).sum(axis=0) for a, b in chunks)
    sums = sum(residual[a:b].sum(axis=0) for a, b in chunks)
    for j, entry in enumerate(report.residuals):
        assert entry.rms == float(np.sqrt((0.0 + squares[j]) / T))
        assert entry.mean == float((0.0 + sums[j]) / T)


def test_moments_are_numpys_means_and_sums():
    from rnecli.streaming import Moments

    rng = np.random.default_rng(12)
    x, y = rng.normal(size=(5000, 7)) * 1e3, rng.normal(size=(5000, 7))
    moments = Moments(7)
    moments.update(x[:3000], y[:3000])
    moments.update(x[3000:], y[3000:])
    # The same Chan et al. update with numpy's own reductions, as it was written before.
    n, mx, my, sxx, syy, sxy = 0, np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7)
    for a, b in ((0, 3000), (3000, 5000)):
        xb, yb = x[a:b], y[a:b]
        nb = b - a
        mxb, myb = xb.mean(axis=0), yb.mean(axis=0)
        dx, dy = xb - mxb, yb - myb
        total = n + nb
        ddx, ddy, w = mxb - mx, myb - my, n * nb / total
        sxx = sxx + ((dx * dx).sum(0) + ddx * ddx * w)
        syy = syy + ((dy * dy).sum(0) + ddy * ddy * w)
        sxy = sxy + ((dx * dy).sum(0) + ddx * ddy * w)
        mx, my, n = mx + ddx * nb / total, my + ddy * nb / total, total
    for mine, reference in ((moments.mx, mx), (moments.my, my), (moments.sxx, sxx), (moments.syy, syy),
                            (moments.sxy, sxy)):
        assert mine.tobytes() == reference.tobytes()
