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


# ---- the time-last evaluation (the hot path) ----------------------------------------------------------
#
# Every per-sample quantity is stored with time last, (…, 3, T): one numpy operation then works on whole
# contiguous rows of T samples, where the (T, 3, 3) layout spends its time in tiny matrix products. The
# rows of Y come out as (joint, parameter, T), so that the normal equations of a joint are one BLAS product
# of its rows with themselves (see :mod:`rnecli.identify`).


def _rt(R: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Rᵀ v for R (3, 3, T) and v (…, 3, T), into ``out`` (not ``v``) if given."""
    if out is None:
        out = np.empty(np.broadcast_shapes(v.shape, R.shape[1:]))
    for b in range(3):
        o = out[..., b, :]
        np.multiply(R[0, b], v[..., 0, :], out=o)
        o += R[1, b] * v[..., 1, :]
        o += R[2, b] * v[..., 2, :]
    return out


def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """a × b along axis −2 of (…, 3, T) arrays (broadcasting), into ``out`` (neither a nor b) if given."""
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        o = out[..., k, :]
        np.multiply(a[..., i, :], b[..., j, :], out=o)
        o -= a[..., j, :] * b[..., i, :]
    return out


def _dot(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """a · b along axis −2 of (…, 3, T) arrays."""
    out = np.multiply(a[..., 0, :], b[..., 0, :], out=out)
    out += a[..., 1, :] * b[..., 1, :]
    out += a[..., 2, :] * b[..., 2, :]
    return out


#: uᵀ I v = Σ_ab I_ab u_a v_b for symmetric I: per inertia parameter of (R.1), its (a, b) terms
_INERTIA_TERMS = (((0, 0),), ((0, 1), (1, 0)), ((1, 1),), ((0, 2), (2, 0)), ((1, 2), (2, 1)), ((2, 2),))


def _body_columns(s_w: np.ndarray, s_v: np.ndarray, w: np.ndarray, wd: np.ndarray, a: np.ndarray,
                  out: np.ndarray) -> None:
    """Into ``out`` (K, 10, T): the ten columns of one body in the rows of K joints whose motion subspaces,
    in the body's coordinates, are ``s_w``, ``s_v`` (K, 3, T); the body's ω, ω̇ and origin acceleration
    ``w``, ``wd``, ``a`` (3, T). Each parameter's coefficient in sᵀ(f, n) of (R.2), written out (R.9)."""
    _dot(s_v, a, out=out[:, 0])  # m: s_v · a
    # h: s_v·(ω̇ × h) + s_v·(ω × (ω × h)) + s_ω·(h × a) = h · (s_v × ω̇ + ω × (ω × s_v) + a × s_ω),
    # with ω × (ω × s) = ω (ω·s) − s |ω|²
    h = out[:, 1:4]
    _cross(s_v, wd, out=h)
    h += _cross(a, s_w)
    h += w * _dot(w, s_v)[:, None]
    h -= s_v * _dot(w, w)
    # I_o: s_ωᵀ (I ω̇ + ω × I ω) = s_ωᵀ I ω̇ + (s_ω × ω)ᵀ I ω
    pairs = ((s_w, wd), (_cross(s_w, w), w))
    for k, terms in enumerate(_INERTIA_TERMS):
        o = out[:, 4 + k]
        first = True
        for u, v in pairs:
            for i, j in terms:
                if first:
                    np.multiply(u[:, i], v[j], out=o)
                    first = False
                else:
                    o += u[:, i] * v[j]


def regressor_rows_full(model: RobotModel, q_full, qd_full, qdd_full, *, gravity=GRAVITY, friction: bool = True,
                        out: np.ndarray | None = None) -> np.ndarray:
    """Y on all moving joints, time last: (n, P, T), P = 10 n (+ 2 n friction), from (T, n) q, q̇, q̈.
    ``out``: an (n, P, T) buffer to fill, zeros or this function's result for the same model (only the
    entries that are not structurally zero are written: a block loop need not clear it each time)."""
    q_full = np.asarray(q_full, float)
    T, n = q_full.shape
    qd = np.ascontiguousarray(np.asarray(qd_full, float).T)  # (n, T)
    qdd = np.ascontiguousarray(np.asarray(qdd_full, float).T)
    g = np.asarray(gravity, float)
    P = 10 * n + (2 * n if friction else 0)
    Y = np.zeros((n, P, T)) if out is None else out
    kinds = model.kinds
    w_all = np.empty((n, 3, T))
    wd_all = np.empty((n, 3, T))
    a_all = np.empty((n, 3, T))
    motion: dict[int, tuple[list[int], np.ndarray, np.ndarray]] = {}
    for i in model.forward_order:
        kind = kinds[i]
        R, p = kind.placement(model.joint_rotation[i], model.joint_translation[i], model.axis[i], q_full[:, i])
        R = np.ascontiguousarray(np.broadcast_to(R, (T, 3, 3)).transpose(1, 2, 0))  # (3, 3, T)
        p = np.ascontiguousarray(np.broadcast_to(p, (T, 3)).T)  # (3, T)
        S = kind.motion_subspace(model.axis[i])[:, 0]
        s_w, s_v = S[:3, None], S[3:, None]
        parent = model.parent[i]
        # (R.4), time last
        if parent < 0:  # base: ω_0 = ω̇_0 = 0, v̇_0 = −g
            w_in = np.zeros((3, T))
            wd_in = np.zeros((3, T))
            a_in = _rt(R, np.broadcast_to(-g[:, None], (3, T)))
        else:
            w_p, wd_p = w_all[parent], wd_all[parent]
            w_in = _rt(R, w_p)
            wd_in = _rt(R, wd_p)
            a_in = _rt(R, a_all[parent] + _cross(wd_p, p) + _cross(w_p, _cross(w_p, p)))
        w_all[i] = w_in + s_w * qd[i]
        wd_all[i] = wd_in + s_w * qdd[i] + _cross(w_in, s_w * qd[i])
        a_all[i] = a_in + s_v * qdd[i] + 2.0 * _cross(w_in, s_v * qd[i])
        # (R.5) by duality: each ancestor's motion subspace carried down to body i's coordinates,
        # ω ← Rᵀω, v ← Rᵀ(v + ω × p), so that its row of Y is a dot product in body i's frame
        if parent < 0:
            chain = [i]
            M_w = np.broadcast_to(s_w, (1, 3, T))
            M_v = np.broadcast_to(s_v, (1, 3, T))
        else:
            up, Mw_p, Mv_p = motion[parent]
            k = len(up)
            M_w = np.empty((k + 1, 3, T))
            M_v = np.empty((k + 1, 3, T))
            M_w[:k] = _rt(R, Mw_p)
            M_v[:k] = _rt(R, Mv_p + _cross(Mw_p, p))
            M_w[k] = s_w
            M_v[k] = s_v
            chain = up + [i]
        motion[i] = (chain, M_w, M_v)
        rows = np.asarray(chain)
        if rows[-1] - rows[0] + 1 == rows.size and np.all(np.diff(rows) == 1):  # a chain: write in place
            _body_columns(M_w, M_v, w_all[i], wd_all[i], a_all[i], Y[rows[0]:rows[-1] + 1, 10 * i:10 * i + 10])
        else:
            columns = np.empty((rows.size, 10, T))
            _body_columns(M_w, M_v, w_all[i], wd_all[i], a_all[i], columns)
            Y[rows, 10 * i:10 * i + 10] = columns
    if friction:
        idx = np.arange(n)
        Y[idx, 10 * n + idx] = qd  # (R.6) viscous b q̇
        Y[idx, 11 * n + idx] = np.sign(qd)  # Coulomb c sign(q̇)
    return Y


def regressor_rows(model: RobotModel, q, qd, qdd, *, gravity=GRAVITY, friction: bool = True,
                   out: np.ndarray | None = None) -> np.ndarray:
    """The regressor of the independent joints, time last: (dof, P, T) (:func:`regressor` transposed; the
    layout :mod:`rnecli.identify` accumulates from). ``out``: see :func:`regressor_rows_full`."""
    q_full = expand_mimic(model, q)
    qd_full = expand_mimic(model, qd, derivative=True)
    qdd_full = expand_mimic(model, qdd, derivative=True)
    Y = regressor_rows_full(model, q_full, qd_full, qdd_full, gravity=gravity, friction=friction, out=out)
    if model.independent.size == model.n_joints:
        return Y
    # reduce_mimic takes joints on axis 1: (P, n, T) in, (P, dof, T) out
    return reduce_mimic(model, Y.transpose(1, 0, 2)).transpose(1, 0, 2)


def regressor_full(model: RobotModel, q_full, qd_full, qdd_full, *, gravity=GRAVITY, friction: bool = True
                   ) -> np.ndarray:
    """Y (T, n, P) on all moving joints (mimic joints as if independent), P = 10 n (+ 2 n friction)."""
    return regressor_rows_full(model, q_full, qd_full, qdd_full, gravity=gravity, friction=friction).transpose(2, 0, 1)


def regressor(model: RobotModel, q, qd, qdd, *, gravity=GRAVITY, friction: bool = True) -> np.ndarray:
    """The joint-torque regressor Y (T, dof, P) of the independent joints at (T, dof) q, q̇, q̈:
    τ = Y θ + :func:`known_torque`, θ in the order of :func:`parameter_names` ((R.1) per body, then
    damping and Coulomb friction per moving joint). Mimic joints: expanded, and Y's rows reduced
    onto their masters by virtual work, τ_master += k τ_mimic. A (T, dof, P) view of
    :func:`regressor_rows`."""
    return regressor_rows(model, q, qd, qdd, gravity=gravity, friction=friction).transpose(2, 0, 1)


def known_torque(model: RobotModel, qdd) -> np.ndarray:
    """(T, dof) the torque that is in the model but not in Y: armature·q̈ (reduced onto masters)."""
    qdd_full = expand_mimic(model, qdd, derivative=True)
    return reduce_mimic(model, model.armature * qdd_full)


__all__ = ["FRICTION_NAMES", "INERTIAL_NAMES", "body_parameters", "inertial_from_parameters", "known_torque",
           "model_parameters", "parameter_names", "regressor", "regressor_full", "regressor_rows",
           "regressor_rows_full"]
