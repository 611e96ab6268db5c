"""Kinematics along a trajectory, in plain numpy: joint placements, body poses, energies.

Each joint's motion comes from its kind (:mod:`rnecli.joints`): its placement in the parent as a
function of q, and its velocity S q̇ for the velocity recursion. Arrays: (T, n) per-joint series,
(T, n, 3) vectors, (T, n, 3, 3) rotations; SI units, radians. Slower per sample than the compiled
kernel, and not needed at its rate: poses for recordings, energies for checks.
"""

from __future__ import annotations

import numpy as np

from ..defaults import GRAVITY
from ..model import RobotModel
from .mimic import expand_mimic


def cross_rows(a, b):
    """Row-wise cross product of (..., 3) arrays (component-wise: faster than np.cross on small rows)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def mat_vec(R, v):
    """R @ v for (..., 3, 3) R and (..., 3) v."""
    return np.einsum("...ij,...j->...i", R, v)


def mat_t_vec(R, v):
    """Rᵀ @ v for (..., 3, 3) R and (..., 3) v."""
    return np.einsum("...ji,...j->...i", R, v)


def joint_transforms(model: RobotModel, q_full: np.ndarray):
    """Pose of every body in its parent body, for all samples.

    ``q_full`` (T, n) are all moving joints' positions (rad or m), mimic joints included.
    Returns ``rotation`` (T, n, 3, 3), the body's axes in parent coordinates, and ``translation``
    (T, n, 3) m, the body origin in parent coordinates.
    """
    q_full = np.asarray(q_full, float)
    T, n = q_full.shape
    rotation = np.empty((T, n, 3, 3))
    translation = np.empty((T, n, 3))
    for i, kind in enumerate(model.kinds):
        rotation[:, i], translation[:, i] = kind.placement(model.joint_rotation[i], model.joint_translation[i],
                                                           model.axis[i], q_full[:, i])
    return rotation, translation


def body_poses(model: RobotModel, q_full):
    """World (base-frame) pose of every body: rotation (T, n, 3, 3), translation (T, n, 3) m."""
    rotation, translation = joint_transforms(model, q_full)
    world_R = np.empty_like(rotation)
    world_p = np.empty_like(translation)
    for i in model.forward_order:
        parent = model.parent[i]
        if parent < 0:
            world_R[:, i], world_p[:, i] = rotation[:, i], translation[:, i]
        else:
            world_R[:, i] = world_R[:, parent] @ rotation[:, i]
            world_p[:, i] = world_p[:, parent] + mat_vec(world_R[:, parent], translation[:, i])
    return world_R, world_p


def energies(model: RobotModel, q, qd, *, gravity=GRAVITY):
    """Kinetic and potential energy (J) along a trajectory of the independent joints: (T,), (T,).

    Uses the forward velocity recursion (3.13), (3.17); potential energy is −Σ m_i gᵀ r̄_i.
    Armature adds ½·armature·q̇² of rotor kinetic energy.
    """
    q_full = expand_mimic(model, q)
    qd_full = expand_mimic(model, qd, derivative=True)
    T, n = q_full.shape
    rotation, translation = joint_transforms(model, q_full)
    world_R, world_p = body_poses(model, q_full)
    w = np.empty((T, n, 3))
    v = np.empty((T, n, 3))
    kinds = model.kinds
    kinetic = 0.5 * (model.armature * qd_full**2).sum(axis=1)
    potential = np.zeros(T)
    g = np.asarray(gravity, float)
    for i in model.forward_order:
        parent = model.parent[i]
        R = rotation[:, i]
        w_parent = np.zeros((T, 3)) if parent < 0 else mat_t_vec(R, w[:, parent])
        v_parent = np.zeros((T, 3)) if parent < 0 else mat_t_vec(R, v[:, parent])
        p = mat_t_vec(R, translation[:, i])
        angular, linear = kinds[i].velocity(model.axis[i], qd_full[:, i, None])  # S q̇
        # (3.17): v_i = w × p* + v_{i−1} (+ z q̇ if prismatic), p* fixed in the parent
        v[:, i] = cross_rows(w_parent, p) + v_parent + linear
        w[:, i] = w_parent + angular  # (3.13)
        c = model.com[i]
        v_com = v[:, i] + cross_rows(w[:, i], c)
        Iw = w[:, i] @ model.inertia[i].T
        kinetic += 0.5 * model.mass[i] * (v_com * v_com).sum(axis=1) + 0.5 * (w[:, i] * Iw).sum(axis=1)
        com_world = world_p[:, i] + mat_vec(world_R[:, i], np.broadcast_to(c, (T, 3)))
        potential -= model.mass[i] * (com_world @ g)
    return kinetic, potential
