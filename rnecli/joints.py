"""One entry per joint kind: how a joint moves, and how the Newton–Euler recursion treats it.

Every place that depends on what kind a joint is asks its entry here, as Featherstone's ``jcalc``
(one case per joint type) or Pinocchio's ``JointModel::calc`` (then ``S``, ``v``, ``c``): the
kinematics (:mod:`rnecli.dynamics.kinematics`), the traced kernel (:mod:`rnecli.dynamics.recursion`),
the clear reference implementation of the tests, the model's units and the loaders' accepted types.
Adding a kind is one new :class:`JointKind` subclass registered in :data:`KINDS`; ``docs/method.md``
("Adding a joint kind") lists the steps and the tests to extend.

Conventions (SI units, radians; frames as in :mod:`rnecli.model`). A joint of ``nq`` position and
``nv`` velocity coordinates moves its body relative to the *joint frame* (the body frame at q = 0,
placed in the parent by ``joint_rotation``/``joint_translation``). Its *motion subspace* S (6 × nv,
angular rows first) maps q̇ to the body's velocity relative to the parent, in body coordinates:
(ω_rel, v_rel) = S q̇. The traced kernel works each body in an *aligned frame*: the body frame turned
by a constant rotation ``A`` (:meth:`JointKind.aligned_frame`) chosen so the joint's motion is simple
there — for an axis joint, the axis is z (the formulation's z_{i−1} = (0, 0, 1)ᵀ).

The traced steps take and return :class:`~rnecli.tracer.Vec` values; their arithmetic is recorded,
folded and compiled (see :mod:`rnecli.tracer`), so each line below becomes numpy calls on a block of
samples. The order of the operations in a step is the order of the generated code.
"""

from __future__ import annotations

import numpy as np

from .tracer import Scalar, Vec, sincos

#: URDF joint types rnecli recognises but does not model yet. (``floating`` is modelled only where it
#: frees the robot's base from a world link: :class:`FreeFlyer`, handled by :func:`rnecli.model.build_model`.)
UNSUPPORTED_TYPES = ("floating", "planar")


def skew(v) -> np.ndarray:
    """[v]×, the matrix of v × ·"""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def axis_aligning_rotation(axis) -> np.ndarray:
    """A rotation A with A e_z = axis (its columns: the aligned frame's axes in body coordinates).
    Exact (a signed permutation) when the axis is a coordinate axis."""
    a = np.asarray(axis, float)
    helper = np.zeros(3)
    helper[int(np.argmin(np.abs(a)))] = 1.0
    x = np.cross(helper, a)
    x /= np.linalg.norm(x)
    y = np.cross(a, x)
    return np.column_stack([x, y, a])


#: e_z, the joint axis in an axis joint's aligned frame (structural zeros: no operation is recorded for them).
Z = Vec(None, None, 1.0)


