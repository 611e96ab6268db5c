"""Rotations of a floating base along a trajectory, in plain numpy (batched over T samples).

Conventions: quaternions are (x, y, z, w) (ROS order), unit, and give the base axes in the world
(gravity's frame): a vector v_b in base coordinates is R(q) v_b in the world. Angular velocities and
accelerations are in base coordinates, as in the twist of ``nav_msgs/Odometry``. Units: rad, rad/s,
rad/s². The equations cited are in docs/method.md, "A floating base".

q and −q are the same rotation. A log may flip between them from one sample to the next, which a
derivative of the components would read as a jump: :func:`hemisphere_continuous` makes a series
sign-continuous first. The body angular velocity from a quaternion series, (3.73), does not change
when the whole series is negated, so a chunk of a long file gets the same derivative whichever sign
its first sample has.
"""

from __future__ import annotations

import numpy as np

#: Norm deviations |‖q‖ − 1| beyond this are normalised with a warning; beyond UNIT_ERROR they are an error.
UNIT_WARNING = 1e-6
UNIT_ERROR = 1e-2


def quaternion_matrices(q) -> np.ndarray:
    """(T, 3, 3) rotation matrices of unit quaternions ``q`` (T, 4) x, y, z, w (3.72)."""
    q = np.asarray(q, float)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((q.shape[0], 3, 3))
    out[:, 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[:, 0, 1] = 2.0 * (x * y - z * w)
    out[:, 0, 2] = 2.0 * (x * z + y * w)
    out[:, 1, 0] = 2.0 * (x * y + z * w)
    out[:, 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[:, 1, 2] = 2.0 * (y * z - x * w)
    out[:, 2, 0] = 2.0 * (x * z - y * w)
    out[:, 2, 1] = 2.0 * (y * z + x * w)
    out[:, 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return out


def rotate(q, v) -> np.ndarray:
    """R(q) v for (T, 4) quaternions and (T, 3) vectors: base coordinates → world."""
    return np.einsum("tij,tj->ti", quaternion_matrices(q), np.asarray(v, float))


def rotate_back(q, v) -> np.ndarray:
    """R(q)ᵀ v: world coordinates → base."""
    return np.einsum("tji,tj->ti", quaternion_matrices(q), np.asarray(v, float))


def multiply(a, b) -> np.ndarray:
    """Hamilton products a ⊗ b of (T, 4) x, y, z, w quaternions (not necessarily unit)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ax, ay, az, aw = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
    bx, by, bz, bw = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=1)


def conjugate(q) -> np.ndarray:
    q = np.asarray(q, float)
    return np.concatenate([-q[:, :3], q[:, 3:]], axis=1)


def hemisphere_continuous(q) -> np.ndarray:
    """The series with each sample's sign chosen so that consecutive samples have q_k · q_{k−1} ≥ 0
    (the first sample keeps its sign): the same rotations, without the jumps of a sign flip."""
    q = np.asarray(q, float)
    if q.shape[0] < 2:
        return q.copy()
    flips = np.einsum("ti,ti->t", q[1:], q[:-1]) < 0.0
    sign = np.ones(q.shape[0])
    sign[1:] = np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)
    return q * sign[:, None]


def normalised(q) -> tuple[np.ndarray, np.ndarray]:
    """(unit quaternions, |‖q‖ − 1| per sample) of a (T, 4) series."""
    q = np.asarray(q, float)
    norm = np.sqrt(np.einsum("ti,ti->t", q, q))
    with np.errstate(divide="ignore", invalid="ignore"):
        unit = q / norm[:, None]
    return unit, np.abs(norm - 1.0)


def body_rates(q, q_dot, q_ddot) -> tuple[np.ndarray, np.ndarray]:
    """Body angular velocity and acceleration (T, 3) from a unit quaternion series and its first and
    second time derivatives (T, 4): ω = 2 Im(q̄ ⊗ q̇) and ω̇ = 2 Im(q̄ ⊗ q̈) (3.73), base coordinates.
    (d/dt (q̄ ⊗ q̇) = q̄̇ ⊗ q̇ + q̄ ⊗ q̈, and q̄̇ ⊗ q̇ = |q̇|² is real: only q̄ ⊗ q̈ adds to the vector part.)"""
    conj = conjugate(q)
    return 2.0 * multiply(conj, q_dot)[:, :3], 2.0 * multiply(conj, q_ddot)[:, :3]


def from_rotation_vector(r) -> np.ndarray:
    """(T, 4) unit quaternions of rotation vectors ``r`` (T, 3) (axis × angle, rad)."""
    r = np.asarray(r, float)
    angle = np.linalg.norm(r, axis=1)
    half = 0.5 * angle
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(angle > 1e-12, np.sin(half) / angle, 0.5 - angle * angle / 48.0)
    return np.concatenate([r * scale[:, None], np.cos(half)[:, None]], axis=1)
