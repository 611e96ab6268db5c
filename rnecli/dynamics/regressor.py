"""The joint-torque regressor: τ = Y(q, q̇, q̈) θ, batched over time (plain numpy).

The Newton–Euler recursion is linear in each body's ten standard inertial parameters

    θ_b = (m, m·c_x, m·c_y, m·c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)      (R.1)

(Pinocchio's order: mass, first moment of mass h = m·c, and the inertia *about the body origin*, all
in body frame b — the child link frame of the joint that moves body b, fixed links merged in). This
module evaluates the coefficients of that linear map directly, with the same forward recursion as
the kernel ((3.13), (3.14), (3.18)) and the body wrench about its origin written linearly in θ_b
(R.2)–(R.4) of ``docs/method.md``; each body's wrench reaches every joint on its path to the base
(R.5). Friction is linear too: per moving joint, the viscous column q̇ and the Coulomb column
sign(q̇) (R.6). Mimic joints: the columns of all moving joints are reduced onto the independent
joints by virtual work, exactly as τ is (:func:`rnecli.dynamics.mimic.reduce_mimic`).

Not in Y: the armature term armature·q̈ and external loads, which are known, not identified; see
:func:`known_torque`. So with the model's own θ (:func:`model_parameters`),
``Y θ + known_torque = inverse_dynamics(...)`` to rounding.

Arrays: q, q̇, q̈ (T, dof) of the independent joints; Y (T, dof, P) with P = 10·n (+ 2·n friction
columns). SI units, radians; gravity (3,) m/s² in the base frame.
"""

from __future__ import annotations

import numpy as np

from ..defaults import GRAVITY
from ..model import RobotModel
from .kinematics import cross_rows, mat_t_vec
from .mimic import expand_mimic, reduce_mimic

#: Names of a body's ten inertial parameters, in the order of (R.1).
INERTIAL_NAMES = ("m", "mcx", "mcy", "mcz", "ixx", "ixy", "iyy", "ixz", "iyz", "izz")
#: Names of a joint's friction parameters, in column order.
FRICTION_NAMES = ("damping", "friction")


def parameter_names(model: RobotModel, friction: bool = True) -> tuple[str, ...]:
    """``link.param`` for every body (its moving joint's child link), then ``joint.damping``,
    ``joint.friction`` for every moving joint: the columns of :func:`regressor`."""
    names = [f"{link}.{p}" for link in model.link_names for p in INERTIAL_NAMES]
    if friction:
        names += [f"{joint}.{p}" for p in FRICTION_NAMES for joint in model.joint_names]
    return tuple(names)


def body_parameters(mass, com, inertia_com) -> np.ndarray:
    """(…, 10): (R.1) from mass (…,), CoM (…, 3) and inertia about the CoM (…, 3, 3), parallel axes:
    I_o = I_c + m (|c|² 1 − c cᵀ)."""
    mass = np.asarray(mass, float)
    com = np.asarray(com, float)
    inertia = np.asarray(inertia_com, float)
    c2 = (com * com).sum(axis=-1)
    io = inertia + mass[..., None, None] * (c2[..., None, None] * np.eye(3) - com[..., :, None] * com[..., None, :])
    h = mass[..., None] * com
    return np.concatenate([mass[..., None], h, io[..., 0, 0, None], io[..., 0, 1, None], io[..., 1, 1, None],
                           io[..., 0, 2, None], io[..., 1, 2, None], io[..., 2, 2, None]], axis=-1)