class RotZ:
    """The rotation Rz(q) about the aligned frame's z axis, from traced sin q and cos q:
    ``RotZ(s, c) @ v`` is Rz(q) v and ``RotZ(s, c).T @ v`` is Rz(q)ᵀ v."""

    def __init__(self, s: Scalar, c: Scalar, transposed: bool = False):
        self.s, self.c, self.transposed = s, c, transposed

    @property
    def T(self) -> "RotZ":
        return RotZ(self.s, self.c, not self.transposed)

    def __matmul__(self, v: Vec) -> Vec:
        s, c = self.s, self.c
        if self.transposed:
            return Vec(c * v[0] + s * v[1], c * v[1] - s * v[0], v[2])
        return Vec(c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


class JointKind:
    """The interface of a joint kind (an entry of :data:`KINDS`). Arrays are batched over T samples."""

    #: the registry key, e.g. "revolute"
    name: str = ""
    #: the URDF ``type`` values that mean this kind ("continuous" is a revolute joint without limits)
    urdf_types: tuple[str, ...] = ()
    #: those of ``urdf_types`` that have no position limits
    unlimited_types: tuple[str, ...] = ()
    #: True if the coordinate is a length (m, N for its generalised force), False if an angle (rad, N·m)
    linear: bool = False
    #: position and velocity coordinates. The kernel, the model's (T, n) arrays and the mimic map hold
    #: one coordinate per joint today; a kind with nq, nv ≠ 1 needs the changes docs/method.md lists.
    nq: int = 1
    nv: int = 1

    def __reduce__(self):  # pickled by name: worker processes get the same registered entry
        return (by_name, (self.name,))

    def __repr__(self) -> str:
        return f"<joint kind {self.name}>"

    # ----- numeric: kinematics ------------------------------------------------------------------
    def placement(self, rotation: np.ndarray, translation: np.ndarray, axis: np.ndarray, q: np.ndarray):
        """The body's pose in its parent at positions ``q`` (T,): rotation (T, 3, 3) or (3, 3) (the
        body's axes in parent coordinates) and translation (T, 3) or (3,) (m, the body origin in parent
        coordinates), given the joint frame's ``rotation``, ``translation`` and the joint's ``axis``."""
        raise NotImplementedError

    def motion_subspace(self, axis: np.ndarray) -> np.ndarray:
        """S (6, nv): the body's velocity relative to its parent per unit q̇, angular rows first, body
        coordinates (constant for the kinds here)."""
        raise NotImplementedError

    def velocity(self, axis: np.ndarray, qd: np.ndarray):
        """S q̇ for ``qd`` (T, 1): the relative angular (rad/s) and linear (m/s) velocity, each (T, 3), or
        0.0 where S has no such part (so that nothing is added for it)."""
        raise NotImplementedError

    # ----- traced: the kernel's steps, in the aligned frame ----------------------------------------
    def aligned_frame(self, axis: np.ndarray) -> np.ndarray:
        """A (3, 3), the aligned frame's axes in body coordinates (columns)."""
        return axis_aligning_rotation(axis)

    def forward(self, W: Vec, D: Vec, acc: Vec, q: Scalar, qd: Scalar, qdd: Scalar):
        """The forward step: from the parent's ω (``W``), ω̇ (``D``) and the acceleration of this
        joint's origin carried by the parent (``acc``: v̇_p + ω̇_p × p* + ω_p × (ω_p × p*)), all in this
        joint's frame at q = 0, to this body's ω, ω̇, v̇ in its own aligned frame. Returns
        ``(w, dw, dv, motion)``; ``motion`` is what :meth:`backward` needs (e.g. the joint's rotation)."""
        raise NotImplementedError

    def backward(self, motion, f: Vec, n: Vec) -> tuple[Vec, Vec]:
        """The backward step: the force ``f`` and moment ``n`` (about the body origin) that the parent
        exerts on this body, from the body's aligned frame to this joint's frame at q = 0 (moment
        about the joint origin at q = 0)."""
        raise NotImplementedError

    def generalised_force(self, f: Vec, n: Vec) -> tuple[Scalar, ...]:
        """(3.26) without friction: Sᵀ (n, f), one component per velocity coordinate (aligned frame)."""
        raise NotImplementedError


class Revolute(JointKind):
    """Rotation by q about the joint axis (``revolute``; ``continuous`` is the same without limits)."""

    name = "revolute"
    urdf_types = ("revolute", "continuous")
    unlimited_types = ("continuous",)
    linear = False

    def placement(self, rotation, translation, axis, q):
        # Rodrigues: Rot(a, q) = 1 + sin q [a]x + (1 − cos q) [a]x²
        K = skew(axis)
        s, c = np.sin(q), np.cos(q)
        motion = np.eye(3) + s[:, None, None] * K + (1.0 - c)[:, None, None] * (K @ K)
        return rotation @ motion, translation

    def motion_subspace(self, axis):
        return np.concatenate([axis, np.zeros(3)])[:, None]

    def velocity(self, axis, qd):
        return axis * qd, 0.0

    def forward(self, W, D, acc, q, qd, qdd):
        s, c = sincos(q)
        E = RotZ(s, c)  # this body's axes in the joint frame at q = 0
        wr = E.T @ W  # the parent's ω in this body's axes
        w = wr + Z * qd  # (3.13): ω_i = ω_{i−1} + z q̇_i
        dr = E.T @ D
        # (3.14): ω̇_i = ω̇_{i−1} + ω_{i−1} × z q̇_i + z q̈_i, with z = e_z: ω × e_z = (ω_y, −ω_x, 0)
        dw = Vec(dr[0] + wr[1] * qd, dr[1] - wr[0] * qd, dr[2] + qdd)
        # (3.18): the body origin is on the axis, so the joint's motion only turns the parent's share
        dv = E.T @ acc
        return w, dw, dv, E

    def backward(self, motion, f, n):
        E = motion  # the origin stays on the axis: only a rotation back
        return E @ f, E @ n

    def generalised_force(self, f, n):
        return (n[2],)  # (3.26): τ = n_iᵀ z


class Prismatic(JointKind):
    """Translation by q along the joint axis."""

    name = "prismatic"
    urdf_types = ("prismatic",)
    linear = True

    def placement(self, rotation, translation, axis, q):
        return rotation, translation + np.outer(q, rotation @ axis)

    def motion_subspace(self, axis):
        return np.concatenate([np.zeros(3), axis])[:, None]

    def velocity(self, axis, qd):
        return 0.0, axis * qd

    def forward(self, W, D, acc, q, qd, qdd):
        # (3.13), (3.14): a sliding joint turns nothing, ω and ω̇ pass through
        w, dw = W, D
        # (3.18) with p* = t' + z q adds ω̇ × z q + ω × (ω × z q) + 2 ω × z q̇ + z q̈; written out with
        # z = e_z, ω × e_z = (ω_y, −ω_x, 0) and ω × (ω × e_z) = (ω_z ω_x, ω_z ω_y, −ω_x² − ω_y²)
        two_qd = qd * 2.0
        dv = Vec(acc[0] + q * (D[1] + W[2] * W[0]) + two_qd * W[1],
                 acc[1] + q * (W[2] * W[1] - D[0]) - two_qd * W[0],
                 acc[2] - q * (W[0] * W[0] + W[1] * W[1]) + qdd)
        return w, dw, dv, q

    def backward(self, motion, f, n):
        # (3.25): the body origin is z q further along the axis than at q = 0: n + (z q) × f
        q = motion
        return f, Vec(n[0] - q * f[1], n[1] + q * f[0], n[2])

    def generalised_force(self, f, n):
        return (f[2],)  # (3.26): τ = f_iᵀ z


def quaternion_matrix(x, y, z, w):
    """The rotation matrix of the unit quaternion (x, y, z, w) (ROS order): rows of scalars, traced or
    numeric (each entry is evaluated only where it is used; an unused entry is dead code in a kernel)."""
    return ((1.0 - (y * y + z * z) * 2.0, (x * y - z * w) * 2.0, (x * z + y * w) * 2.0),
            ((x * y + z * w) * 2.0, 1.0 - (x * x + z * z) * 2.0, (y * z - x * w) * 2.0),
            ((x * z - y * w) * 2.0, (y * z + x * w) * 2.0, 1.0 - (x * x + y * y) * 2.0))


class FreeFlyer(JointKind):
    """A free-floating base: six degrees of freedom between the world (gravity's frame) and the base
    body, Pinocchio's ``JointModelFreeFlyer`` convention (docs/method.md, "A floating base").

    Coordinates: q = (position x, y, z in the world, m; orientation quaternion x, y, z, w, the base
    axes in the world) — nq = 7; q̇ = (linear velocity of the base origin, angular velocity), both in
    base coordinates — nv = 6; q̈ = (the *classical* acceleration of the base origin, d²p/dt² expressed
    in base coordinates; the angular acceleration, base coordinates). (Pinocchio's own q̈ takes the
    linear part as d/dt of the base-frame velocity, which is the classical one minus ω × v.)
    Its generalised force is the wrench the world exerts on the base: (force, moment about the base
    origin), base coordinates — linear rows first, as Pinocchio orders them. It hangs from the world
    only (its parent is never a moving body), so its traced forward step needs no parent motion.
    """

    name = "free_flyer"
    urdf_types = ()  # a URDF "floating" joint is not a tree joint here: build_model makes its child the base
    linear = False
    nq = 7
    nv = 6

    def placement(self, rotation, translation, axis, q):
        q = np.asarray(q, float).reshape(-1, 7)
        x, y, z, w = (q[:, k] for k in range(3, 7))
        matrix = np.array(quaternion_matrix(x, y, z, w)).transpose(2, 0, 1)
        return rotation @ matrix, translation + q[:, :3] @ np.asarray(rotation).T

    def motion_subspace(self, axis):
        return np.vstack([np.hstack([np.zeros((3, 3)), np.eye(3)]), np.hstack([np.eye(3), np.zeros((3, 3))])])

    def velocity(self, axis, qd):
        return qd[:, 3:6], qd[:, 0:3]

    def aligned_frame(self, axis):
        return np.eye(3)  # the base frame itself: its coordinates are the ones the inputs are given in

    def forward(self, W, D, acc, q, qd, qdd):
        # The world does not move: W = D = 0 (only the world's fictitious acceleration −g, ``acc``).
        assert all(c.is_zero for c in (*W, *D)), "a free flyer hangs from the world"
        R = quaternion_matrix(q[3], q[4], q[5], q[6])  # base axes in world coordinates
        w = Vec(qd[3], qd[4], qd[5])  # (3.13): ω of the base, base coordinates (the world's is 0)
        dw = Vec(qdd[3], qdd[4], qdd[5])  # (3.14)
        # (3.18): v̇ = Rᵀ(−g) + p̈ in base coordinates; rows of Rᵀ are columns of R, zero parts of −g skipped
        dv = Vec(*(sum((R[r][k] * acc[r] for r in range(3) if not acc[r].is_zero), qdd[k]) for k in range(3)))
        return w, dw, dv, None

    def backward(self, motion, f, n):
        raise AssertionError("a free flyer has no parent body to pass its wrench to")

    def generalised_force(self, f, n):
        return (f[0], f[1], f[2], n[0], n[1], n[2])  # Sᵀ (n, f) with S = [[0, 1], [1, 0]]: force first


#: Every kind of tree joint, by name. A new kind is one entry here (and its tests: see docs/method.md).
KINDS: dict[str, JointKind] = {kind.name: kind for kind in (Revolute(), Prismatic())}

#: Kinds of the joint between the world and the robot's base (a floating base,
#: :attr:`rnecli.model.RobotModel.floating`). Kept apart from :data:`KINDS`, whose entries are tree
#: joints of one coordinate that the registry-wide tests build random trees of.
BASE_KINDS: dict[str, JointKind] = {kind.name: kind for kind in (FreeFlyer(),)}

#: The free-flyer kind, which a floating base's body has.
FREE_FLYER = BASE_KINDS["free_flyer"]

_BY_TYPE = {urdf_type: kind for kind in KINDS.values() for urdf_type in kind.urdf_types}

#: The URDF types of moving joints rnecli models, in registry order: ("revolute", "continuous", "prismatic").
MOVING_TYPES = tuple(_BY_TYPE)


def by_name(name: str) -> JointKind:
    """The registered kind called ``name`` (a tree joint's or a base's)."""
    return KINDS[name] if name in KINDS else BASE_KINDS[name]


def of_type(urdf_type: str) -> JointKind:
    """The kind of a moving joint of URDF type ``urdf_type`` (KeyError if it is not one)."""
    return _BY_TYPE[urdf_type]


def is_unlimited(urdf_type: str) -> bool:
    """True for a moving joint type without position limits (``continuous``)."""
    return urdf_type in _BY_TYPE and urdf_type in _BY_TYPE[urdf_type].unlimited_types
