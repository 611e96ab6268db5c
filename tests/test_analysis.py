"""Analysis (issue 6): report figures, limit gating, torque decomposition, residuals, friction fit,
JSON report schema, progress output."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli.analysis import (COMPONENTS, SCHEMA_FILE, FrictionFit, ReportAccumulator, torque_component)
from rnecli.cli import main
from rnecli.dynamics import ExternalWrench, energies, inverse_dynamics
from rnecli.errors import EXIT_LIMIT_EXCEEDED
from rnecli.loaders import load_robot
from rnecli.pipeline import TorqueChunk, TorqueOptions
from rnecli.trajectory import Trajectory

from oracle import pinocchio_model, random_model

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "sample_data"
ARM7 = DATA / "arm7.urdf"
PLANAR = DATA / "planar_2link.urdf"
TORSO = DATA / "torso_two_arms.urdf"


def motion(model, T, seed=0, duration=2.0):
    """A smooth analytic motion of the independent joints: q, q̇, q̈ exact, (T, dof)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, T)
    n = model.dof
    amp, freq, phase = rng.uniform(0.2, 0.8, n), rng.uniform(0.3, 1.5, n), rng.uniform(0, 2 * np.pi, n)
    w = 2 * np.pi * freq
    arg = w * t[:, None] + phase
    return t, amp * np.sin(arg), amp * w * np.cos(arg), -amp * w * w * np.sin(arg)


def chunk_of(model, t, q, qd, qdd, options=TorqueOptions(), effort=None):
    traj = Trajectory(time=t, joint_names=model.independent_names, position=q, velocity=qd, acceleration=qdd,
                      effort=effort)
    result = inverse_dynamics(model, q, qd, qdd, gravity=options.gravity,
                              external_wrenches=options.external_wrenches, friction=options.friction)
    return TorqueChunk(traj, result)


def split(chunk, sizes):
    """The chunk cut into consecutive pieces of the given sizes (the rest in the last)."""
    out, start = [], 0
    T = chunk.trajectory.n_samples
    for size in [*sizes, T]:
        stop = min(T, start + size)
        if stop > start:
            r = chunk.result
            out.append(TorqueChunk(chunk.trajectory.slice(start, stop),
                                   type(r)(r.tau[start:stop])))
        start = stop
    return out


def write_csv(path, t, names, **series):
    columns = [("time", t)]
    for quantity, values in series.items():
        columns += [(f"{quantity}/{n}", values[:, j]) for j, n in enumerate(names)]
    with open(path, "w") as handle:
        handle.write(",".join(c for c, _ in columns) + "\n")
        for k in range(len(t)):
            handle.write(",".join(repr(float(v[k])) for _, v in columns) + "\n")


def run_cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


# ----- decomposition -----------------------------------------------------------------------------


@pytest.mark.parametrize("seed,mimic", [(1, False), (2, True), (3, True)])
def test_components_sum_to_total(seed, mimic):
    rng = np.random.default_rng(seed)
    model = random_model(rng, n_moving=7, n_fixed=2, mimic=mimic)
    model = model.replace(armature=rng.uniform(0, 0.3, model.n_joints))
    t, q, qd, qdd = motion(model, 200, seed)
    link = model.link_names[-1]
    options = TorqueOptions(gravity=(0.3, -1.0, -9.81), friction=True,
                            external_wrenches=(ExternalWrench(link, np.array([3.0, -2.0, 5.0]),
                                                              np.array([0.4, 0.1, -0.7])),))
    chunk = chunk_of(model, t, q, qd, qdd, options)
    parts = [torque_component(model, chunk, options, name) for name in COMPONENTS]
    total = np.sum(parts, axis=0)
    scale = np.sum(np.abs(parts), axis=0)  # the magnitudes the rounding is relative to
    assert np.all(np.abs(total - chunk.result.tau) <= 1e-10 * scale)
    for part in parts:  # every term is present in this motion, none is trivially zero
        assert np.abs(part).max() > 1e-3


