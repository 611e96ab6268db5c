"""Test helpers: random robot models, and the same model built in Pinocchio (the independent oracle)."""

from __future__ import annotations

import numpy as np

from rnecli.model import JointSpec, LinkSpec, RobotDescription, build_model


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def random_inertia(rng, mass):
    """A physically consistent inertia about the CoM: principal moments from a random box, rotated."""
    sides = rng.uniform(0.05, 0.6, size=3)
    principal = mass / 12.0 * np.array([sides[1] ** 2 + sides[2] ** 2, sides[0] ** 2 + sides[2] ** 2,
                                        sides[0] ** 2 + sides[1] ** 2])
    R = random_rotation(rng)
    return R @ np.diag(principal) @ R.T


def random_description(rng, n_moving=7, n_fixed=2, prismatic_fraction=0.3, tree=True, mimic=False, types=None):
    """A random fixed-base tree: random axes, placements, inertias; revolute/prismatic mixed, some fixed joints.

    ``types``: the URDF types to draw the moving joints from (uniformly; e.g. one joint kind's
    ``urdf_types``) instead of the revolute/continuous/prismatic mix of ``prismatic_fraction``."""
    links = [LinkSpec("base", mass=1.0, com=rng.normal(size=3) * 0.1, inertia=random_inertia(rng, 1.0))]
    joints = []
    kinds = []
    for k in range(n_moving + n_fixed):
        if k < n_fixed:
            kinds.append("fixed")
        elif types is not None:
            kinds.append(str(rng.choice(list(types))))
        else:
            kinds.append("prismatic" if rng.random() < prismatic_fraction else
                         ("revolute" if rng.random() < 0.8 else "continuous"))
    rng.shuffle(kinds)
    for k, kind in enumerate(kinds):
        parent = links[rng.integers(0, len(links))].name if tree else links[-1].name
        name = f"link{k + 1}"
        mass = float(rng.uniform(0.2, 5.0))
        links.append(LinkSpec(name, mass=mass, com=rng.normal(size=3) * 0.1, inertia=random_inertia(rng, mass)))
        axis = rng.normal(size=3)
        joints.append(JointSpec(
            name=f"joint{k + 1}", kind=kind, parent=parent, child=name,
            origin_rotation=random_rotation(rng), origin_translation=rng.normal(size=3) * 0.3,
            axis=axis / np.linalg.norm(axis),
            damping=float(rng.uniform(0, 1)), friction=float(rng.uniform(0, 1)),
            armature=0.0,
        ))
    if mimic:
        moving = [j for j in joints if j.kind != "fixed"]
        follower, master = moving[-1], moving[0]
        follower.mimic = (master.name, float(rng.uniform(-2, 2)), float(rng.uniform(-0.5, 0.5)))
        follower.kind = master.kind if master.kind != "continuous" else "revolute"  # a mimic joint has limits
    return RobotDescription("random", links, joints, "random")


def random_model(rng, **kwargs):
    return build_model(random_description(rng, **kwargs))


#: Pinocchio's joint model for each joint kind of rnecli.joints.KINDS, from the joint's axis. A kind
#: without an entry here fails every Pinocchio comparison until it is given one.
PINOCCHIO_JOINTS = {
    "revolute": lambda pin, axis: pin.JointModelRevoluteUnaligned(axis),
    "prismatic": lambda pin, axis: pin.JointModelPrismaticUnaligned(axis),
    "free_flyer": lambda pin, axis: pin.JointModelFreeFlyer(),  # a floating base (test_floating_base.py)
}


def pinocchio_joint(pin, kind, axis):
    try:
        make = PINOCCHIO_JOINTS[kind.name]
    except KeyError:
        raise KeyError(f"joint kind '{kind.name}' has no Pinocchio counterpart: add it to "
                       "tests/oracle.py PINOCCHIO_JOINTS") from None
    return make(pin, axis)


