"""A floating base (issue 12): the free-flyer kind against Pinocchio's JointModelFreeFlyer on real
robots, the momentum identity, derivatives on rotations, CSV inputs and outputs, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oracle import pin_configuration, record
from rnecli.dynamics import BaseMotion, ExternalWrench, body_loads, expand_mimic, inverse_dynamics, reduce_mimic, rnea
from rnecli.dynamics.centroidal import centroidal
from rnecli.loaders import load_robot
from rnecli.rotations import from_rotation_vector, multiply

DATA = Path(__file__).resolve().parent / "data" / "floating"
ROBOTS = ["talos_reduced", "g1_29dof_with_hand_rev_1_0", "solo12", "anymal-kinova", "pr2"]
ORACLE_TOL = 1e-9


def random_base(rng, T):
    quat = rng.normal(size=(T, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return BaseMotion(orientation=quat, angular_velocity=rng.normal(size=(T, 3)),
                      linear_acceleration=rng.normal(size=(T, 3)) * 3, angular_acceleration=rng.normal(size=(T, 3)),
                      position=rng.normal(size=(T, 3)), linear_velocity=rng.normal(size=(T, 3)))


def floating_model(name, tmp_path):
    """The robot as --floating-base makes it; for the G1, through the URDF's own floating joint
    (commented out in the file: uncommented here)."""
    path = DATA / f"{name}.urdf"
    if name.startswith("g1"):
        text = path.read_text().replace("<!-- <link name=\"world\"></link>", "<link name=\"world\"></link>")
        text = text.replace("<child link=\"pelvis\"/>\n  </joint> -->", "<child link=\"pelvis\"/>\n  </joint>")
        floating = tmp_path / path.name
        floating.write_text(text)
        model = load_robot(floating)
        assert model.floating and model.base_link == "pelvis" and "world" not in model.frames
        return model
    return load_robot(path).with_floating_base()


def pinocchio_free_flyer(pin, model, path, q, qd, qdd, base: BaseMotion, loads):
    """Pinocchio's RNEA on its own reading of the URDF with a JointModelFreeFlyer root: (T, 6) base
    wrench (tau[0:6]) and (T, n) joint τ in our joint order (mimic joints as independent joints)."""
    pm = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    data = pm.createData()
    names = model.joint_names
    v_index = np.array([pm.joints[pm.getJointId(name)].idx_v for name in names])
    T = q.shape[0]
    base_out, tau_out = np.empty((T, 6)), np.empty((T, len(names)))
    for t in range(T):
        qp = pin_configuration(pm, names, q[t])
        qp[0:3], qp[3:7] = base.position[t], base.orientation[t]
        v, a = np.zeros(pm.nv), np.zeros(pm.nv)
        v[v_index], a[v_index] = qd[t], qdd[t]
        w, lin = base.angular_velocity[t], base.linear_velocity[t]
        v[0:3], v[3:6] = lin, w
        # Pinocchio's linear part of a free flyer's acceleration is d/dt of the base-frame velocity:
        # the classical acceleration minus ω × v.
        a[0:3], a[3:6] = base.linear_acceleration[t] - np.cross(w, lin), base.angular_acceleration[t]
        fext = [pin.Force.Zero() for _ in range(pm.njoints)]
        for load in loads:
            frame = pm.frames[pm.getFrameId(load.link)]
            R, p = frame.placement.rotation, frame.placement.translation
            f = -(R @ np.broadcast_to(load.force, (T, 3))[t])  # applied to the body: the opposite of ours
            n = -(R @ np.broadcast_to(load.moment, (T, 3))[t]) + np.cross(p, f)
            fext[frame.parentJoint] += pin.Force(f, n)
        out = pin.rnea(pm, data, qp, v, a, fext)
        base_out[t], tau_out[t] = out[0:6], out[v_index]
    return base_out, tau_out


@pytest.mark.parametrize("name", ROBOTS)
def test_free_flyer_against_pinocchio_on_real_robots(name, tmp_path):
    pin = pytest.importorskip("pinocchio")
    model = floating_model(name, tmp_path)
    rng = np.random.default_rng(sum(map(ord, name)))
    T, n = 12, model.n_joints
    q, qd, qdd = rng.uniform(-1.5, 1.5, size=(T, n)), rng.normal(size=(T, n)), rng.normal(size=(T, n)) * 2
    base = random_base(rng, T)
    # Loads on several links: feet/hands-like leaves, the base link itself, and one constant.
    leaves = [model.link_names[i] for i in range(n) if i not in set(model.parent.tolist())]
    links = leaves[:3] + [model.base_link]
    loads = [ExternalWrench(link, rng.normal(size=(T, 3)) * 20, rng.normal(size=(T, 3)) * 2) for link in links]
    loads.append(ExternalWrench(leaves[-1], np.array([1.0, -2.0, 30.0]), np.array([0.1, 0.2, -0.3])))
    force, moment = body_loads(model, loads, T)
    assert force.shape == (T, n + 1, 3)
    tau, _, _ = rnea(model, q, qd, qdd, base=base, body_force=force, body_moment=moment)
    source = DATA / f"{name}.urdf"
    base_pin, tau_pin = pinocchio_free_flyer(pin, model, source, q, qd, qdd, base, loads)
    scale = 1.0 + np.abs(base_pin).max()
    error_base = np.abs(tau[:, n:] - base_pin).max() / scale
    error_tau = np.abs(tau[:, :n] - tau_pin).max() / (1.0 + np.abs(tau_pin).max())
    record(f"free flyer: {name} base wrench", tau[:, n:] / scale, base_pin / scale)
    record(f"free flyer: {name} joint tau", tau[:, :n], tau_pin)
    assert error_base <= ORACLE_TOL and error_tau <= ORACLE_TOL, (error_base, error_tau)
    # The public entry point splits the base wrench off (mimic joints expanded from their masters).
    independent = model.independent
    result = inverse_dynamics(model, q[:, independent], qd[:, independent], qdd[:, independent], base=base,
                              external_wrenches=loads, friction=False, wrenches=True)
    full = [expand_mimic(model, x[:, independent], derivative=k > 0) for k, x in enumerate((q, qd, qdd))]
    expected, _, _ = rnea(model, *full, base=base, body_force=force, body_moment=moment)
    np.testing.assert_array_equal(result.tau, reduce_mimic(model, expected[:, :n]))
    np.testing.assert_array_equal(result.base_force, expected[:, n:n + 3])
    np.testing.assert_array_equal(result.base_moment, expected[:, n + 3:])


def test_free_flyer_bit_identical_across_blocks():
    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    rng = np.random.default_rng(3)
    T, n = 301, model.n_joints
    q, qd, qdd = rng.normal(size=(3, T, n))
    base = random_base(rng, T)
    gravity = rng.normal(size=(T, 3))
    for kwargs in ({}, {"gravity": gravity}):
        whole = rnea(model, q, qd, qdd, base=base, **kwargs)
        for block in (5, 64):
            for a, b in zip(rnea(model, q, qd, qdd, base=base, block=block, **kwargs), whole):
                np.testing.assert_array_equal(a, b)
        # threads > 1 runs in this process for a floating base: the same numbers
        np.testing.assert_array_equal(rnea(model, q, qd, qdd, base=base, threads=2, **kwargs)[0], whole[0])


def momenta(model, t, motion):
    """Centroidal quantities at times t from a motion function."""
    q, qd, _, base = motion(t)
    return centroidal(model, q, qd, base.orientation, base.position, base.linear_velocity, base.angular_velocity)


def analytic_motion(model, rng):
    """A smooth motion: joints and base rotation vector and position as sums of sines, with exact
    derivatives of the joints and the base position; the base's angular rates from finite differences
    of a 4th-order stencil (truncation ~1e-12, rounding ~1e-11 at h = 2e-3)."""
    n = model.n_joints
    amp, freq, phase = rng.uniform(0.2, 0.8, n), rng.uniform(0.5, 2.0, n), rng.uniform(0, 6, n)
    r_amp, r_freq, r_phase = rng.uniform(0.3, 1.0, 3), rng.uniform(0.3, 1.5, 3), rng.uniform(0, 6, 3)
    p_amp, p_freq = rng.uniform(0.1, 0.5, 3), rng.uniform(0.5, 2.0, 3)

    def quat(t):
        r = r_amp * np.sin(np.outer(t, r_freq) + r_phase)
        return from_rotation_vector(r)

    def rates(t, h=2e-3):
        qs = [quat(t + k * h) for k in (-2, -1, 0, 1, 2)]
        q_dot = (qs[0] - 8 * qs[1] + 8 * qs[3] - qs[4]) / (12 * h)
        q_ddot = (-qs[0] + 16 * qs[1] - 30 * qs[2] + 16 * qs[3] - qs[4]) / (12 * h * h)
        conj = qs[2] * np.array([-1, -1, -1, 1.0])
        return 2 * multiply(conj, q_dot)[:, :3], 2 * multiply(conj, q_ddot)[:, :3]

    def motion(t):
        arg = np.outer(t, freq) + phase
        q = amp * np.sin(arg)
        qd = amp * freq * np.cos(arg)
        qdd = -amp * freq**2 * np.sin(arg)
        orientation = quat(t)
        from rnecli.rotations import rotate_back
        p = p_amp * np.sin(np.outer(t, p_freq))
        p_dot = p_amp * p_freq * np.cos(np.outer(t, p_freq))
        p_ddot = -p_amp * p_freq**2 * np.sin(np.outer(t, p_freq))
        w, dw = rates(t)
        base = BaseMotion(orientation, w, rotate_back(orientation, p_ddot), dw, position=p,
                          linear_velocity=rotate_back(orientation, p_dot))
        return q, qd, qdd, base
    return motion


@pytest.mark.parametrize("name", ["solo12", "talos_reduced"])
def test_momentum_identity(name):
    """With no loads, the base wrench is what changes the momentum (3.75): in the world,
    R f = dP/dt − M g, and R n = dL_o/dt + ṗ × P − (c − p) × M g, with L_o the angular momentum about
    the base origin (moving at ṗ). The momenta come from positions and velocities only
    (rnecli.dynamics.centroidal), differentiated numerically: independent of the recursion."""
    from rnecli.rotations import rotate

    model = load_robot(DATA / f"{name}.urdf").with_floating_base()
    rng = np.random.default_rng(11)
    motion = analytic_motion(model, rng)
    t = np.linspace(0.1, 2.0, 9)
    q, qd, qdd, base = motion(t)
    result = inverse_dynamics(model, q, qd, qdd, base=base, friction=False)
    h = 1e-3
    samples = [momenta(model, t + k * h, motion) for k in (-2, -1, 0, 1, 2)]

    def d_dt(values):
        return (values[0] - 8 * values[1] + 8 * values[3] - values[4]) / (12 * h)
    mid = samples[2]
    M, g = mid.mass, np.array([0.0, 0.0, -9.81])
    P_dot = d_dt([s.linear for s in samples])
    force_world = rotate(base.orientation, result.base_force)
    scale = np.abs(force_world).max()
    np.testing.assert_allclose(force_world, P_dot - M * g, rtol=0, atol=1e-8 * scale)
    p = base.position
    L_o = [s.angular + np.cross(s.com - motion(t + k * h)[3].position, s.linear)
           for k, s in zip((-2, -1, 0, 1, 2), samples)]
    p_dot = rotate(base.orientation, base.linear_velocity)
    expected = d_dt(L_o) + np.cross(p_dot, mid.linear) - np.cross(mid.com - p, M * g)
    moment_world = rotate(base.orientation, result.base_moment)
    np.testing.assert_allclose(moment_world, expected, rtol=0, atol=1e-8 * np.abs(moment_world).max())
    record(f"momentum identity: {name} force", force_world / scale, (P_dot - M * g) / scale)


def _urdf(joints_xml, links=("world", "base", "b")):
    inertial = '<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'
    return (f'<robot name="r">{"".join(f"<link name={chr(34)}{n}{chr(34)}>{inertial}</link>" for n in links)}'
            f'{joints_xml}</robot>')


def test_urdf_floating_joint_from_the_world_frees_its_child(tmp_path):
    path = tmp_path / "f.urdf"
    path.write_text(_urdf('<joint name="free" type="floating"><parent link="world"/><child link="base"/></joint>'
                          '<joint name="j" type="continuous"><parent link="base"/><child link="b"/>'
                          '<axis xyz="0 0 1"/></joint>'))
    model = load_robot(path)
    assert model.floating and model.base_link == "base" and model.joint_names == ("j",)
    assert model.base_mass == 1.0 and "world" not in model.frames


@pytest.mark.parametrize("joints_xml, expected", [
    ('<joint name="free" type="floating"><parent link="base"/><child link="b"/></joint>'
     '<joint name="j" type="fixed"><parent link="world"/><child link="base"/></joint>',
     "joint 'free': a floating joint is supported only from the root (world) link"),
    ('<joint name="p" type="planar"><parent link="world"/><child link="base"/></joint>'
     '<joint name="j" type="fixed"><parent link="base"/><child link="b"/></joint>',
     "joint 'p': planar joints are not supported yet"),
])
def test_floating_or_planar_joint_elsewhere_is_one_clear_line(tmp_path, joints_xml, expected):
    from conftest import assert_one_line_input_error

    path = tmp_path / "f.urdf"
    path.write_text(_urdf(joints_xml))
    assert_one_line_input_error(lambda: load_robot(path), path, expected)


# ----- derivatives on rotations and the CSV path --------------------------------------------------


def _rx(phi):
    c, s = np.cos(phi), np.sin(phi)
    out = np.zeros((phi.size, 3, 3))
    out[:, 0, 0] = 1.0
    out[:, 1, 1], out[:, 1, 2], out[:, 2, 1], out[:, 2, 2] = c, -s, s, c
    return out


def analytic_base(t):
    """R(t) = Rz(θ) Rx(φ), θ = 3.5 sin(t/2) passing through ±π, φ = 0.5 sin(1.3 t); a translation.
    Returns quaternion (canonical w ≥ 0, so it flips sign as θ crosses ±π), body ω and ω̇, position,
    velocity and acceleration (world)."""
    theta, theta_d, theta_dd = 3.5 * np.sin(t / 2), 1.75 * np.cos(t / 2), -0.875 * np.sin(t / 2)
    phi, phi_d, phi_dd = 0.5 * np.sin(1.3 * t), 0.65 * np.cos(1.3 * t), -0.845 * np.sin(1.3 * t)
    qz = np.stack([0 * t, 0 * t, np.sin(theta / 2), np.cos(theta / 2)], axis=1)
    qx = np.stack([np.sin(phi / 2), 0 * t, 0 * t, np.cos(phi / 2)], axis=1)
    quat = multiply(qz, qx)
    quat *= np.where(quat[:, 3] < 0, -1.0, 1.0)[:, None]
    ez, ex = np.array([0.0, 0, 1]), np.array([1.0, 0, 0])
    rz_in_body = np.einsum("tji,j->ti", _rx(phi), ez)  # Rx(φ)ᵀ e_z
    w = rz_in_body * theta_d[:, None] + ex * phi_d[:, None]
    dw = (rz_in_body * theta_dd[:, None] - (phi_d * theta_d)[:, None] * np.cross(ex, rz_in_body)
          + ex * phi_dd[:, None])
    p = np.stack([0.3 * t, 0.2 * np.sin(t), 0.5 + 0.05 * np.cos(2 * t)], axis=1)
    p_d = np.stack([0.3 + 0 * t, 0.2 * np.cos(t), -0.1 * np.sin(2 * t)], axis=1)
    p_dd = np.stack([0 * t, -0.2 * np.sin(t), -0.2 * np.cos(2 * t)], axis=1)
    return quat, w, dw, p, p_d, p_dd


def test_angular_rates_from_a_quaternion_series_with_sign_flips():
    from rnecli.trajectory import Trajectory, complete_base_derivatives

    t = np.arange(4001) / 1000.0  # 1 kHz
    quat, w, dw, p, _, _ = analytic_base(t)
    assert np.any(np.einsum("ti,ti->t", quat[1:], quat[:-1]) < 0)  # the file flips sign
    flipped = quat.copy()
    flipped[::7] *= -1.0  # and more flips, every 7th sample
    for method, tolerance in (("central", 1e-6), ("spline", 1e-6)):
        traj = Trajectory(t, (), np.zeros((t.size, 0)), np.zeros((t.size, 0)), np.zeros((t.size, 0)),
                          base_position=p, base_orientation=flipped)
        done = complete_base_derivatives(traj, method)
        interior = slice(2, -2)
        np.testing.assert_allclose(done.base_angular_velocity[interior], w[interior], rtol=0, atol=tolerance)
        np.testing.assert_allclose(done.base_angular_acceleration[interior], dw[interior], rtol=0, atol=tolerance)
        record(f"derived base angular velocity ({method}, 1 kHz)", done.base_angular_velocity[interior], w[interior])
        record(f"derived base angular acceleration ({method}, 1 kHz)", done.base_angular_acceleration[interior],
               dw[interior])


def write_floating_csv(path, model, t, *, flips=True, loads=None):
    """A CSV of the analytic base motion and sinusoidal joints; returns the exact (q, q̇, q̈, base)."""
    from rnecli.rotations import rotate_back

    quat, w, dw, p, p_d, p_dd = analytic_base(t)
    n = model.dof
    k = np.arange(1, n + 1)
    q = 0.4 * np.sin(np.outer(t, 0.7 + 0.1 * k) + k)
    qd = 0.4 * (0.7 + 0.1 * k) * np.cos(np.outer(t, 0.7 + 0.1 * k) + k)
    qdd = -0.4 * (0.7 + 0.1 * k) ** 2 * np.sin(np.outer(t, 0.7 + 0.1 * k) + k)
    written = quat.copy()
    if flips:
        written[::5] *= -1.0
    columns = {"time": t}
    for j, name in enumerate(model.independent_names):
        columns[f"position/{name}"] = q[:, j]
    for axis, values in zip("xyz", p.T):
        columns[f"base/position/{axis}"] = values
    for axis, values in zip("xyzw", written.T):
        columns[f"base/orientation/{axis}"] = values
    for link, values in (loads or {}).items():
        for k6, name in enumerate([f"force/{a}" for a in "xyz"] + [f"moment/{a}" for a in "xyz"]):
            columns[f"wrench/{link}/{name}"] = values[:, k6]
    header = ",".join(columns)
    data = np.column_stack(list(columns.values()))
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(x)) for x in row) for row in data) + "\n")
    base = BaseMotion(quat, w, rotate_back(quat, p_dd), dw, position=p, linear_velocity=rotate_back(quat, p_d))
    return q, qd, qdd, base


def read_csv_columns(path):
    import csv

    with open(path) as handle:
        rows = list(csv.reader(handle))
    return {name: np.array([float(r[k]) for r in rows[1:]]) for k, name in enumerate(rows[0])}


def test_csv_floating_base_torques_chunked_and_against_the_analytic_motion(tmp_path):
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    t = np.arange(3001) / 1000.0
    T = t.size
    rng = np.random.default_rng(5)
    foot = [model.link_names[i] for i in range(model.n_joints) if i not in set(model.parent.tolist())][:2]
    loads = {link: rng.normal(size=(T, 6)) * np.array([5, 5, 20, 0.5, 0.5, 0.5]) for link in foot}
    path = tmp_path / "walk.csv"
    q, qd, qdd, base = write_floating_csv(path, model, t, loads=loads)
    options = TorqueOptions(friction=False, external_wrenches=(
        ExternalWrench(foot[0], np.array([0.0, 0.0, 3.0]), np.zeros(3)),))
    outputs = []
    for chunk_rows in (65536, 97, 5):
        out = tmp_path / f"out{chunk_rows}.csv"
        run_torques(DATA / "solo12.urdf", path, out, options, model=model, read_options={"chunk_rows": chunk_rows})
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1] == outputs[2]  # results do not depend on the chunk size
    smoothed = []
    for chunk_rows in (65536, 61):
        out = tmp_path / f"savgol{chunk_rows}.csv"
        run_torques(DATA / "solo12.urdf", path, out, TorqueOptions(derive="savgol", window=15), model=model,
                    read_options={"chunk_rows": chunk_rows})
        smoothed.append(out.read_bytes())
    assert smoothed[0] == smoothed[1]
    columns = read_csv_columns(tmp_path / "out65536.csv")
    all_loads = [ExternalWrench(link, v[:, :3], v[:, 3:]) for link, v in loads.items()]
    all_loads += list(options.external_wrenches)
    exact = inverse_dynamics(model, q, qd, qdd, base=base, external_wrenches=all_loads, friction=False)
    tau = np.column_stack([columns[f"effort/{name}"] for name in model.independent_names])
    assert np.abs(tau - exact.tau).max() < 1e-3
    base_force = np.column_stack([columns[f"base/force/{a}"] for a in "xyz"])
    base_moment = np.column_stack([columns[f"base/moment/{a}"] for a in "xyz"])
    # The base wrench carries the whole robot's weight and motion: within 1e-3 of its size.
    assert np.abs(base_force - exact.base_force).max() < 1e-3 * (1 + np.abs(exact.base_force).max())
    assert np.abs(base_moment - exact.base_moment).max() < 1e-3 * (1 + np.abs(exact.base_moment).max())
    record("CSV floating base: torques vs analytic (N·m)", tau, exact.tau)


def test_bad_floating_input_is_one_clear_line(tmp_path):
    from conftest import assert_one_line_input_error
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    t = np.arange(50) / 100.0
    good = tmp_path / "good.csv"
    write_floating_csv(good, model, t, flips=False)
    text = good.read_text()
    header, *rows = text.splitlines()
    names = header.split(",")

    def variant(name, edit):
        path = tmp_path / name
        path.write_text(edit(header, rows))
        return path

    def run(path):
        return lambda: run_torques(DATA / "solo12.urdf", path, tmp_path / "o.csv", TorqueOptions(), model=model)

    # a missing base column
    k = names.index("base/orientation/w")
    missing = variant("missing.csv", lambda h, r: "\n".join(",".join(x for i, x in enumerate(line.split(","))
                                                                     if i != k) for line in [h, *r]) + "\n")
    assert_one_line_input_error(run(missing), missing, "has 'base/orientation/x' but no 'base/orientation/w'")
    kk = [names.index(f"base/{f}/{a}") for f in ("position", "orientation") for a in "xyzw" if f"base/{f}/{a}" in names]
    no_base = variant("nobase.csv", lambda h, r: "\n".join(",".join(x for i, x in enumerate(line.split(","))
                                                                    if i not in kk) for line in [h, *r]) + "\n")
    assert_one_line_input_error(run(no_base), no_base, "the robot has a floating base: expected its pose")

    # a quaternion far from unit norm: an error; slightly off: normalised, with a warning
    def scale_row(factor):
        def edit(h, r):
            cells = r[3].split(",")
            for axis in "xyzw":
                i = names.index(f"base/orientation/{axis}")
                cells[i] = repr(float(cells[i]) * factor)
            return "\n".join([h, *r[:3], ",".join(cells), *r[4:]]) + "\n"
        return edit
    bad = variant("bad.csv", scale_row(1.05))
    assert_one_line_input_error(run(bad), bad, "row 5, columns 'base/orientation/x|y|z|w': expected a unit quaternion")
    assert not (tmp_path / "o.csv").exists()
    slightly = variant("slightly.csv", scale_row(1.0 + 1e-4))
    summary = run(slightly)()
    assert any("normalised" in w for w in summary.warnings)
    # a wrench column naming a missing link
    wrong = variant("wrong.csv", lambda h, r: "\n".join([h + ",wrench/no_such_link/force/x,wrench/no_such_link/"
                                                         "force/y,wrench/no_such_link/force/z"]
                                                        + [line + ",1,2,3" for line in r]) + "\n")
    (tmp_path / "o.csv").unlink()
    assert_one_line_input_error(run(wrong), wrong, "column 'wrench/no_such_link/force/x': names no link")
    assert not (tmp_path / "o.csv").exists()


def test_floating_base_on_a_dh_robot_is_refused(sample_data):
    from conftest import assert_one_line_input_error
    from rnecli.floating import floating_model

    path = sample_data / "puma560.toml"
    assert_one_line_input_error(lambda: floating_model(load_robot(path), path), path,
                                "--floating-base: expected a URDF robot")


@pytest.mark.parametrize("fmt", ["cdr", "json"])
def test_mcap_output_carries_the_base_wrench(tmp_path, fmt):
    from mcap.reader import make_reader

    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    path = tmp_path / "walk.csv"
    write_floating_csv(path, model, np.arange(200) / 100.0)
    run_torques(DATA / "solo12.urdf", path, tmp_path / "out.csv", TorqueOptions(), model=model)
    run_torques(DATA / "solo12.urdf", path, tmp_path / "out.mcap", TorqueOptions(), model=model,
                writer_options={"format": fmt})
    columns = read_csv_columns(tmp_path / "out.csv")
    expected = np.column_stack([columns[f"base/{k}/{a}"] for k in ("force", "moment") for a in "xyz"])
    got = []
    with open(tmp_path / "out.mcap", "rb") as handle:
        if fmt == "cdr":
            from mcap_ros2.decoder import DecoderFactory

            for _, _, _, m in make_reader(handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                    topics=["/rnecli/base_wrench"]):
                assert m.header.frame_id == "base_link"
                f, n = m.wrench.force, m.wrench.torque
                got.append([f.x, f.y, f.z, n.x, n.y, n.z])
        else:
            import json

            for _, _, message in make_reader(handle).iter_messages(topics=["/rnecli/base_wrench"]):
                m = json.loads(message.data)
                assert m["header"]["frame_id"] == "base_link"
                got.append([m["wrench"]["force"][a] for a in "xyz"] + [m["wrench"]["torque"][a] for a in "xyz"])
    np.testing.assert_array_equal(np.array(got), expected)


@pytest.mark.parametrize("fmt", ["cdr", "json"])
def test_mcap_output_carries_every_scalar_column(tmp_path, fmt):
    """The base rows of --components and the --centroidal columns reach an MCAP result too
    (WrenchStamped /rnecli/<component>/base_wrench, PointStamped /rnecli/com, Vector3Stamped
    /rnecli/momentum/linear|angular), bit for bit the CSV's values: no output column is dropped."""
    import json

    from mcap.reader import make_reader

    from rnecli.floating import floating_extra_columns
    from rnecli.io.mcap.results import scalar_messages
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    path = tmp_path / "walk.csv"
    write_floating_csv(path, model, np.arange(150) / 100.0)
    extra = floating_extra_columns(model, centroidal=True, components=True)
    run_torques(DATA / "solo12.urdf", path, tmp_path / "out.csv", TorqueOptions(), model=model, extra_columns=extra)
    run_torques(DATA / "solo12.urdf", path, tmp_path / "out.mcap", TorqueOptions(), model=model, extra_columns=extra,
                writer_options={"format": fmt})
    columns = read_csv_columns(tmp_path / "out.csv")
    scalars = [c for e in extra for c in e.columns]
    plan = scalar_messages(scalars, "base_link", "world")
    assert {c for _, _, _, cs in plan for c in cs} == set(scalars)  # every column has its message
    topics = {topic: (kind, cs) for topic, kind, _, cs in plan}
    assert {"/rnecli/com", "/rnecli/momentum/linear", "/rnecli/momentum/angular",
            "/rnecli/gravity/base_wrench"} <= set(topics)
    got: dict = {topic: [] for topic in topics}
    with open(tmp_path / "out.mcap", "rb") as handle:
        reader = make_reader(handle)
        schemas = {c.topic: reader.get_summary().schemas[c.schema_id].name
                   for c in reader.get_summary().channels.values()}
        for _, channel, message in reader.iter_messages(topics=list(topics)):
            kind = topics[channel.topic][0]
            if fmt == "json":
                m = json.loads(message.data)
                frame = m["header"]["frame_id"]
                values = ([m["wrench"][k][a] for k in ("force", "torque") for a in "xyz"] if kind == "wrench"
                          else [m["point" if kind == "point" else "vector"][a] for a in "xyz"])
            else:
                size = int.from_bytes(message.data[12:16], "little")  # CDR: 4 header, stamp 8, string
                frame = message.data[16:16 + size].rstrip(b"\0").decode()
                values = np.frombuffer(message.data, "<f8", 6 if kind == "wrench" else 3,
                                       len(message.data) - 8 * (6 if kind == "wrench" else 3)).tolist()
            assert frame == ("base_link" if kind == "wrench" else "world")
            got[channel.topic].append(values)
    for topic, (kind, cs) in topics.items():
        assert schemas[topic] == {"wrench": "geometry_msgs/msg/WrenchStamped",
                                  "point": "geometry_msgs/msg/PointStamped",
                                  "vector": "geometry_msgs/msg/Vector3Stamped"}[kind]
        np.testing.assert_array_equal(np.array(got[topic]), np.column_stack([columns[c] for c in cs]))
    if fmt == "cdr":  # Foxglove's own decoder reads them as the message types they claim
        from mcap_ros2.decoder import DecoderFactory

        with open(tmp_path / "out.mcap", "rb") as handle:
            decoded = {ch.topic: m for _, ch, _, m in make_reader(handle, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages(topics=["/rnecli/com", "/rnecli/momentum/angular"])}
        assert decoded["/rnecli/com"].point.z == columns["com/z"][-1]
        assert decoded["/rnecli/momentum/angular"].vector.x == columns["momentum/angular/x"][-1]


def test_cli_torques_and_batch_with_a_floating_base(tmp_path):
    from click.testing import CliRunner

    from rnecli.cli import main

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    log = tmp_path / "logs" / "walk.csv"
    log.parent.mkdir()
    write_floating_csv(log, model, np.arange(300) / 100.0)
    robot = str(DATA / "solo12.urdf")
    single = tmp_path / "single.csv"
    result = CliRunner().invoke(main, ["torques", robot, str(log), "-o", str(single), "--floating-base",
                                       "--centroidal", "-q", "--report", str(tmp_path / "r.json")],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.stderr
    import json

    import jsonschema

    report = json.loads((tmp_path / "r.json").read_text())
    jsonschema.validate(report, json.loads((Path(__file__).parents[1] / "rnecli" / "report.schema.json").read_text()))
    peaks = report["base_wrench"]
    columns = read_csv_columns(single)
    for name in ("base/force/x", "base/moment/z", "com/x", "momentum/linear/z", "momentum/angular/y"):
        assert name in columns
    assert peaks["frame"] == "base_link"
    assert peaks["peak_abs_force_N"][2] == np.abs(columns["base/force/z"]).max()
    assert peaks["peak_moment_time_s"][0] == columns["time"][np.argmax(np.abs(columns["base/moment/x"]))]
    result = CliRunner().invoke(main, ["batch", robot, str(log.parent), "-d", str(tmp_path / "out"),
                                       "--floating-base", "--centroidal", "-j", "1", "-q"], catch_exceptions=False)
    assert result.exit_code == 0, result.stderr
    assert (tmp_path / "out" / "walk.csv").read_bytes() == single.read_bytes()
    # --centroidal needs a floating base
    result = CliRunner().invoke(main, ["torques", robot, str(log), "-o", str(tmp_path / "x.csv"), "--centroidal"])
    assert result.exit_code == 2 and "--centroidal" in result.stderr


# ----- MCAP: the base from Odometry, loads from WrenchStamped topics -------------------------------

_SEP = "=" * 80
_ODOMETRY_MSGDEF = f"""std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
{_SEP}
MSG: geometry_msgs/PoseWithCovariance
geometry_msgs/Pose pose
float64[36] covariance
{_SEP}
MSG: geometry_msgs/Pose
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
{_SEP}
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
{_SEP}
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
{_SEP}
MSG: geometry_msgs/TwistWithCovariance
geometry_msgs/Twist twist
float64[36] covariance
{_SEP}
MSG: geometry_msgs/Twist
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
{_SEP}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def _header(ns, frame=""):
    return {"stamp": {"sec": int(ns // 1_000_000_000), "nanosec": int(ns % 1_000_000_000)}, "frame_id": frame}


def write_floating_bag(path, model, t0_ns=1_700_000_000_000_000_000, seconds=2.0, feet=("FL_FOOT", "HR_FOOT"),
                       foot_frames=None, odom_from=0.0):
    """/joint_states at 100 Hz, /odom at 200 Hz, two foot sensors at 500 Hz and 1 kHz (sensor convention).
    Returns the functions of time used, for the equivalent CSV."""
    from mcap_ros2.writer import Writer

    from rnecli.io.jointstate import JOINT_STATE_MSGDEF, WRENCH_STAMPED_MSGDEF

    names = model.independent_names
    k = np.arange(1, len(names) + 1)

    def joints(t):
        return 0.4 * np.sin(np.outer(t, 0.7 + 0.1 * k) + k)

    def odom(t):
        quat, w, _, p, p_d, _ = analytic_base(t)
        from rnecli.rotations import rotate_back
        return p, quat, rotate_back(quat, p_d), w

    def sensor(t, j):
        return np.column_stack([np.sin((j + 1) * t + c) * s for c, s in zip(range(6), (5, 5, 30, 1, 1, 1))])
    foot_frames = foot_frames or feet
    with open(path, "wb") as handle:
        writer = Writer(handle)
        js = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE_MSGDEF)
        od = writer.register_msgdef("nav_msgs/msg/Odometry", _ODOMETRY_MSGDEF)
        ws = writer.register_msgdef("geometry_msgs/msg/WrenchStamped", WRENCH_STAMPED_MSGDEF)
        events = []
        for rate, kind in ((100, "joints"), (200, "odom"), (500, 0), (1000, 1)):
            n = int(seconds * rate) + 1
            step = 1_000_000_000 // rate
            for i in range(n):
                events.append((t0_ns + i * step, kind))
        events.sort(key=lambda e: (e[0], str(e[1])))
        for ns, kind in events:
            t = np.array([(ns - t0_ns) / 1e9])
            if kind == "joints":
                writer.write_message("/joint_states", js, {"header": _header(ns), "name": list(names),
                                                           "position": joints(t)[0].tolist(), "velocity": [],
                                                           "effort": []}, log_time=ns, publish_time=ns)
            elif kind == "odom":
                if t[0] < odom_from:
                    continue
                p, quat, v, w = (a[0] for a in odom(t))
                msg = {"header": _header(ns, "odom"), "child_frame_id": "base_link",
                       "pose": {"pose": {"position": dict(zip("xyz", p)), "orientation": dict(zip("xyzw", quat))},
                                "covariance": [0.0] * 36},
                       "twist": {"twist": {"linear": dict(zip("xyz", v)), "angular": dict(zip("xyz", w))},
                                 "covariance": [0.0] * 36}}
                writer.write_message("/odom", od, msg, log_time=ns, publish_time=ns)
            else:
                f = sensor(t, kind)[0]
                msg = {"header": _header(ns, foot_frames[kind]),
                       "wrench": {"force": dict(zip("xyz", f[:3])), "torque": dict(zip("xyz", f[3:]))}}
                writer.write_message(f"/ft/{feet[kind]}", ws, msg, log_time=ns, publish_time=ns)
        writer.finish()
    return joints, odom, sensor


def test_mcap_base_and_foot_sensors_equal_the_equivalent_csv(tmp_path):
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    bag = tmp_path / "walk.mcap"
    joints, odom, sensor = write_floating_bag(bag, model)
    feet = ("FL_FOOT", "HR_FOOT")
    t = np.arange(201) / 100.0  # the joint samples' times (all other topics have messages at them too)
    columns = {"time": t}
    for j, name in enumerate(model.independent_names):
        columns[f"position/{name}"] = joints(t)[:, j]
    for field, values in zip(("position", "orientation", "linear_velocity", "angular_velocity"), odom(t)):
        for axis, column in zip("xyzw", values.T):
            columns[f"base/{field}/{axis}"] = column
    for j, foot in enumerate(feet):
        values = -sensor(t, j)  # a sensor's wrench is applied to the foot: the load is its opposite
        for k6, name in enumerate([f"force/{a}" for a in "xyz"] + [f"moment/{a}" for a in "xyz"]):
            columns[f"wrench/{foot}/{name}"] = values[:, k6]
    csv_path = tmp_path / "walk.csv"
    data = np.column_stack(list(columns.values()))
    csv_path.write_text(",".join(columns) + "\n" + "\n".join(",".join(repr(float(x)) for x in row)
                                                              for row in data) + "\n")
    run_torques(DATA / "solo12.urdf", csv_path, tmp_path / "from_csv.csv", TorqueOptions(), model=model)
    for chunk_rows in (65536, 37):
        summary = run_torques(DATA / "solo12.urdf", bag, tmp_path / "from_mcap.csv", TorqueOptions(), model=model,
                              read_options={"base_topic": "/odom", "wrench_topics": ("/ft/FL_FOOT", "/ft/HR_FOOT"),
                                            "chunk_rows": chunk_rows})
        assert summary.samples == 201 and not summary.warnings
        a, b = read_csv_columns(tmp_path / "from_csv.csv"), read_csv_columns(tmp_path / "from_mcap.csv")
        for name in a:
            if name.startswith(("effort/", "base/")):
                np.testing.assert_array_equal(b[name], a[name], err_msg=name)


def test_mcap_wrench_topic_frame_not_in_the_model_and_gaps(tmp_path):
    from conftest import assert_one_line_input_error
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    bag = tmp_path / "walk.mcap"
    write_floating_bag(bag, model, foot_frames=("FL_FOOT", "no_such_frame"), seconds=0.5)
    out = tmp_path / "o.csv"

    def run(**read):
        return lambda: run_torques(DATA / "solo12.urdf", bag, out, TorqueOptions(), model=model,
                                   read_options={"base_topic": "/odom", **read})
    assert_one_line_input_error(run(wrench_topics=("/ft/HR_FOOT",)), bag,
                                "topic /ft/HR_FOOT (header.frame_id 'no_such_frame'): names no link")
    assert not out.exists()
    assert_one_line_input_error(run(wrench_topics=("/joint_states",)), bag,
                                "topic /joint_states: carries sensor_msgs/msg/JointState")
    # A tolerance below the odometry's 5 ms period: the joint samples between its messages are
    # dropped and counted; those on its stamps (every one, here) are kept.
    summary = run(tolerance=0.001)()
    assert summary.samples == 51 and not summary.warnings


def test_mcap_joint_samples_outside_the_base_topic_are_dropped_and_counted(tmp_path):
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    bag = tmp_path / "late.mcap"
    write_floating_bag(bag, model, seconds=0.5, odom_from=0.1)
    summary = run_torques(DATA / "solo12.urdf", bag, tmp_path / "o.csv", TorqueOptions(), model=model,
                          read_options={"base_topic": "/odom", "wrench_topics": ("/ft/FL_FOOT",)})
    assert summary.samples == 41  # 0.10 … 0.50 s
    assert summary.warnings == ["dropped 10 joint sample(s) outside or in a gap (> tolerance) of topic /odom"]


_TF_MSGDEF = f"""geometry_msgs/TransformStamped[] transforms
{_SEP}
MSG: geometry_msgs/TransformStamped
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
{_SEP}
MSG: geometry_msgs/Transform
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
{_SEP}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
{_SEP}
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def test_mcap_base_from_tf_chains(tmp_path):
    """/tf_static map → odom (constant) and /tf odom → base_link at 200 Hz (plus an unrelated edge):
    the base pose in map is the two composed; the same torques as the CSV of that pose."""
    from mcap_ros2.writer import Writer

    from rnecli.io.jointstate import JOINT_STATE_MSGDEF
    from rnecli.pipeline import TorqueOptions
    from rnecli.rotations import rotate
    from rnecli.run import run_torques

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    names = model.independent_names
    k = np.arange(1, len(names) + 1)
    t0 = 1_600_000_000_000_000_000
    static_q = np.array([[0.0, 0.0, np.sin(0.3), np.cos(0.3)]])
    static_t = np.array([[1.0, -2.0, 0.1]])

    def tf(ns, parent, child, p, q):
        return {"header": _header(ns, parent), "child_frame_id": child,
                "transform": {"translation": dict(zip("xyz", p)), "rotation": dict(zip("xyzw", q))}}
    bag = tmp_path / "tf.mcap"
    with open(bag, "wb") as handle:
        writer = Writer(handle)
        js = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE_MSGDEF)
        tfs = writer.register_msgdef("tf2_msgs/msg/TFMessage", _TF_MSGDEF)
        writer.write_message("/tf_static", tfs, {"transforms": [tf(t0, "map", "odom", static_t[0], static_q[0])]},
                             log_time=t0, publish_time=t0)
        for i in range(201):
            ns = t0 + i * 5_000_000
            t = np.array([i * 0.005])
            quat, _, _, p, _, _ = analytic_base(t)
            msg = {"transforms": [tf(ns, "odom", "base_link", p[0], quat[0]),
                                  tf(ns, "base_link", "camera", [0.1, 0, 0], [0, 0, 0, 1.0])]}
            writer.write_message("/tf", tfs, msg, log_time=ns, publish_time=ns)
            if i % 2 == 0:
                writer.write_message("/joint_states", js, {
                    "header": _header(ns), "name": list(names), "position": (0.4 * np.sin(0.7 * t[0] + k)).tolist(),
                    "velocity": [], "effort": []}, log_time=ns, publish_time=ns)
        writer.finish()
    t = np.arange(101) / 100.0
    quat, _, _, p, _, _ = analytic_base(t)
    world_p = static_t + rotate(np.repeat(static_q, t.size, 0), p)
    world_q = multiply(np.repeat(static_q, t.size, 0), quat)
    columns = {"time": t, **{f"position/{n}": 0.4 * np.sin(0.7 * t + kk) for n, kk in zip(names, k)},
               **{f"base/position/{a}": world_p[:, j] for j, a in enumerate("xyz")},
               **{f"base/orientation/{a}": world_q[:, j] for j, a in enumerate("xyzw")}}
    csv_path = tmp_path / "tf.csv"
    data = np.column_stack(list(columns.values()))
    csv_path.write_text(",".join(columns) + "\n" + "\n".join(",".join(repr(float(x)) for x in row)
                                                              for row in data) + "\n")
    run_torques(DATA / "solo12.urdf", csv_path, tmp_path / "a.csv", TorqueOptions(), model=model)
    for world in (None, "map"):
        run_torques(DATA / "solo12.urdf", bag, tmp_path / "b.csv", TorqueOptions(), model=model,
                    read_options={"base_frame": "base_link", "world_frame": world, "chunk_rows": 17})
        a, b = read_csv_columns(tmp_path / "a.csv"), read_csv_columns(tmp_path / "b.csv")
        for name in a:
            if name.startswith(("effort/", "base/")):
                np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9 * (1 + np.abs(a[name]).max()),
                                           err_msg=name)
    # a world frame that no chain of transforms reaches: one clear line, nothing written
    from conftest import assert_one_line_input_error

    out = tmp_path / "c.csv"
    assert_one_line_input_error(lambda: run_torques(DATA / "solo12.urdf", bag, out, TorqueOptions(), model=model,
                                                    read_options={"base_frame": "base_link", "world_frame": "earth"}),
                                bag, "--base-frame base_link: no chain of /tf transforms from 'earth' to it")
    assert not out.exists()