def test_components_match_pinocchio_terms():
    """gravity = g(q), inertial = M(q) q̈ (+ armature q̈), coriolis = C(q, q̇) q̇ from Pinocchio's
    computeGeneralizedGravity, crba and computeCoriolisMatrix (independent algorithms)."""
    pin = pytest.importorskip("pinocchio")
    rng = np.random.default_rng(7)
    # A chain: Pinocchio's CRBA needs depth-first joint numbering, which a chain has in any order.
    model = random_model(rng, n_moving=6, n_fixed=1, tree=False)
    armature = rng.uniform(0, 0.2, model.n_joints)
    model = model.replace(armature=armature)
    t, q, qd, qdd = motion(model, 12, 7)
    options = TorqueOptions(gravity=(0.0, 0.0, -9.81))
    chunk = chunk_of(model, t, q, qd, qdd, options)
    ours = {name: torque_component(model, chunk, options, name) for name in ("gravity", "inertial", "coriolis")}
    pm, v_index = pinocchio_model(model)
    data = pm.createData()
    n = model.n_joints
    for k in range(t.size):
        qp, vp, ap = np.empty(n), np.empty(n), np.empty(n)
        qp[v_index], vp[v_index], ap[v_index] = q[k], qd[k], qdd[k]
        g = pin.computeGeneralizedGravity(pm, data, qp)[v_index]
        M = pin.crba(pm, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        Mqdd = (M @ ap)[v_index] + armature * qdd[k]
        Cqd = (pin.computeCoriolisMatrix(pm, data, qp, vp) @ vp)[v_index]
        for name, ref in (("gravity", g), ("inertial", Mqdd), ("coriolis", Cqd)):
            np.testing.assert_allclose(ours[name][k], ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())


def test_noise_mass_matrices_match_pinocchio_crba():
    """The noise estimate's M(q) (the run's own kernel, gravity subtracted again) equals Pinocchio's
    CRBA, an independent algorithm, at every kept configuration."""
    pin = pytest.importorskip("pinocchio")
    from rnecli.analysis.noise import DerivativeNoise

    rng = np.random.default_rng(11)
    model = random_model(rng, n_moving=6, n_fixed=1, tree=False)
    observer = DerivativeNoise(model, TorqueOptions(gravity=(0.3, -1.0, -9.81)))
    configurations = rng.uniform(-np.pi, np.pi, (5, model.dof))
    observer.configurations = list(configurations)
    ours = observer.mass_matrices()
    pm, v_index = pinocchio_model(model)
    data = pm.createData()
    for k, q in enumerate(configurations):
        qp = np.empty(model.n_joints)
        qp[v_index] = q
        M = pin.crba(pm, data, qp)
        M = (np.triu(M) + np.triu(M, 1).T)[np.ix_(v_index, v_index)]
        np.testing.assert_allclose(ours[k], M, rtol=1e-12, atol=1e-12 * np.abs(M).max())


def test_cli_components_columns_sum_to_effort(tmp_path):
    out = tmp_path / "out.csv"
    result = run_cli("torques", TORSO, DATA / "torso_trajectory.csv", "-o", out, "--components", "-q",
                     "--wrench", "right_tcp", "1", "2", "3", "0.1", "0.2", "0.3")
    assert result.exit_code == 0, result.output
    import pyarrow.csv as pacsv
    table = pacsv.read_csv(out)
    names = load_robot(TORSO).independent_names
    for joint in names:
        parts = [table[f"{c}/{joint}"].to_numpy() for c in COMPONENTS]
        effort = table[f"effort/{joint}"].to_numpy()
        scale = np.sum(np.abs(parts), axis=0)
        assert np.all(np.abs(np.sum(parts, axis=0) - effort) <= 1e-10 * scale + 1e-300)
    assert np.abs(table["external/waist"].to_numpy()).max() > 0.1
    assert "residual/waist" not in table.column_names  # no measured effort in this input


# ----- report figures ----------------------------------------------------------------------------


def test_streaming_report_equals_whole_file_and_identities():
    model = load_robot(ARM7)
    t, q, qd, qdd = motion(model, 4001, 3, duration=2.0)
    options = TorqueOptions(friction=False)
    whole = chunk_of(model, t, q, qd, qdd, options)
    one = ReportAccumulator(model)
    one.on_chunk(whole)
    a = one.finish()
    many = ReportAccumulator(model)
    for piece in split(whole, [1, 2, 997, 1, 1500]):
        many.on_chunk(piece)
    b = many.finish()
    da, db = a.to_dict(), b.to_dict()
    for ja, jb in zip(da["joints"], db["joints"]):
        for key, value in ja.items():
            if isinstance(value, float):
                assert jb[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
            else:
                assert jb[key] == value, key
    assert da["run"]["dt"] == db["run"]["dt"] and da["run"]["samples"] == db["run"]["samples"] == 4001

    tau = whole.result.tau
    dt = np.diff(t)
    power = tau * qd
    trap = lambda f: (0.5 * dt[:, None] * (f[:-1] + f[1:])).sum(axis=0)  # noqa: E731
    joints = a.joints
    np.testing.assert_allclose([j.rms_effort for j in joints], np.sqrt(trap(tau**2) / 2.0), rtol=1e-13)
    np.testing.assert_allclose([j.net_work_J for j in joints], trap(power), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose([j.positive_work_J for j in joints], trap(np.maximum(power, 0)), rtol=1e-12)
    k = np.argmax(np.abs(tau), axis=0)
    np.testing.assert_array_equal([j.peak_effort_time_s for j in joints], t[k])
    np.testing.assert_array_equal([j.peak_abs_effort for j in joints], np.abs(tau)[k, range(7)])
    np.testing.assert_array_equal([j.max_power_W for j in joints], power.max(axis=0))
    np.testing.assert_allclose([j.peak_effort_percent for j in joints],
                               100 * np.abs(tau).max(axis=0) / model.effort_limit, rtol=1e-15)
    # Physics: without friction or loads, the work of all joints is the change in mechanical energy,
    # up to the trapezoid's O(dt²) error: check the error is small and quarters when dt halves.
    def work_error(samples):
        tt, qq, vv, aa = motion(model, samples, 3, duration=2.0)
        acc = ReportAccumulator(model)
        acc.on_chunk(chunk_of(model, tt, qq, vv, aa, options))
        kinetic, potential = energies(model, qq, vv)
        work = sum(j.net_work_J for j in acc.finish().joints)
        return work - (kinetic[-1] + potential[-1] - kinetic[0] - potential[0])
    coarse, fine = work_error(4001), work_error(8001)
    assert abs(coarse) < 1e-4  # J, of ≈ 19 J exchanged
    assert coarse / fine == pytest.approx(4.0, rel=0.01)
    assert a.mass_moved_kg == pytest.approx(model.mass.sum(), rel=1e-15)
    assert a.dt_median_s == pytest.approx(0.0005, abs=1e-12) and a.gap_count == 0


def test_time_outside_limits_and_gaps():
    model = load_robot(PLANAR)  # joints ±3.1 rad
    t = np.round(np.arange(0, 101) * 0.01, 10)
    t = np.delete(t, [40, 70, 71])  # a dropped sample at 0.40 s and two at 0.70, 0.71 s
    q = np.zeros((t.size, 2))
    q[:, 0] = 3.0 + 0.5 * t  # above 3.1 from t = 0.2 s on (the sample at 0.20 itself is 3.1: inside)
    q[:, 1] = -3.0 - 0.25 * t  # below −3.1 after t = 0.4 s (0.40 is not sampled: 0.41 is the first)
    zeros = np.zeros_like(q)
    chunk = chunk_of(model, t, q, zeros, zeros)
    acc = ReportAccumulator(model)
    for piece in split(chunk, [30, 5, 1]):
        acc.on_chunk(piece)
    report = acc.finish()
    inside = q[:, 0] <= 3.1
    expected0 = np.sum(np.diff(t) * (2 - inside[:-1] - inside[1:]) / 2)
    # by hand: 0.20 → 1.00 is outside except the first half-interval at 0.20 (inside at 0.20 exactly)
    assert expected0 == pytest.approx(0.8 - 0.005, abs=1e-12)
    assert report.joints[0].time_outside_position_limits_s == pytest.approx(expected0, abs=1e-12)
    # joint 2: outside from 0.41 on; the interval 0.39 → 0.41 counts half
    assert report.joints[1].time_outside_position_limits_s == pytest.approx(0.59 + 0.01, abs=1e-12)
    assert report.dt_median_s == pytest.approx(0.01, abs=1e-12)
    assert report.gap_count == 2 and report.dt_max_s == pytest.approx(0.03) and report.dt_max_at_s == 0.69
    pos = [v for v in report.violations if v.quantity == "position"]
    assert [(v.joint, v.first_time_s, v.limit) for v in pos] == [("joint1", 0.21, 3.1), ("joint2", 0.41, -3.1)]
    assert pos[0].value == pytest.approx(3.5) and pos[1].value == pytest.approx(-3.25)


# ----- gating ------------------------------------------------------------------------------------


def gravity_ramp(tmp_path, effort_limit):
    """Planar 2-link, held at rest (q̇ = q̈ = 0 given) while joint 1 ramps q1 = π/2 − t, q2 = 0.

    Closed form (README check value): τ1 = −(m1 l1/2 + m2 (l1 + l2/2)) g cos q1 = −30.411 sin t N·m.
    """
    t = np.arange(0, 1501) * 0.001
    q = np.column_stack([np.pi / 2 - t, np.zeros_like(t)])
    zeros = np.zeros_like(q)
    traj = tmp_path / "ramp.csv"
    write_csv(traj, t, ("joint1", "joint2"), position=q, velocity=zeros, acceleration=zeros)
    params = tmp_path / "limits.toml"
    params.write_text(f"[joint.joint1]\neffort = {effort_limit!r}\n")
    return t, traj, params


@pytest.mark.parametrize("margin", [1.0, 0.9])
def test_fail_on_limit_first_time(tmp_path, margin):
    limit = 20.0
    t, traj, params = gravity_ramp(tmp_path, limit)
    tau1 = 9.81 * (2.0 * 0.5 + 1.5 * 1.4) * np.sin(t)
    threshold = margin * limit
    first = t[np.argmax(tau1 > threshold)]
    gap = np.abs(tau1 - threshold).min()
    assert gap > 1e-6  # no sample sits at the threshold to rounding
    out, report = tmp_path / "out.csv", tmp_path / "report.json"
    result = run_cli("torques", PLANAR, traj, "-o", out, "--params", params, "--fail-on-limit",
                     "--effort-margin", margin, "--report", report)
    assert result.exit_code == EXIT_LIMIT_EXCEEDED, result.output
    assert out.is_file()  # the run finished: the output lands anyway
    data = json.loads(report.read_text())
    assert data["passed"] is False
    [violation] = data["violations"]
    assert violation["joint"] == "joint1" and violation["quantity"] == "effort"
    assert violation["first_time_s"] == first
    assert violation["limit"] == limit and violation["threshold"] == pytest.approx(threshold, rel=1e-15)
    assert violation["value"] == pytest.approx(tau1.max(), rel=1e-12)  # 30.411 sin 1.5 = 30.335 N·m
    assert violation["peak_time_s"] == 1.5
    assert f"first at t = {first:.6g} s" in result.stderr and "joint1: effort" in result.stderr
    # Without --fail-on-limit the same run succeeds, and the report still names the violation.
    result = run_cli("torques", PLANAR, traj, "-o", out, "--params", params, "--effort-margin", margin,
                     "--report", report, "-q")
    assert result.exit_code == 0 and result.stderr == ""
    assert json.loads(report.read_text())["violations"][0]["first_time_s"] == first


def test_within_limits_passes(tmp_path):
    t, traj, params = gravity_ramp(tmp_path, 31.0)  # 30.335 N·m peak stays below
    result = run_cli("torques", PLANAR, traj, "-o", tmp_path / "o.csv", "--params", params, "--fail-on-limit",
                     "--table-format", "json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stderr)
    assert report["passed"] and report["joints"][0]["peak_effort_percent"] == pytest.approx(
        100 * 30.411 * math.sin(1.5) / 31.0, rel=1e-12)


def test_velocity_limit_quiet_still_lists_violation(tmp_path):
    t = np.arange(0, 201) * 0.005
    q = np.column_stack([3.5 * t - 1.0, np.zeros_like(t)])  # 3.5 rad/s > 3.0 rad/s limit
    traj = tmp_path / "fast.csv"
    write_csv(traj, t, ("joint1", "joint2"), position=q)
    result = run_cli("torques", PLANAR, traj, "-o", tmp_path / "o.csv", "--fail-on-limit", "-q",
                     "--velocity-margin", "0.5")
    assert result.exit_code == EXIT_LIMIT_EXCEEDED
    assert "joint1: velocity 3.5 > 1.5 (limit 3)" in result.stderr and "first at t = 0 s" in result.stderr


# ----- residuals and the friction fit ------------------------------------------------------------


def test_residual_statistics_streaming():
    model = load_robot(ARM7)
    t, q, qd, qdd = motion(model, 3000, 5)
    computed = inverse_dynamics(model, q, qd, qdd).tau
    rng = np.random.default_rng(0)
    measured = 1.05 * computed + 0.3 + rng.normal(0, 0.2, computed.shape)
    whole = chunk_of(model, t, q, qd, qdd, effort=measured)
    acc = ReportAccumulator(model)
    for piece in split(whole, [700, 1, 1299]):
        acc.on_chunk(piece)
    report = acc.finish()
    residual = measured - computed
    for j, r in enumerate(report.residuals):
        assert r.rms == pytest.approx(np.sqrt(np.mean(residual[:, j] ** 2)), rel=1e-13)
        assert r.mean == pytest.approx(residual[:, j].mean(), rel=1e-12)
        assert r.peak_abs == np.abs(residual[:, j]).max()
        assert r.peak_time_s == t[np.argmax(np.abs(residual[:, j]))]
        assert r.correlation == pytest.approx(np.corrcoef(measured[:, j], computed[:, j])[0, 1], rel=1e-12)


def test_friction_fit_recovers_known_coefficients():
    """"Measured" = our rigid-body τ + known viscous, Coulomb and offset terms, through chunks."""
    model = load_robot(ARM7)
    t, q, qd, qdd = motion(model, 5000, 11, duration=4.0)
    rng = np.random.default_rng(1)
    b, c, o = rng.uniform(0.05, 0.5, 7), rng.uniform(0.1, 1.0, 7), rng.uniform(-0.3, 0.3, 7)
    rigid = inverse_dynamics(model, q, qd, qdd, friction=False).tau
    measured = rigid + b * qd + c * np.sign(qd) + o
    options = TorqueOptions(friction=True)  # the model's own friction is taken out before the fit
    whole = chunk_of(model, t, q, qd, qdd, options, effort=measured)
    fit = FrictionFit(model, options)
    for piece in split(whole, [1234, 1, 2000]):
        fit.on_chunk(piece)
    results = fit.finish()
    np.testing.assert_allclose([r.damping for r in results], b, rtol=1e-6)
    np.testing.assert_allclose([r.friction for r in results], c, rtol=1e-6)
    np.testing.assert_allclose([r.offset for r in results], o, rtol=1e-6, atol=1e-9)
    # rms_after comes from the normal equations (Σy² − 2xᵀb + xᵀAx): rounding at ~1e-7 of rms(y)
    assert max(r.rms_after / np.sqrt(np.mean((measured - rigid) ** 2)) for r in results) < 1e-6
    assert all(r.note is None for r in results)


def test_friction_fit_mimic_and_unidentifiable_terms():
    """Torso: the mimic finger's friction reaches its master; the fit returns the master's own
    coefficients. A joint that moves one way only gets no Coulomb term; a still one only an offset."""
    base = load_robot(TORSO)
    t, q, qd, qdd = motion(base, 3000, 4)
    names = base.independent_names
    w = names.index("waist")  # one direction only: q̇ = 0.3 + 0.1 sin 3t > 0
    q[:, w], qd[:, w], qdd[:, w] = 0.3 * t - np.cos(3 * t) / 30, 0.3 + 0.1 * np.sin(3 * t), 0.3 * np.cos(3 * t)
    q[:, names.index("head_pan")] = 0.2  # still
    qd[:, names.index("head_pan")] = qdd[:, names.index("head_pan")] = 0.0
    rng = np.random.default_rng(2)
    # The follower keeps the model's friction (the fit cannot tell it from its master's own).
    follower = base.joint_index("right_finger_right_joint")
    damping, friction = rng.uniform(0.1, 0.6, base.n_joints), rng.uniform(0.1, 0.9, base.n_joints)
    damping[follower], friction[follower] = base.damping[follower] + 0.0, base.friction[follower] + 0.0
    assert base.damping[follower] > 0 and base.friction[follower] > 0  # so the subtraction matters
    truth = base.replace(damping=damping, friction=friction)
    measured = inverse_dynamics(truth, q, qd, qdd, friction=True).tau
    fit = FrictionFit(base, TorqueOptions())
    fit.on_chunk(chunk_of(base, t, q, qd, qdd, effort=measured))
    results = {r.name: r for r in fit.finish()}
    for name in names:
        r, full = results[name], truth.joint_index(name)
        if name == "waist":  # sign(q̇) = 1 throughout: the Coulomb term folds into the offset
            assert r.friction is None and "one direction" in r.note
            assert r.damping == pytest.approx(truth.damping[full], rel=1e-6)
            assert r.offset == pytest.approx(truth.friction[full], rel=1e-6)
        elif name == "head_pan":
            assert r.damping is None and r.friction is None and abs(r.offset) < 1e-9
        else:
            assert r.damping == pytest.approx(truth.damping[full], rel=1e-6), name
            assert r.friction == pytest.approx(truth.friction[full], rel=1e-6), name
    assert "right_finger_right_joint" not in results  # the mimic follower is no fitted joint


def test_friction_fit_two_speeds_only():
    """Bang-bang motion at ±0.5 rad/s: q̇ = 0.5·sign(q̇), so viscous and Coulomb cannot be told apart;
    at one constant speed only the offset is left."""
    model = load_robot(PLANAR)
    t = np.arange(0, 400) * 0.01
    qd = np.column_stack([np.where((t // 1.0) % 2 == 0, 0.5, -0.5), np.full(t.size, 0.5)])  # joint2: one speed
    q = np.cumsum(qd, axis=0) * 0.01
    qdd = np.zeros_like(q)
    measured = inverse_dynamics(model, q, qd, qdd, friction=False).tau + 0.2 * qd + 0.3 * np.sign(qd)
    fit = FrictionFit(model, TorqueOptions())
    fit.on_chunk(chunk_of(model, t, q, qd, qdd, effort=measured))
    first, second = fit.finish()
    assert first.friction is None and "not separable" in first.note
    assert first.damping == pytest.approx(0.2 + 0.3 / 0.5, rel=1e-9)  # the lumped slope through ±0.5 rad/s
    assert abs(first.offset) < 1e-9
    assert second.damping is None and second.friction is None and "one speed" in second.note
    assert second.offset == pytest.approx(0.2 * 0.5 + 0.3, rel=1e-9)


def test_cli_fit_friction_feeds_back(tmp_path):
    model = load_robot(ARM7)
    t, q, qd, qdd = motion(model, 1500, 8, duration=3.0)
    b, c = np.linspace(0.2, 0.5, 7), np.linspace(0.9, 0.3, 7)
    truth = model.replace(damping=b, friction=c)
    measured = inverse_dynamics(truth, q, qd, qdd).tau
    traj = tmp_path / "log.csv"
    write_csv(traj, t, model.independent_names, position=q, velocity=qd, acceleration=qdd, effort=measured)
    fitted = tmp_path / "friction.toml"
    result = run_cli("torques", ARM7, traj, "-o", tmp_path / "a.csv", "--fit-friction", fitted)
    assert result.exit_code == 0, result.output
    assert "residuals (measured − computed effort)" in result.stderr
    refit = load_robot(ARM7, fitted)
    np.testing.assert_allclose(refit.damping, b, rtol=1e-6)
    np.testing.assert_allclose(refit.friction, c, rtol=1e-6)
    report = tmp_path / "r.json"
    result = run_cli("torques", ARM7, traj, "-o", tmp_path / "b.csv", "--params", fitted, "-q", "--report", report)
    assert result.exit_code == 0
    assert max(r["rms"] for r in json.loads(report.read_text())["residuals"]) < 1e-8
    import pyarrow.csv as pacsv
    table = pacsv.read_csv(tmp_path / "b.csv")
    assert np.abs(table["residual/arm7_joint3"].to_numpy()).max() < 1e-7


def test_fit_friction_without_measured_effort_is_bad_input(tmp_path):
    out = tmp_path / "o.csv"
    result = CliRunner().invoke(main, ["torques", str(PLANAR), str(DATA / "planar_2link_trajectory.csv"),
                                       "-o", str(out), "--fit-friction", str(tmp_path / "f.toml")])
    assert result.exit_code == 3 and "needs measured effort" in result.stderr
    assert not out.exists() and not (tmp_path / "f.toml").exists()
    assert list(tmp_path.iterdir()) == []  # no half-written or temporary output


# ----- the JSON report and its schema ------------------------------------------------------------


def test_report_validates_against_schema(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(SCHEMA_FILE.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    _, ramp, params = gravity_ramp(tmp_path, 20.0)
    runs = [(ARM7, DATA / "arm7_trajectory_full.csv", ["--fit-friction", tmp_path / "f.toml"]),
            (TORSO, DATA / "torso_trajectory.csv", []),
            (PLANAR, ramp, ["--params", params])]
    for robot, traj, extra in runs:
        report = tmp_path / "report.json"
        result = run_cli("torques", robot, traj, "-o", tmp_path / "o.csv", "--report", report, "-q", *extra)
        assert result.exit_code == 0, result.output
        data = json.loads(report.read_text())
        validator.validate(data)
        assert data["schema"] == "rnecli.report/1"
    assert data["violations"] and data["residuals"] is None
    broken = dict(data, joints=[dict(data["joints"][0], peak_abs_effort="big")])
    assert not validator.is_valid(broken)  # the schema can fail


def test_markdown_and_text_tables(tmp_path):
    for kind, marker in (("markdown", "| joint | peak \\|τ\\| | at s |"), ("text", "joint ")):
        result = run_cli("torques", PLANAR, DATA / "planar_2link_trajectory.csv", "-o", tmp_path / "o.csv",
                         "--table-format", kind)
        assert result.exit_code == 0 and marker in result.stderr
        assert "joint1" in result.stderr and "limits: none exceeded" in result.stderr


# ----- progress ----------------------------------------------------------------------------------


def test_no_progress_output_when_not_a_terminal(tmp_path):
    args = ["torques", str(ARM7), str(DATA / "arm7_trajectory.csv"), "-o", str(tmp_path / "o.csv")]
    quiet = subprocess.run([sys.executable, "-m", "rnecli.cli", *args, "-q"], capture_output=True, text=True,
                           cwd=tmp_path, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    assert quiet.returncode == 0 and quiet.stderr == "" and quiet.stdout == ""
    auto = CliRunner().invoke(main, args)  # stderr is not a terminal here
    assert auto.exit_code == 0 and "[" not in auto.stderr and "rnecli torques" not in auto.stderr
    forced = CliRunner().invoke(main, [*args, "--progress"])
    assert "rnecli torques" in forced.stderr  # the bar exists (as its label: no terminal), so the check above can fail
    forced_quiet = CliRunner().invoke(main, [*args, "--progress", "-q"])
    assert forced_quiet.stderr == ""


def test_progress_bar_on_a_terminal(tmp_path):
    import os
    import pty

    master, slave = pty.openpty()
    args = ["torques", str(ARM7), str(DATA / "arm7_trajectory.csv"), "-o", str(tmp_path / "o.csv")]
    process = subprocess.Popen([sys.executable, "-m", "rnecli.cli", *args], stderr=slave, stdout=subprocess.PIPE,
                               cwd=tmp_path, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    os.close(slave)
    seen = b""
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        seen += data
    os.close(master)
    assert process.wait() == 0
    text = seen.decode()
    assert "rnecli torques" in text and "100%" in text and "limits: none exceeded" in text


def test_two_stdout_writers_is_a_usage_error(tmp_path):
    result = CliRunner().invoke(main, ["torques", str(PLANAR), str(DATA / "planar_2link_trajectory.csv"),
                                       "-o", "-", "--report", "-"])
    assert result.exit_code == 2 and "standard output" in result.stderr