def inertial_from_parameters(theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mass (…,), CoM (…, 3), inertia about the CoM (…, 3, 3)) from (…, 10) parameters (R.1); the
    CoM of a body without mass is 0."""
    theta = np.asarray(theta, float)
    m = theta[..., 0]
    h = theta[..., 1:4]
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(m[..., None] != 0.0, h / np.where(m == 0.0, 1.0, m)[..., None], 0.0)
    xx, xy, yy, xz, yz, zz = (theta[..., k] for k in range(4, 10))
    io = np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2)
    c2 = (c * c).sum(axis=-1)
    ic = io - m[..., None, None] * (c2[..., None, None] * np.eye(3) - c[..., :, None] * c[..., None, :])
    return m, c, ic


def model_parameters(model: RobotModel, friction: bool = True) -> np.ndarray:
    """θ (P,) of the model as its file states it: (R.1) per body, then damping and Coulomb friction
    per moving joint, in the column order of :func:`regressor`."""
    parts = [body_parameters(model.mass, model.com, model.inertia).ravel()]
    if friction:
        parts += [model.damping, model.friction]
    return np.concatenate(parts)


def _linear_inertia(w: np.ndarray) -> np.ndarray:
    """(T, 3, 6) L(w) with I w = L(w) (I_xx, I_xy, I_yy, I_xz, I_yz, I_zz) (R.3)."""
    T = w.shape[0]
    out = np.zeros((T, 3, 6))
    out[:, 0, 0] = w[:, 0]
    out[:, 0, 1] = w[:, 1]
    out[:, 0, 3] = w[:, 2]
    out[:, 1, 1] = w[:, 0]
    out[:, 1, 2] = w[:, 1]
    out[:, 1, 4] = w[:, 2]
    out[:, 2, 3] = w[:, 0]
    out[:, 2, 4] = w[:, 1]
    out[:, 2, 5] = w[:, 2]
    return out


def _skew_rows(v: np.ndarray) -> np.ndarray:
    """(T, 3, 3) [v]× for (T, 3) v."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def body_wrench_regressor(w: np.ndarray, wd: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """(T, 6, 10): the body's wrench about its origin, force rows first, as a linear map of (R.1),
    from its angular velocity ``w``, angular acceleration ``wd`` and origin acceleration ``acc``
    (gravity included), all (T, 3) in body coordinates:

        f = m·a + ω̇ × h + ω × (ω × h),   n = I_o ω̇ + ω × (I_o ω) + h × a      (R.2)
    """
    T = w.shape[0]
    A = np.zeros((T, 6, 10))
    A[:, 0:3, 0] = acc  # f ∋ m a
    Sw = _skew_rows(w)
    A[:, 0:3, 1:4] = _skew_rows(wd) + Sw @ Sw  # f ∋ (ω̇× + ω×ω×) h
    A[:, 3:6, 1:4] = -_skew_rows(acc)  # n ∋ h × a = −a × h
    A[:, 3:6, 4:10] = _linear_inertia(wd) + Sw @ _linear_inertia(w)  # (R.3)
    return A


_MOMENT_FIRST = np.array([3, 4, 5, 0, 1, 2])


def _cross_rows_b(a: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(T, k, 3) a × p for (T, k, 3) a and (T, 3) p."""
    out = np.empty_like(a)
    p0, p1, p2 = p[:, 0, None], p[:, 1, None], p[:, 2, None]
    out[..., 0] = a[..., 1] * p2 - a[..., 2] * p1
    out[..., 1] = a[..., 2] * p0 - a[..., 0] * p2
    out[..., 2] = a[..., 0] * p1 - a[..., 1] * p0
    return out


def body_kinematics(model: RobotModel, q_full, qd_full, qdd_full, gravity=GRAVITY):
    """Every body's ω, ω̇ and origin acceleration (gravity as the base's upward acceleration), (T, n, 3)
    each in body coordinates, by the forward recursion (3.13), (3.14), (3.18) with each joint's motion
    subspace S = (s_ω, s_v) (:meth:`rnecli.joints.JointKind.motion_subspace`):

        ω = Rᵀω_p + s_ω q̇,   ω̇ = Rᵀω̇_p + s_ω q̈ + (Rᵀω_p) × s_ω q̇,
        a = Rᵀ(a_p + ω̇_p × p + ω_p × (ω_p × p)) + s_v q̈ + 2 (Rᵀω_p) × s_v q̇      (R.4)

    Also returns each body's pose in its parent, rotation (T, n, 3, 3) and translation (T, n, 3)."""
    q_full = np.asarray(q_full, float)
    T, n = q_full.shape
    g = np.asarray(gravity, float)
    w = np.empty((T, n, 3))
    wd = np.empty((T, n, 3))
    acc = np.empty((T, n, 3))
    rotation = np.empty((T, n, 3, 3))
    translation = np.empty((T, n, 3))
    kinds = model.kinds
    for i in model.forward_order:
        kind = kinds[i]
        R, p = kind.placement(model.joint_rotation[i], model.joint_translation[i], model.axis[i], q_full[:, i])
        rotation[:, i] = R
        translation[:, i] = p
        R = rotation[:, i]
        p = translation[:, i]
        S = kind.motion_subspace(model.axis[i])[:, 0]
        s_w, s_v = S[:3], S[3:]
        parent = model.parent[i]
        qd = qd_full[:, i, None]
        qdd = qdd_full[:, i, None]
        if parent < 0:  # base: ω_0 = ω̇_0 = 0, v̇_0 = −g
            w_in = np.zeros((T, 3))
            wd_in = np.zeros((T, 3))
            a_in = mat_t_vec(R, np.broadcast_to(-g, (T, 3)))
        else:
            w_p, wd_p = w[:, parent], wd[:, parent]
            w_in = mat_t_vec(R, w_p)
            wd_in = mat_t_vec(R, wd_p)
            a_in = mat_t_vec(R, acc[:, parent] + cross_rows(wd_p, p) + cross_rows(w_p, cross_rows(w_p, p)))
        w[:, i] = w_in + s_w * qd
        wd[:, i] = wd_in + s_w * qdd + cross_rows(w_in, s_w * qd)
        acc[:, i] = a_in + s_v * qdd + 2.0 * cross_rows(w_in, s_v * qd)
    return w, wd, acc, rotation, translation