def test_rerun_recording_moves_the_floating_base(tmp_path):
    pytest.importorskip("rerun")
    from click.testing import CliRunner

    from rnecli.cli import main
    from test_rerun import read_recording

    model = load_robot(DATA / "solo12.urdf").with_floating_base()
    log = tmp_path / "walk.csv"
    write_floating_csv(log, model, np.arange(50) / 100.0)
    rrd = tmp_path / "walk.rrd"
    result = CliRunner().invoke(main, ["torques", str(DATA / "solo12.urdf"), str(log), "-o", str(tmp_path / "o.csv"),
                                       "--floating-base", "--rerun", str(rrd), "--rerun-wrenches", "-q"],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.stderr
    recording = read_recording(rrd)
    base = recording["/transforms/floating_base"]
    assert base["time"].size == 50
    translations = next(v for k, v in base.items() if k.endswith("translation"))
    columns = read_csv_columns(log)
    np.testing.assert_allclose(np.array(translations[-1]).ravel(),
                               [columns[f"base/position/{a}"][-1] for a in "xyz"], rtol=0, atol=1e-6)
    assert "/wrenches/floating_base/force" in recording


def test_wrench_columns_on_a_fixed_base_robot_equal_the_same_constant_wrench(tmp_path, sample_data):
    """A time-varying load column that happens to be constant gives exactly what --wrench gives, and
    the two add up; --wrenches carries them too."""
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    robot = sample_data / "arm7.urdf"
    source = (sample_data / "arm7_trajectory.csv").read_text().splitlines()
    header = source[0] + "," + ",".join(f"wrench/arm7_tcp/{k}/{a}" for k in ("force", "moment") for a in "xyz")
    path = tmp_path / "loaded.csv"
    path.write_text("\n".join([header] + [row + ",0,0,20,0.5,0,0" for row in source[1:]]) + "\n")
    constant = ExternalWrench("arm7_tcp", np.array([0.0, 0.0, 20.0]), np.array([0.5, 0.0, 0.0]))
    run_torques(robot, path, tmp_path / "a.csv", TorqueOptions(wrenches=True))
    run_torques(robot, sample_data / "arm7_trajectory.csv", tmp_path / "b.csv",
                TorqueOptions(wrenches=True, external_wrenches=(constant,)))
    a, b = read_csv_columns(tmp_path / "a.csv"), read_csv_columns(tmp_path / "b.csv")
    for name in b:
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-12 * (1 + np.abs(b[name]).max()), err_msg=name)
    double = ExternalWrench("arm7_tcp", 2 * constant.force, 2 * constant.moment)
    run_torques(robot, path, tmp_path / "c.csv", TorqueOptions(external_wrenches=(constant,)))
    run_torques(robot, sample_data / "arm7_trajectory.csv", tmp_path / "d.csv",
                TorqueOptions(external_wrenches=(double,)))
    c, d = read_csv_columns(tmp_path / "c.csv"), read_csv_columns(tmp_path / "d.csv")
    for name in d:
        np.testing.assert_allclose(c[name], d[name], rtol=0, atol=1e-12 * (1 + np.abs(d[name]).max()), err_msg=name)
