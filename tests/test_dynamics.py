"""Inverse dynamics against closed forms, Pinocchio (the independent oracle) and physical identities.

Only the tests that compare with Pinocchio take the ``pin`` fixture, and only they are skipped where
Pinocchio is not installed: the closed forms and physical identities always run.

Tolerances: every computation here is a short chain of float64 products and sums over at most
~10 bodies, so our result and any exact reference agree to a few hundred ulps of the largest term
(~1e-13 relative). We assert 1e-12 where the reference is our own closed form and the issue's
1e-9·(1 + |τ_ref|) against Pinocchio, which sums in a different order and parametrisation (the
observed worst case is printed in the run's summary, see conftest.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import sample_robots
from oracle import (pin_configuration, pin_velocity_index, pinocchio_model, pinocchio_rnea,
                    pinocchio_urdf, random_description, random_model, random_rotation, record)
from rnecli.dynamics import (ExternalWrench, energies, expand_mimic, friction_torque,
                             inverse_dynamics, rnea)
from rnecli.joints import KINDS
from rnecli.loaders import load_robot
from rnecli.model import JointSpec, LinkSpec, RobotDescription, build_model


@pytest.fixture
def pin():
    """Pinocchio, the independent oracle: a test that takes it is skipped where it is not installed."""
    return pytest.importorskip("pinocchio")


ORACLE_TOL = 1e-9  # the bound, relative to 1 + |τ_pin|
T_ORACLE = 25  # samples per Pinocchio comparison (a Python loop over samples: keep it short)


def random_states(rng, T, n, scale=1.5):
    return rng.normal(size=(T, n)) * scale, rng.normal(size=(T, n)) * scale, rng.normal(size=(T, n)) * scale


def assert_close(ours, reference, tol, kind=None):
    deviation = (record(kind, ours, reference) if kind else
                 float(np.max(np.abs(np.asarray(ours) - reference) / (1.0 + np.abs(reference)))))
    assert deviation <= tol, f"{kind or 'deviation'}: {deviation:.3g} > {tol:g}"


def friction_reference(model, qd_full):
    """Viscous b·q̇ + Coulomb c·sign(q̇) per moving joint, reduced onto the independent joints by
    virtual work (a mimic joint's friction acts through q̇_m = k·q̇_master)."""
    f = model.damping * qd_full + model.friction * np.sign(qd_full)
    out = f.copy()
    for m in np.flatnonzero(model.mimic_master >= 0):
        out[:, model.mimic_master[m]] += model.mimic_multiplier[m] * f[:, m]
    return out[:, model.independent]


# ----- closed form: the 2-link planar arm --------------------------------------------------------


def planar_arm(l1=1.1, l2=0.7, m1=2.3, m2=1.4, lc1=0.45, lc2=0.38, izz1=0.21, izz2=0.09, b=(0.3, 0.7),
               c=(0.4, 0.15)):
    """Two links rotating about z in the x–y plane; link i lies along its x axis. The CoMs are off
    the plane (z) and the inertias have off-diagonal terms: neither may change a planar torque."""
    I1 = np.array([[0.3, 0.02, 0.01], [0.02, 0.25, -0.03], [0.01, -0.03, izz1]])
    I2 = np.array([[0.12, -0.01, 0.02], [-0.01, 0.1, 0.015], [0.02, 0.015, izz2]])
    links = [LinkSpec("base", 3.0), LinkSpec("link1", m1, (lc1, 0.0, 0.05), I1),
             LinkSpec("link2", m2, (lc2, 0.0, -0.04), I2), LinkSpec("tip")]
    joints = [JointSpec("j1", "revolute", "base", "link1", axis=(0, 0, 1), damping=b[0], friction=c[0]),
              JointSpec("j2", "revolute", "link1", "link2", origin_translation=(l1, 0, 0), axis=(0, 0, 1),
                        damping=b[1], friction=c[1]),
              JointSpec("tip_joint", "fixed", "link2", "tip", origin_translation=(l2, 0, 0))]
    return build_model(RobotDescription("planar", links, joints, "test"))


def test_planar_two_link_closed_form():
    """τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + b q̇ + c sign(q̇) + Jᵀ f_tip (Spong, Hutchinson & Vidyasagar §7.4)."""
    l1, l2, m1, m2, lc1, lc2, izz1, izz2 = 1.1, 0.7, 2.3, 1.4, 0.45, 0.38, 0.21, 0.09
    b, c = np.array([0.3, 0.7]), np.array([0.4, 0.15])
    model = planar_arm(l1, l2, m1, m2, lc1, lc2, izz1, izz2, b, c)
    rng = np.random.default_rng(1)
    T = 200
    q, qd, qdd = random_states(rng, T, 2, scale=2.0)
    g = 9.81
    gravity = (0.0, -g, 0.0)
    # The load the tip exerts on its environment, in the tip frame (moment about the tip origin).
    force = rng.normal(size=(T, 3)) * 10
    moment = rng.normal(size=(T, 3)) * 3

    c1, c2, s2, c12 = np.cos(q[:, 0]), np.cos(q[:, 1]), np.sin(q[:, 1]), np.cos(q[:, 0] + q[:, 1])
    s1, s12 = np.sin(q[:, 0]), np.sin(q[:, 0] + q[:, 1])
    I1, I2 = izz1, izz2  # only the inertia about the joint axes (z) enters a planar motion
    M11 = m1 * lc1**2 + I1 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I2
    M12 = m2 * (lc2**2 + l1 * lc2 * c2) + I2
    M22 = m2 * lc2**2 + I2
    h = -m2 * l1 * lc2 * s2
    coriolis = np.column_stack([h * (2 * qd[:, 0] * qd[:, 1] + qd[:, 1] ** 2), -h * qd[:, 0] ** 2])
    grav = np.column_stack([(m1 * lc1 + m2 * l1) * g * c1 + m2 * lc2 * g * c12, m2 * lc2 * g * c12])
    inertial = np.column_stack([M11 * qdd[:, 0] + M12 * qdd[:, 1], M12 * qdd[:, 0] + M22 * qdd[:, 1]])
    # The tip frame is rotated by q1 + q2 about z; Jᵀ maps the world-frame tip force to torques and
    # a moment about z adds to both joints.
    fx = np.cos(q[:, 0] + q[:, 1]) * force[:, 0] - np.sin(q[:, 0] + q[:, 1]) * force[:, 1]
    fy = np.sin(q[:, 0] + q[:, 1]) * force[:, 0] + np.cos(q[:, 0] + q[:, 1]) * force[:, 1]
    tip = np.column_stack([(-l1 * s1 - l2 * s12) * fx + (l1 * c1 + l2 * c12) * fy + moment[:, 2],
                           -l2 * s12 * fx + l2 * c12 * fy + moment[:, 2]])
    expected = inertial + coriolis + grav + b * qd + c * np.sign(qd) + tip

    result = inverse_dynamics(model, q, qd, qdd, gravity=gravity,
                              external_wrenches=[ExternalWrench("tip", force, moment)])
    assert_close(result.tau, expected, 1e-12, "closed form 2-link")
    # Without the load and friction: only the rigid-body terms remain.
    bare = inverse_dynamics(model, q, qd, qdd, gravity=gravity, friction=False).tau
    assert_close(bare, inertial + coriolis + grav, 1e-12)


def test_planar_two_link_sample_check_values(sample_data):
    """The README's check value for planar_2link.urdf: at rest at q = 0, τ = (−30.411, −5.886) N·m
    (given to 3 decimals)."""
    model = load_robot(sample_data / "planar_2link.urdf")
    tau = inverse_dynamics(model, np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2))).tau[0]
    np.testing.assert_allclose(tau, [-30.411, -5.886], atol=5e-4)


