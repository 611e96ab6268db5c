"""Centre of mass and momentum of a floating-base robot, in plain numpy (first-order kinematics only).

From positions and velocities alone — no accelerations, no Newton–Euler — each body's velocity is
carried outwards from the base's (the velocity recursion (3.13), (3.17)), then summed (3.76):

* the centre of mass c = Σ m_k r̄_k / M (world, m);
* the linear momentum P = Σ m_k ṙ̄_k (world, kg·m/s);
* the angular momentum about the centre of mass L_c = Σ (r̄_k − c) × m_k ṙ̄_k + R_k I_k ω_k (world, kg·m²/s).

Bodies: the floating base (the links fixed to the base link) and every moving body. Arrays are
(T, 3); joint series (T, n) include mimic joints (see :func:`rnecli.dynamics.mimic.expand_mimic`).
Because it does not use the recursion, d/dt of these momenta is an independent check of the base
wrench (docs/method.md, (3.75)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import RobotModel
from ..rotations import quaternion_matrices
from .kinematics import cross_rows, joint_transforms, mat_t_vec, mat_vec


@dataclass(frozen=True)
class Centroidal:
    """``com`` (T, 3) m; ``linear`` (T, 3) kg·m/s; ``angular`` (T, 3) kg·m²/s about the CoM; all world."""

    com: np.ndarray
    linear: np.ndarray
    angular: np.ndarray
    mass: float


def centroidal(model: RobotModel, q_full, qd_full, orientation, position, linear_velocity, angular_velocity
               ) -> Centroidal:
    """Centre of mass and centroidal momentum (module docstring) of a floating-base robot: joint
    positions and velocities (T, n), the base pose (orientation (T, 4) x, y, z, w; position (T, 3),
    world) and twist (linear, of the base origin, and angular, (T, 3), base coordinates)."""
    q_full = np.asarray(q_full, float)
    qd_full = np.asarray(qd_full, float)
    T, n = q_full.shape
    R_base = quaternion_matrices(orientation)
    p_base = np.asarray(position, float)
    w_base = np.asarray(angular_velocity, float)
    v_base = np.asarray(linear_velocity, float)
    rotation, translation = joint_transforms(model, q_full)
    kinds = model.kinds
    world_R = np.empty((T, n, 3, 3))
    world_p = np.empty((T, n, 3))
    w = np.empty((T, n, 3))
    v = np.empty((T, n, 3))
    for i in model.forward_order:
        parent = model.parent[i]
        R_parent, p_parent, w_parent, v_parent = ((R_base, p_base, w_base, v_base) if parent < 0 else
                                                  (world_R[:, parent], world_p[:, parent], w[:, parent], v[:, parent]))
        R = rotation[:, i]
        world_R[:, i] = R_parent @ R
        world_p[:, i] = p_parent + mat_vec(R_parent, translation[:, i])
        angular, linear = kinds[i].velocity(model.axis[i], qd_full[:, i, None])  # S q̇
        # (3.17): v_i = ω_{p} × p* + v_{p} (+ z q̇ if prismatic), then (3.13) ω_i = ω_p + z q̇, body coordinates
        v[:, i] = mat_t_vec(R, cross_rows(w_parent, translation[:, i]) + v_parent) + linear
        w[:, i] = mat_t_vec(R, w_parent) + angular
    # The bodies, base first: mass, world pose, body twist, CoM and inertia about it (body frame).
    masses = [float(model.base_mass)] + [float(m) for m in model.mass]
    poses = [(R_base, p_base, w_base, v_base)] + [(world_R[:, i], world_p[:, i], w[:, i], v[:, i]) for i in range(n)]
    coms = [np.asarray(model.base_com, float)] + list(model.com)
    inertias = [np.asarray(model.base_inertia, float)] + list(model.inertia)
    total = sum(masses)
    com = np.zeros((T, 3))
    linear_momentum = np.zeros((T, 3))
    moment_about_origin = np.zeros((T, 3))  # Σ r̄_k × m_k ṙ̄_k + R_k I_k ω_k, about the world origin
    for m, (R, p, wk, vk), c, inertia in zip(masses, poses, coms, inertias):
        r = p + mat_vec(R, np.broadcast_to(c, (T, 3)))  # the body's CoM, world
        r_dot = mat_vec(R, vk + cross_rows(wk, np.broadcast_to(c, (T, 3))))
        com += m * r
        linear_momentum += m * r_dot
        moment_about_origin += m * cross_rows(r, r_dot) + mat_vec(R, wk @ np.asarray(inertia).T)
    com = com / total if total > 0 else com
    # (3.76): about the CoM, L_c = L_o − c × P
    angular = moment_about_origin - cross_rows(com, linear_momentum)
    return Centroidal(com, linear_momentum, angular, total)