def regressor_full(model: RobotModel, q_full, qd_full, qdd_full, *, gravity=GRAVITY, friction: bool = True
                   ) -> np.ndarray:
    """Y (T, n, P) on all moving joints (mimic joints as if independent), P = 10 n (+ 2 n friction)."""
    q_full = np.asarray(q_full, float)
    qd_full = np.asarray(qd_full, float)
    qdd_full = np.asarray(qdd_full, float)
    T, n = q_full.shape
    w, wd, acc, rotation, translation = body_kinematics(model, q_full, qd_full, qdd_full, gravity)
    P = 10 * n + (2 * n if friction else 0)
    Y = np.zeros((T, n, P))
    kinds = model.kinds
    # (R.5) by duality: τ_i ∋ (power of body j's wrench along joint i's motion), which is the same in any
    # frame. Rather than carrying each body's (6 × 10) wrench map up to every ancestor, carry each
    # ancestor's motion subspace S_i (a 6-vector) down to body j: ω ← Rᵀω, v ← Rᵀ(v + ω × p).
    motion: dict[int, tuple[list[int], np.ndarray]] = {}
    for j in model.forward_order:
        s = kinds[j].motion_subspace(model.axis[j])[:, 0]
        parent = model.parent[j]
        if parent < 0:
            chain, M = [j], np.broadcast_to(s, (T, 1, 6))
        else:
            up, Mp = motion[parent]
            R, p = rotation[:, j], translation[:, j]
            k = len(up)
            M = np.empty((T, k + 1, 6))
            w_p, v_p = Mp[:, :, :3], Mp[:, :, 3:]
            # rows are vectors: (Rᵀ x)ᵀ = xᵀ R, one batched product per body (small ones in numpy's
            # matmul are far faster than broadcasting over axes of length 3)
            M[:, :k, :3] = w_p @ R
            M[:, :k, 3:] = (v_p + _cross_rows_b(w_p, p)) @ R
            M[:, k] = s
            chain = up + [j]
        motion[j] = (chain, M)
        A = body_wrench_regressor(w[:, j], wd[:, j], acc[:, j])  # rows f (0:3), n (3:6), body j's frame
        # τ = ωᵀ n + vᵀ f: the wrench map's rows taken moment first, to match (ω, v)
        Y[:, chain, 10 * j:10 * j + 10] = M @ A[:, _MOMENT_FIRST]
    if friction:
        idx = np.arange(n)
        Y[:, idx, 10 * n + idx] = qd_full  # (R.6) viscous b q̇
        Y[:, idx, 11 * n + idx] = np.sign(qd_full)  # Coulomb c sign(q̇)
    return Y


def regressor(model: RobotModel, q, qd, qdd, *, gravity=GRAVITY, friction: bool = True) -> np.ndarray:
    """The joint-torque regressor Y (T, dof, P) of the independent joints at (T, dof) q, q̇, q̈:
    τ = Y θ + :func:`known_torque`, θ in the order of :func:`parameter_names` ((R.1) per body, then
    damping and Coulomb friction per moving joint). Mimic joints: expanded, and Y's rows reduced
    onto their masters by virtual work, τ_master += k τ_mimic."""
    q_full = expand_mimic(model, q)
    qd_full = expand_mimic(model, qd, derivative=True)
    qdd_full = expand_mimic(model, qdd, derivative=True)
    Y = regressor_full(model, q_full, qd_full, qdd_full, gravity=gravity, friction=friction)
    return reduce_mimic(model, Y)  # (T, n, P): the rows reduced as torques are, parameter by parameter


def known_torque(model: RobotModel, qdd) -> np.ndarray:
    """(T, dof) the torque that is in the model but not in Y: armature·q̈ (reduced onto masters)."""
    qdd_full = expand_mimic(model, qdd, derivative=True)
    return reduce_mimic(model, model.armature * qdd_full)


__all__ = ["FRICTION_NAMES", "INERTIAL_NAMES", "body_kinematics", "body_parameters", "body_wrench_regressor",
           "inertial_from_parameters", "known_torque", "model_parameters", "parameter_names", "regressor",
           "regressor_full"]