def test_gantry_check_value(sample_data):
    """The README's check value: at rest at q = 0 the z axis carries 20.5 kg × 9.81 m/s²."""
    model = load_robot(sample_data / "gantry_prismatic.urdf")
    z = model.independent_names.index("gantry_z")
    tau = inverse_dynamics(model, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3))).tau[0]
    assert tau[z] == pytest.approx(201.105, abs=1e-9)


def test_puma_gravload_check_values(sample_data):
    """Corke's published gravload values for the PUMA 560 (4 decimals), from both descriptions."""
    for name in ("puma560.toml", "puma560.urdf"):
        model = load_robot(sample_data / name)
        q = np.array([np.zeros(6), [0, np.pi / 4, np.pi, 0, np.pi / 4, 0]])
        tau = inverse_dynamics(model, q, np.zeros((2, 6)), np.zeros((2, 6))).tau
        np.testing.assert_allclose(tau[0], [0, 37.4837, 0.2489, 0, 0, 0], atol=5e-5)
        np.testing.assert_allclose(tau[1], [0, 31.6399, 6.0351, 0, 0.0283, 0], atol=5e-5)


# ----- Pinocchio on random models ------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(8))
def test_random_trees_against_pinocchio(pin, seed):
    """Random trees: random axes, placements and inertias, revolute and prismatic mixed, fixed joints
    merged. τ and the joint reaction wrenches (Pinocchio's data.f: the spatial force the parent
    transmits to the joint's body, local frame, moment about the joint origin) must agree."""
    rng = np.random.default_rng(100 + seed)
    model = random_model(rng, n_moving=int(rng.integers(3, 9)), n_fixed=int(rng.integers(0, 4)),
                         prismatic_fraction=0.4, tree=seed % 4 != 0)
    gravity = rng.normal(size=3) * 5
    q, qd, qdd = random_states(rng, T_ORACLE, model.n_joints)
    pm, v_index = pinocchio_model(model)
    tau_pin, wrench_pin = pinocchio_rnea(pm, v_index, q, qd, qdd, gravity=gravity)
    tau, force, moment = rnea(model, q, qd, qdd, gravity=gravity)
    assert_close(tau, tau_pin, ORACLE_TOL, "tau: random trees")
    assert_close(force, wrench_pin[..., :3], ORACLE_TOL, "wrench: random trees (force)")
    assert_close(moment, wrench_pin[..., 3:], ORACLE_TOL, "wrench: random trees (moment)")

    # The public entry point: friction off is the same τ; friction on adds exactly the friction term.
    off = inverse_dynamics(model, q, qd, qdd, gravity=gravity, friction=False, wrenches=True)
    assert_close(off.tau, tau_pin, ORACLE_TOL)
    assert_close(off.joint_force, wrench_pin[..., :3], ORACLE_TOL)
    on = inverse_dynamics(model, q, qd, qdd, gravity=gravity, friction=True).tau
    # Friction is added to the rigid-body τ: the difference is the friction term to rounding of τ.
    np.testing.assert_allclose(on - off.tau, friction_reference(model, qd), rtol=0,
                               atol=1e-14 * (1 + np.abs(off.tau).max()))


