"""The clear Newton–Euler implementation, kept frozen as an independent reference for the fast kernel
(``rnecli/dynamics/recursion.py``, validated against Pinocchio to 4e-14).

One forward and one backward loop over the tree, in body coordinates, with (T, n, 3, 3) rotations
and einsum: slow (~35 k samples/s for 7 joints) but right line by line against equations 3.13–3.26
of ``docs/method.md``. It shares nothing with the kernel but each joint's motion (and the plain-numpy
kinematics of ``rnecli.dynamics.kinematics`` built on it), which it takes from
the joint's kind in ``rnecli/joints.py`` as Featherstone's ``jcalc`` would: the numeric placement
(rotation and translation as a function of q) and the motion subspace S = (s_ω, s_v), constant in
the body frame for the kinds there. With vJ = S q̇ the generic step is ω_i = ω_{i−1} + s_ω q̇ (3.13),
ω̇_i = ω̇_{i−1} + s_ω q̈ + ω_{i−1} × s_ω q̇ (3.14), v̇_i = v̇_{i−1} + ω̇_{i−1} × p* + ω_{i−1} × (ω_{i−1} × p*)
+ s_v q̈ + 2 ω_{i−1} × s_v q̇ (3.18), τ_i = s_ωᵀ n_i + s_vᵀ f_i (3.26): the revolute and prismatic
cases of the text are s_v = 0 and s_ω = 0. A 1-DOF joint per body is assumed.
"""

from __future__ import annotations

import numpy as np

from rnecli.dynamics import DEFAULT_GRAVITY, joint_transforms
from rnecli.dynamics.kinematics import cross_rows, mat_t_vec, mat_vec
from rnecli.model import RobotModel


def reference_rnea(model: RobotModel, q_full, qd_full, qdd_full, *, gravity=DEFAULT_GRAVITY,
                   body_force=None, body_moment=None):
    """Recursive Newton–Euler on all moving joints (mimic joints as if independent), no friction.

    ``q_full``, ``qd_full``, ``qdd_full``: (T, n) rad, rad/s, rad/s² (m, m/s, m/s² if prismatic).
    ``gravity``: (3,) m/s² in the base frame. ``body_force``/``body_moment``: (T, n, 3) or None, the
    load each body exerts on its environment (N, N·m about the body origin), body coordinates.
    Returns ``tau`` (T, n) including armature·q̈, and the joint reaction ``force``, ``moment`` (T, n, 3)
    exerted on each body by its parent, in body coordinates, moment about the body origin.
    """
    q_full = np.asarray(q_full, float)
    qd_full = np.asarray(qd_full, float)
    qdd_full = np.asarray(qdd_full, float)
    T, n = q_full.shape
    rotation, translation = joint_transforms(model, q_full)
    S = [kind.motion_subspace(model.axis[i]) for i, kind in enumerate(model.kinds)]
    assert all(s.shape == (6, 1) for s in S), "the reference handles 1-DOF joints"
    s_w = [s[:3, 0] for s in S]  # angular part of the motion subspace, body coordinates
    s_v = [s[3:, 0] for s in S]  # linear part
    # Base: w_0 = ẇ_0 = 0 and v̇_0 = −g (gravity as a fictitious upward acceleration of the base).
    base_acc = -np.broadcast_to(np.asarray(gravity, float), (T, 3))
    zeros = np.zeros((T, 3))
    w = np.empty((T, n, 3))  # angular velocity of body i, rad/s
    dw = np.empty((T, n, 3))  # angular acceleration, rad/s²
    dv = np.empty((T, n, 3))  # linear acceleration of the body origin, m/s²
    f = np.empty((T, n, 3))  # force on body i from its parent, N  (accumulated in the backward pass)
    m_ = np.empty((T, n, 3))  # moment on body i from its parent about its origin, N·m

    for i in model.forward_order:
        parent = model.parent[i]
        R = rotation[:, i]
        qd = qd_full[:, i, None]
        qdd = qdd_full[:, i, None]
        w_parent = zeros if parent < 0 else mat_t_vec(R, w[:, parent])
        dw_parent = zeros if parent < 0 else mat_t_vec(R, dw[:, parent])
        dv_parent = mat_t_vec(R, base_acc if parent < 0 else dv[:, parent])
        p = mat_t_vec(R, translation[:, i])  # the text's p*, parent origin → body origin, body coordinates
        w[:, i] = w_parent + s_w[i] * qd  # (3.13)
        dw[:, i] = dw_parent + s_w[i] * qdd + cross_rows(w_parent, s_w[i] * qd)  # (3.14)
        # (3.18): v̇_i = v̇_{i−1} + ẇ_{i−1} × p* + w_{i−1} × (w_{i−1} × p*) + s_v q̈ + 2 w_{i−1} × s_v q̇
        dv[:, i] = (dv_parent + cross_rows(dw_parent, p) + cross_rows(w_parent, cross_rows(w_parent, p))
                    + s_v[i] * qdd + 2.0 * cross_rows(w_parent, s_v[i] * qd))
        c = model.com[i]
        inertia = model.inertia[i]
        wi, dwi = w[:, i], dw[:, i]
        # Centre-of-mass acceleration: ā_i = ẇ_i × s̄_i + w_i × (w_i × s̄_i) + v̇_i  (s̄ measured from our origin)
        acc_com = cross_rows(dwi, c) + cross_rows(wi, cross_rows(wi, c)) + dv[:, i]
        F = model.mass[i] * acc_com  # (3.18): F_i = m_i ā_i
        N = dwi @ inertia.T + cross_rows(wi, wi @ inertia.T)  # (3.19): N_i = I_i ẇ_i + w_i × (I_i w_i)
        f[:, i] = F
        m_[:, i] = N + cross_rows(c, F)  # the (p* + s̄) × F_i + N_i of (3.25)
        if body_force is not None:
            f[:, i] += body_force[:, i]  # (3.24) with the link's load f_{n+1}
            m_[:, i] += body_moment[:, i]  # (3.25) with n_{n+1}

    tau = np.empty((T, n))
    for i in reversed(model.forward_order):
        # (3.26): τ_i = Sᵀ (n_i, f_i); armature·q̈ is the rotor's inertia.
        tau[:, i] = m_[:, i] @ s_w[i] + f[:, i] @ s_v[i] + model.armature[i] * qdd_full[:, i]
        parent = model.parent[i]
        if parent >= 0:
            R = rotation[:, i]
            f_in_parent = mat_vec(R, f[:, i])
            f[:, parent] += f_in_parent  # (3.24): f_i = F_i + f_{i+1}
            # (3.25): n_i = n_{i+1} + p* × f_{i+1} + ...  (p* from the parent origin to the child origin)
            m_[:, parent] += mat_vec(R, m_[:, i]) + cross_rows(translation[:, i], f_in_parent)
    return tau, f, m_