def pinocchio_model(model):
    """Our RobotModel built joint by joint in Pinocchio (mimic joints as independent joints).

    Returns (pin_model, v_index): v_index[i] is the velocity index of our joint i.
    """
    import pinocchio as pin

    pm = pin.Model()
    joint_id = {}
    kinds = model.kinds
    for i in model.forward_order:
        parent = 0 if model.parent[i] < 0 else joint_id[model.parent[i]]
        jm = pinocchio_joint(pin, kinds[i], model.axis[i])
        placement = pin.SE3(model.joint_rotation[i], model.joint_translation[i])
        jid = pm.addJoint(parent, jm, placement, model.joint_names[i])
        pm.appendBodyToJoint(jid, pin.Inertia(model.mass[i], model.com[i], model.inertia[i]), pin.SE3.Identity())
        joint_id[i] = jid
    v_index = np.array([pm.joints[joint_id[i]].idx_v for i in range(model.n_joints)])
    return pm, v_index


def pinocchio_rnea(pm, v_index, q_full, qd_full, qdd_full, gravity=(0, 0, -9.81), fext=None):
    """Pinocchio's RNEA sample by sample; returns tau (T, n) and joint wrenches (T, n, 6) in our joint order."""
    import pinocchio as pin

    data = pm.createData()
    pm.gravity.linear = np.asarray(gravity, float)
    T, n = q_full.shape
    tau = np.empty((T, n))
    wrench = np.empty((T, n, 6))
    for t in range(T):
        q, v, a = np.empty(n), np.empty(n), np.empty(n)
        q[v_index], v[v_index], a[v_index] = q_full[t], qd_full[t], qdd_full[t]
        if fext is None:
            out = pin.rnea(pm, data, q, v, a)
        else:
            out = pin.rnea(pm, data, q, v, a, fext[t])
        tau[t] = out[v_index]
        for i in range(n):
            f = data.f[int(v_index[i]) + 1]
            wrench[t, i, :3] = f.linear
            wrench[t, i, 3:] = f.angular
    return tau, wrench


# ----- Pinocchio's own URDF parser as the oracle -----------------------------------------------


def pinocchio_urdf(path, mimic=False):
    """``pin.buildModelFromUrdf(path)``: Pinocchio's independent reading of the URDF (its own
    fixed-joint merging and inertial frames). Returns (pin_model, data)."""
    import pinocchio as pin

    pm = pin.buildModelFromUrdf(str(path), mimic=mimic) if mimic else pin.buildModelFromUrdf(str(path))
    return pm, pm.createData()


def pin_configuration(pm, names, q):
    """Pinocchio q vector (nq,) from joint positions ``q`` (len(names),) given by joint name;
    continuous joints (nq = 2) are stored as (cos q, sin q). Joints absent from ``names`` (mimic
    joints of a mimic=True model, nq = 0) need no entry."""
    out = np.zeros(pm.nq)
    for name, value in zip(names, q):
        joint = pm.joints[pm.getJointId(name)]
        if joint.nq == 2:
            out[joint.idx_q:joint.idx_q + 2] = np.cos(value), np.sin(value)
        elif joint.nq == 1:
            out[joint.idx_q] = value
    return out


def pin_velocity_index(pm, names):
    """Velocity index in Pinocchio of each joint in ``names``."""
    return np.array([pm.joints[pm.getJointId(name)].idx_v for name in names])


# ----- deviation bookkeeping: the figures the test report prints --------------------------------

DEVIATIONS: dict[str, float] = {}


def record(kind: str, ours, reference) -> float:
    """Record max |ours − reference| / (1 + |reference|) under ``kind`` (printed at the end of the
    run by conftest.py) and return it."""
    ours = np.asarray(ours, float)
    reference = np.asarray(reference, float)
    value = float(np.max(np.abs(ours - reference) / (1.0 + np.abs(reference)))) if ours.size else 0.0
    DEVIATIONS[kind] = max(DEVIATIONS.get(kind, 0.0), value)
    return value