@pytest.mark.parametrize("kind", list(KINDS.values()), ids=lambda k: k.name)
def test_every_joint_kind_against_pinocchio(pin, kind):
    """Trees of one joint kind only (each of its URDF types; fixed joints merged): τ, the joint
    reaction wrenches and the energies against Pinocchio. A kind added to rnecli.joints is compared
    here without a new test, and fails until tests/oracle.py maps it to a Pinocchio joint model."""
    for seed in range(3):
        rng = np.random.default_rng(600 + seed)
        model = random_model(rng, n_moving=int(rng.integers(2, 8)), n_fixed=int(rng.integers(0, 3)),
                             tree=seed != 0, types=kind.urdf_types)
        assert set(model.kinds) == {kind}
        gravity = rng.normal(size=3) * 5
        q, qd, qdd = random_states(rng, T_ORACLE, model.n_joints)
        pm, v_index = pinocchio_model(model)
        tau_pin, wrench_pin = pinocchio_rnea(pm, v_index, q, qd, qdd, gravity=gravity)
        tau, force, moment = rnea(model, q, qd, qdd, gravity=gravity)
        assert_close(tau, tau_pin, ORACLE_TOL, f"tau: {kind.name} trees")
        assert_close(force, wrench_pin[..., :3], ORACLE_TOL, f"wrench: {kind.name} trees (force)")
        assert_close(moment, wrench_pin[..., 3:], ORACLE_TOL, f"wrench: {kind.name} trees (moment)")
        kinetic, potential = energies(model, q, qd, gravity=gravity)
        data = pm.createData()
        pm.gravity.linear = np.asarray(gravity, float)
        for t in range(3):
            qp, vp = np.empty(model.n_joints), np.empty(model.n_joints)
            qp[v_index], vp[v_index] = q[t], qd[t]
            assert kinetic[t] == pytest.approx(pin.computeKineticEnergy(pm, data, qp, vp), rel=1e-12, abs=1e-12)
            assert potential[t] == pytest.approx(pin.computePotentialEnergy(pm, data, qp), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_random_mimic_against_pinocchio_virtual_work(pin, seed):
    """A mimic joint q_m = k·q_master + offset: τ_master = τ_master(indep.) + k·τ_m (virtual work),
    checked against Pinocchio with the mimic joint made independent."""
    rng = np.random.default_rng(200 + seed)
    model = random_model(rng, n_moving=6, n_fixed=1, mimic=True)
    assert model.dof == model.n_joints - 1
    q, qd, qdd = random_states(rng, T_ORACLE, model.dof)
    gravity = (0.0, 0.0, -9.81)
    q_full = expand_mimic(model, q)
    qd_full = expand_mimic(model, qd, derivative=True)
    qdd_full = expand_mimic(model, qdd, derivative=True)
    m = int(np.flatnonzero(model.mimic_master >= 0)[0])
    master, k, offset = model.mimic_master[m], model.mimic_multiplier[m], model.mimic_offset[m]
    np.testing.assert_array_equal(q_full[:, m], k * q_full[:, master] + offset)
    pm, v_index = pinocchio_model(model)
    tau_pin, wrench_pin = pinocchio_rnea(pm, v_index, q_full, qd_full, qdd_full, gravity=gravity)
    expected = tau_pin.copy()
    expected[:, master] += k * tau_pin[:, m]
    result = inverse_dynamics(model, q, qd, qdd, gravity=gravity, friction=False, wrenches=True)
    assert result.tau.shape == (T_ORACLE, model.dof)
    assert_close(result.tau, expected[:, model.independent], ORACLE_TOL, "tau: random mimic")
    assert_close(result.joint_force, wrench_pin[:, model.independent, :3], ORACLE_TOL)
    on = inverse_dynamics(model, q, qd, qdd, gravity=gravity).tau
    np.testing.assert_allclose(on - result.tau, friction_reference(model, qd_full), rtol=0,
                               atol=1e-13 * (1 + np.abs(result.tau).max()))


def test_armature_against_pinocchio(pin):
    """Armature (reflected rotor inertia) adds armature·q̈; Pinocchio 4's rnea adds model.armature·a."""
    rng = np.random.default_rng(7)
    model = random_model(rng, n_moving=6, n_fixed=2)
    model = model.replace(armature=rng.uniform(0.0, 2.0, size=model.n_joints))
    pm, v_index = pinocchio_model(model)
    armature = np.empty(model.n_joints)
    armature[v_index] = model.armature
    pm.armature = armature
    q, qd, qdd = random_states(rng, T_ORACLE, model.n_joints)
    tau_pin, _ = pinocchio_rnea(pm, v_index, q, qd, qdd)
    tau = inverse_dynamics(model, q, qd, qdd, friction=False).tau
    assert_close(tau, tau_pin, ORACLE_TOL, "tau: armature")


def test_external_wrenches_on_random_links_against_pinocchio(pin):
    """Loads on moving and on fixed-merged links: Pinocchio's fext is the force the environment
    applies ON the joint's body (local frame), i.e. minus ours moved to the body frame."""
    rng = np.random.default_rng(11)
    description = random_description(rng, n_moving=6, n_fixed=3)
    model = build_model(description)
    T = T_ORACLE
    q, qd, qdd = random_states(rng, T, model.n_joints)
    loads = []
    for link in ("base", *[spec.name for spec in description.links[1:]]):
        loads.append(ExternalWrench(link, rng.normal(size=(T, 3)) * 5, rng.normal(size=3)))
    pm, v_index = pinocchio_model(model)
    fext = [pin.StdVec_Force() for _ in range(T)]
    for t in range(T):
        total = [pin.Force.Zero() for _ in range(pm.njoints)]
        for load in loads:
            frame = model.frames[load.link]
            if frame.body < 0:
                continue  # carried by the base
            placement = pin.SE3(frame.rotation, frame.translation)
            f = placement.act(pin.Force(-np.atleast_2d(load.force)[t % len(np.atleast_2d(load.force))],
                                        -np.asarray(load.moment)))
            total[int(v_index[frame.body]) + 1] += f
        for f in total:
            fext[t].append(f)
    tau_pin, wrench_pin = pinocchio_rnea(pm, v_index, q, qd, qdd, fext=fext)
    result = inverse_dynamics(model, q, qd, qdd, external_wrenches=loads, friction=False, wrenches=True)
    assert_close(result.tau, tau_pin, ORACLE_TOL, "tau: external wrenches")
    assert_close(result.joint_force, wrench_pin[..., :3], ORACLE_TOL, "wrench: external wrenches")
    assert_close(result.joint_moment, wrench_pin[..., 3:], ORACLE_TOL, "wrench: external wrenches")


# ----- Pinocchio on every sample robot -------------------------------------------------------------


@pytest.mark.parametrize("path", sample_robots(".urdf", ".toml"), ids=lambda p: p.name)
def test_sample_robot_against_pinocchio_joint_by_joint(pin, path):
    """Every sample robot, our model rebuilt joint by joint in Pinocchio."""
    model = load_robot(path)
    rng = np.random.default_rng(len(model.joint_names))
    q, qd, qdd = random_states(rng, T_ORACLE, model.n_joints)
    pm, v_index = pinocchio_model(model)
    tau_pin, wrench_pin = pinocchio_rnea(pm, v_index, q, qd, qdd)
    tau, force, moment = rnea(model, q, qd, qdd)
    assert_close(tau, tau_pin, ORACLE_TOL, "tau: sample robots (joint by joint)")
    assert_close(force, wrench_pin[..., :3], ORACLE_TOL, "wrench: sample robots (joint by joint)")
    assert_close(moment, wrench_pin[..., 3:], ORACLE_TOL, "wrench: sample robots (joint by joint)")
    # Friction on: the difference is the friction term (URDF <dynamics>, DH damping/friction).
    independent = build_independent(model)
    on = inverse_dynamics(independent, q, qd, qdd).tau
    off = inverse_dynamics(independent, q, qd, qdd, friction=False).tau
    assert_close(off, tau_pin, ORACLE_TOL)
    np.testing.assert_allclose(on - off, friction_reference(independent, qd), rtol=0,
                               atol=1e-14 * (1 + np.abs(off).max()))


def _pin_urdf_rnea(pm, names, q, qd, qdd, fext=None):
    """Pinocchio's rnea sample by sample on a URDF model, joints mapped by name."""
    import pinocchio as pin

    data = pm.createData()
    index = pin_velocity_index(pm, names)
    tau = np.empty_like(qd)
    f = np.empty(qd.shape + (6,))
    for t in range(q.shape[0]):
        v = np.zeros(pm.nv)
        a = np.zeros(pm.nv)
        v[index], a[index] = qd[t], qdd[t]
        config = pin_configuration(pm, names, q[t])
        out = pin.rnea(pm, data, config, v, a) if fext is None else pin.rnea(pm, data, config, v, a, fext[t])
        tau[t] = out[index]
        for k, name in enumerate(names):
            force = data.f[pm.getJointId(name)]
            f[t, k, :3], f[t, k, 3:] = force.linear, force.angular
    return tau, f


@pytest.mark.parametrize("path", sample_robots(".urdf"), ids=lambda p: p.name)
def test_sample_urdf_against_pinocchio_urdf_parser(pin, path):
    """pin.buildModelFromUrdf reads the URDF independently of yourdfpy and merges fixed joints its
    own way: joint order may differ, so joints are mapped by name. A load on the deepest fixed
    link (the tool frame) checks our fixed-frame bookkeeping too."""
    model = load_robot(path)
    pm, _ = pinocchio_urdf(path)
    assert pm.nv == model.n_joints  # without mimic=True Pinocchio treats mimic joints as independent
    rng = np.random.default_rng(3)
    T = T_ORACLE
    q, qd, qdd = random_states(rng, T, model.n_joints)
    gravity = (0.3, -0.2, -9.81)
    pm.gravity.linear = np.array(gravity)
    names = model.joint_names
    fixed_links = [name for name, frame in model.frames.items() if frame.body >= 0 and name not in model.link_names]
    load_link = fixed_links[-1] if fixed_links else model.link_names[-1]
    force, moment = rng.normal(size=(T, 3)) * 10, rng.normal(size=(T, 3))
    frame = pm.frames[pm.getFrameId(load_link)]
    fext = []
    for t in range(T):
        forces = pin.StdVec_Force()
        for _ in range(pm.njoints):
            forces.append(pin.Force.Zero())
        forces[frame.parentJoint] = frame.placement.act(pin.Force(-force[t], -moment[t]))
        fext.append(forces)
    tau_pin, wrench_pin = _pin_urdf_rnea(pm, names, q, qd, qdd, fext)
    loads = [ExternalWrench(load_link, force, moment)]
    full = inverse_dynamics(build_independent(model), q, qd, qdd, gravity=gravity, external_wrenches=loads,
                            friction=False, wrenches=True)
    assert_close(full.tau, tau_pin, ORACLE_TOL, "tau: sample URDFs (pinocchio parser)")
    assert_close(full.joint_force, wrench_pin[..., :3], ORACLE_TOL, "wrench: sample URDFs (pinocchio parser)")
    assert_close(full.joint_moment, wrench_pin[..., 3:], ORACLE_TOL, "wrench: sample URDFs (pinocchio parser)")


def build_independent(model):
    """The same model with every mimic joint made independent."""
    n = model.n_joints
    return model.replace(mimic_master=np.full(n, -1), mimic_multiplier=np.ones(n), mimic_offset=np.zeros(n))


@pytest.mark.parametrize("path", [p for p in sample_robots(".urdf") if "mimic" in p.read_text()],
                         ids=lambda p: p.name)
def test_sample_mimic_against_pinocchio_mimic(pin, path):
    """Pinocchio 4's own mimic support (buildModelFromUrdf(..., mimic=True)): the outputs list the
    independent joints only, τ_master includes k·τ_mimic."""
    model = load_robot(path)
    assert model.dof < model.n_joints
    pm, _ = pinocchio_urdf(path, mimic=True)
    assert pm.nv == model.dof
    rng = np.random.default_rng(5)
    q, qd, qdd = random_states(rng, T_ORACLE, model.dof)
    names = model.independent_names
    data = pm.createData()
    index = pin_velocity_index(pm, names)
    tau_pin = np.empty_like(q)
    for t in range(T_ORACLE):
        v = np.zeros(pm.nv)
        a = np.zeros(pm.nv)
        v[index], a[index] = qd[t], qdd[t]
        tau_pin[t] = pin.rnea(pm, data, pin_configuration(pm, names, q[t]), v, a)[index]
    tau = inverse_dynamics(model, q, qd, qdd, friction=False).tau
    assert_close(tau, tau_pin, ORACLE_TOL, "tau: sample mimic (pinocchio mimic=True)")


# ----- physical identities -------------------------------------------------------------------------


def motion_parameters(rng, n):
    return rng.uniform(0.3, 1.2, n), rng.uniform(0.5, 2.5, n), rng.uniform(0, 6, n), rng.normal(size=n)


def smooth_motion(params, t):
    """q(t) = A sin(ω t + φ) + c per joint, with its exact q̇ and q̈."""
    A, w, phi, c = params
    arg = np.outer(t, w) + phi
    return A * np.sin(arg) + c, A * w * np.cos(arg), -A * w**2 * np.sin(arg)


@pytest.mark.parametrize("mimic", [False, True])
def test_power_balance(mimic):
    """d/dt (kinetic + potential energy) = Σ τ_i q̇_i with friction off (armature included: its
    rotor energy ½·armature·q̇² is part of the kinetic energy). dE/dt by the 5-point stencil with
    h = 1e-3 s: truncation h⁴/30·E⁽⁵⁾ ≲ 1e-10 and rounding ~1e-16·E/h ≲ 1e-11 for these motions."""
    rng = np.random.default_rng(21 + mimic)
    model = random_model(rng, n_moving=7, n_fixed=2, mimic=mimic)
    model = model.replace(armature=rng.uniform(0, 0.5, model.n_joints))
    gravity = (0.5, -1.0, -9.81)
    t = np.linspace(0.0, 3.0, 40)
    params = motion_parameters(rng, model.dof)
    q, qd, qdd = smooth_motion(params, t)
    tau = inverse_dynamics(model, q, qd, qdd, gravity=gravity, friction=False).tau
    power = (tau * qd).sum(axis=1)
    h = 1e-3
    E = {}
    for k in (-2, -1, 1, 2):
        qs, qds, _ = smooth_motion(params, t + k * h)
        kinetic, potential = energies(model, qs, qds, gravity=gravity)
        E[k] = kinetic + potential
    dE = (E[-2] - 8 * E[-1] + 8 * E[1] - E[2]) / (12 * h)
    assert np.abs(power).max() > 1.0  # not a vacuous balance
    assert np.max(np.abs(dE - power)) <= 1e-8 * (1 + np.abs(power).max())


def test_energies_against_pinocchio(pin):
    """The energies used by the power balance are themselves right (Pinocchio's kinetic and
    potential energy; Pinocchio's potential is also −Σ m gᵀ c, so no constant offset)."""
    rng = np.random.default_rng(4)
    model = random_model(rng, n_moving=6, n_fixed=2)
    pm, v_index = pinocchio_model(model)
    data = pm.createData()
    q, qd, _ = random_states(rng, 10, model.n_joints)
    kinetic, potential = energies(model, q, qd)
    for t in range(10):
        qp = np.empty(model.n_joints)
        vp = np.empty(model.n_joints)
        qp[v_index], vp[v_index] = q[t], qd[t]
        assert kinetic[t] == pytest.approx(pin.computeKineticEnergy(pm, data, qp, vp), rel=1e-12, abs=1e-12)
        assert potential[t] == pytest.approx(pin.computePotentialEnergy(pm, data, qp), rel=1e-12, abs=1e-12)


def _static_torque():
    """A random tree at rest at random positions, friction on: (model, gravity, q, τ)."""
    rng = np.random.default_rng(8)
    model = random_model(rng, n_moving=6, n_fixed=2)
    gravity = (0.0, 2.0, -9.81)
    q = rng.normal(size=(12, model.n_joints))
    zero = np.zeros_like(q)
    return model, gravity, q, inverse_dynamics(model, q, zero, zero, gravity=gravity).tau


def test_static_torque_is_gravity_torque():
    """Zero velocity and acceleration: τ = g(q) = ∂P/∂q (the potential energy's gradient, by the
    5-point stencil, h = 1e-4: error ~1e-13), and Coulomb friction contributes nothing since
    sign(0) = 0."""
    model, gravity, q, tau = _static_torque()
    zero = np.zeros_like(q)
    h = 1e-4
    grad = np.empty_like(q)
    for j in range(model.n_joints):
        step = np.zeros(model.n_joints)
        step[j] = h
        P = {k: energies(model, q + k * step, zero, gravity=gravity)[1] for k in (-2, -1, 1, 2)}
        grad[:, j] = (P[-2] - 8 * P[-1] + 8 * P[1] - P[2]) / (12 * h)
    np.testing.assert_allclose(tau, grad, rtol=0, atol=1e-9 * (1 + np.abs(tau).max()))


def test_static_torque_is_pinocchio_generalised_gravity(pin):
    """The same static τ is Pinocchio's generalised gravity."""
    model, gravity, q, tau = _static_torque()
    pm, v_index = pinocchio_model(model)
    pm.gravity.linear = np.array(gravity)
    data = pm.createData()
    for t in range(q.shape[0]):
        qp = np.empty(model.n_joints)
        qp[v_index] = q[t]
        assert_close(tau[t], pin.computeGeneralizedGravity(pm, data, qp)[v_index], ORACLE_TOL, "tau: gravity")


def _spatial_about_origin(mass, com, inertia):
    """6×6 spatial inertia about the frame origin (angular rows first): the test's own merging
    arithmetic, independent of model.combine_inertias."""
    c = np.asarray(com, float)
    cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    return np.block([[inertia + mass * cx @ cx.T, mass * cx], [mass * cx.T, mass * np.eye(3)]])


def _from_spatial(M):
    mass = M[3, 3]
    cx = M[:3, 3:] / mass
    com = np.array([cx[2, 1], cx[0, 2], cx[1, 0]])
    return mass, com, M[:3, :3] - mass * cx @ cx.T


def merge_fixed_by_hand(description):
    """The same robot with every fixed joint removed: the child's inertia is added to the parent
    (spatial inertias moved by X = (R, p) and summed), and the child's joints are re-attached to the
    parent with their origins composed."""
    links = {link.name: link for link in description.links}
    joints = list(description.joints)
    while any(j.kind == "fixed" for j in joints):
        fixed = next(j for j in joints if j.kind == "fixed")
        R, p = np.asarray(fixed.origin_rotation), np.asarray(fixed.origin_translation, float)
        child, parent = links.pop(fixed.child), links[fixed.parent]
        I_child = np.zeros((3, 3)) if child.inertia is None else np.asarray(child.inertia)
        c_com = R @ np.asarray(child.com, float) + p
        total = (_spatial_about_origin(parent.mass, parent.com, np.zeros((3, 3)) if parent.inertia is None
                                       else np.asarray(parent.inertia))
                 + _spatial_about_origin(child.mass, c_com, R @ I_child @ R.T))
        mass, com, inertia = _from_spatial(total)
        links[parent.name] = LinkSpec(parent.name, mass, com, inertia)
        rest = []
        for j in joints:
            if j is fixed:
                continue
            if j.parent == child.name:
                j = JointSpec(**{**j.__dict__, "parent": parent.name,
                                 "origin_rotation": R @ np.asarray(j.origin_rotation),
                                 "origin_translation": R @ np.asarray(j.origin_translation, float) + p})
            rest.append(j)
        joints = rest
    return RobotDescription(description.name, list(links.values()), joints, description.source)


@pytest.mark.parametrize("seed", range(4))
def test_fixed_joint_changes_nothing_versus_merged_link(seed):
    """A fixed joint between two links gives the same τ and wrenches as one merged link."""
    rng = np.random.default_rng(300 + seed)
    description = random_description(rng, n_moving=5, n_fixed=3)
    merged = merge_fixed_by_hand(description)
    assert not any(j.kind == "fixed" for j in merged.joints)
    a, b = build_model(description), build_model(merged)
    assert a.joint_names == b.joint_names
    q, qd, qdd = random_states(rng, 50, a.n_joints)
    ra = inverse_dynamics(a, q, qd, qdd, wrenches=True)
    rb = inverse_dynamics(b, q, qd, qdd, wrenches=True)
    assert_close(ra.tau, rb.tau, 1e-12)
    assert_close(ra.joint_force, rb.joint_force, 1e-12)
    assert_close(ra.joint_moment, rb.joint_moment, 1e-12)


def test_wrench_on_fixed_link_equals_wrench_moved_to_body():
    """A load on a link fixed to a body equals the same load moved to the body frame by hand:
    f_b = R f, n_b = R n + p × R f."""
    rng = np.random.default_rng(12)
    links = [LinkSpec("base"), LinkSpec("a", 2.0, (0.1, 0, 0), np.diag([0.1, 0.2, 0.15])), LinkSpec("tool")]
    R, p = random_rotation(rng), rng.normal(size=3)
    joints = [JointSpec("j", "revolute", "base", "a", axis=(0.3, 0.4, 0.5)),
              JointSpec("tool_joint", "fixed", "a", "tool", origin_rotation=R, origin_translation=p)]
    model = build_model(RobotDescription("x", links, joints))
    f, n = rng.normal(size=3), rng.normal(size=3)
    q, qd, qdd = random_states(rng, 20, 1)
    on_tool = inverse_dynamics(model, q, qd, qdd, external_wrenches=[ExternalWrench("tool", f, n)]).tau
    moved = inverse_dynamics(model, q, qd, qdd,
                             external_wrenches=[ExternalWrench("a", R @ f, R @ n + np.cross(p, R @ f))]).tau
    assert_close(on_tool, moved, 1e-13)
    # A load on the base changes nothing.
    base = inverse_dynamics(model, q, qd, qdd, external_wrenches=[ExternalWrench("base", f, n)]).tau
    np.testing.assert_array_equal(base, inverse_dynamics(model, q, qd, qdd).tau)


def test_friction_torque_sign_of_zero_is_zero():
    model = planar_arm()
    qd = np.array([[0.0, -0.0], [1.0, -2.0]])
    np.testing.assert_array_equal(friction_torque(model, qd), [[0.0, 0.0], [0.3 + 0.4, -1.4 - 0.15]])
