"""Per-model constants of the fast kernel: each body's matrices in its aligned frame, computed once.

Body ``i`` is worked in its *aligned* frame: body frame ``i`` turned by the constant rotation ``A``
its joint kind chooses (:meth:`rnecli.joints.JointKind.aligned_frame`; for an axis joint, the axis
becomes z). Everything that does not depend on the sample — the joint frame's rotation and
translation as seen from the parent's aligned frame, mass, first moment and inertia about the body
origin — is folded into a few small matrices per body (:class:`JointPlan`), which the recursion
(:mod:`rnecli.dynamics.recursion`) multiplies into traced vectors, skipping their zero coefficients.
URDF placements are mostly 0/±1 matrices, so most coefficients vanish: rotation entries within
``SNAP`` of 0 or ±1 are made exact for that.

Units: SI (m, kg, kg·m²). A :class:`Plan` holds no compiled code of its own making; the recursion
caches the kernels it compiles in ``Plan.kernels``.
"""

from __future__ import annotations

import itertools
import weakref
from dataclasses import dataclass, field

import numpy as np

from ..joints import FREE_FLYER, JointKind, skew
from ..model import RobotModel

SNAP = 1e-15  # rotation entries this close to 0 or ±1 are taken as exact (URDF rpy = π/2 gives 6e-17);
# only rotations (dimensionless) are snapped, never lengths, masses or inertias, whatever their scale


def snap(matrix) -> np.ndarray:
    m = np.array(matrix, float)
    for value in (0.0, 1.0, -1.0):
        m[np.abs(m - value) < SNAP] = value
    return m


@dataclass(frozen=True)
class JointPlan:
    """Body ``index``'s constants, in its aligned frame (t' = the joint origin in this joint's frame at
    q = 0: the formulation's p* at q = 0; h = m s̄, the first moment of mass, kg·m)."""

    index: int
    parent: int
    kind: JointKind
    Ct: np.ndarray  # (3, 3) parent aligned coords → this joint's frame at q = 0 (Cᵀ)
    L: np.ndarray  # (3, 6) on (v̇_p, ẇ_p): Cᵀ v̇_p + (Cᵀ ẇ_p) × t'
    U: np.ndarray  # (3, 3) on W = Cᵀ w_p: W × t'
    C: np.ndarray  # (3, 3) this joint's frame at q = 0 → parent aligned coords
    NC: np.ndarray  # (3, 6) on (n, f) rotated by the joint: C n + t × (C f)
    F: np.ndarray  # (3, 6) on (v̇, ẇ): m v̇ + ẇ × h
    N: np.ndarray  # (3, 6) on (ẇ, v̇): I_o ẇ + h × v̇
    H: np.ndarray  # (3, 3) on w: w × h
    Io: np.ndarray  # (3, 3) inertia about the body origin, aligned frame
    A: np.ndarray  # (3, 3) aligned → body coordinates
    At: np.ndarray  # (3, 3) body → aligned coordinates
    armature: float


_plan_tokens = itertools.count(1)


@dataclass(frozen=True)
class Plan:
    """A model's :class:`JointPlan` s in depth-first order, and the kernels compiled for it."""

    joints: tuple
    n: int
    kernels: dict = field(default_factory=dict)  # (base, loads, wrenches) → rnecli.tracer.Kernel
    token: int = field(default_factory=lambda: next(_plan_tokens))  # names the model to worker processes

    def without_kernels(self) -> "Plan":
        """The same plan (same token) with no compiled kernel: what is sent to a worker process."""
        return Plan(self.joints, self.n, token=self.token)


_plans: dict = {}


def depth_first_order(model: RobotModel) -> list[int]:
    """Parents before children, each subtree contiguous. The kernel finishes a subtree's backward pass
    as soon as its forward pass is done, so only one root-to-leaf path of body forces is alive at a
    time and the working set stays small on large trees."""
    children: dict[int, list[int]] = {k: [] for k in range(-1, model.n_joints)}
    for k in model.forward_order:
        children[int(model.parent[k])].append(int(k))
    order, stack = [], list(reversed(children[-1]))
    while stack:
        k = stack.pop()
        order.append(k)
        stack.extend(reversed(children[k]))
    return order


def plan_for(model: RobotModel) -> Plan:
    """Per-model constants of the fast kernel, cached while the model lives."""
    key = id(model)
    cached = _plans.get(key)
    if cached is not None and cached[0]() is model:
        return cached[1]
    kinds = model.kinds
    align = [kinds[i].aligned_frame(model.axis[i]) for i in range(model.n_joints)]
    joints = []
    root = -1  # the parent of the root's children: the fixed world, or the floating base's body
    if model.floating:
        root = model.n_joints
        joints.append(_base_plan(model, root))
    for i in depth_first_order(model):
        p = int(model.parent[i])
        A = align[i]
        Ap = np.eye(3) if p < 0 else align[p]
        C = snap(Ap.T @ model.joint_rotation[i] @ A)  # (this frame at q=0) in parent aligned coords
        t = Ap.T @ model.joint_translation[i]  # joint origin in parent aligned coords, m
        Ct = C.T
        tc = Ct @ t  # the same vector in this frame (t' = the text's p* at q = 0)
        c = A.T @ model.com[i]
        m = float(model.mass[i])
        h = m * c  # first moment of mass, kg·m
        inertia_com = A.T @ model.inertia[i] @ A
        Io = inertia_com + m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))  # parallel axes
        joints.append(JointPlan(
            index=i, parent=p if p >= 0 else root, kind=kinds[i], Ct=Ct,
            L=np.hstack([Ct, -skew(tc) @ Ct]), U=-skew(tc), C=C, NC=np.hstack([C, skew(t) @ C]),
            F=np.hstack([m * np.eye(3), -skew(h)]), N=np.hstack([Io, skew(h)]), H=-skew(h), Io=Io,
            A=snap(A), At=snap(A.T), armature=float(model.armature[i])))
    plan = Plan(tuple(joints), model.n_joints)
    _plans[key] = (weakref.ref(model, _forget(key)), plan)
    return plan


def _base_plan(model: RobotModel, index: int) -> JointPlan:
    """The floating base's body (the links fixed to the base link) as body ``index`` = n, after the
    joints: its free-flyer joint hangs from the world, its aligned frame is the base frame, so the
    root joints' placements (given in the base frame) hold unchanged."""
    eye, zero = np.eye(3), np.zeros((3, 3))
    c, m = np.asarray(model.base_com, float), float(model.base_mass)
    h = m * c
    Io = np.asarray(model.base_inertia, float) + m * (np.dot(c, c) * eye - np.outer(c, c))  # parallel axes
    return JointPlan(index=index, parent=-1, kind=FREE_FLYER, Ct=eye, L=np.hstack([eye, zero]), U=zero, C=eye,
                     NC=np.hstack([eye, zero]), F=np.hstack([m * eye, -skew(h)]), N=np.hstack([Io, skew(h)]),
                     H=-skew(h), Io=Io, A=eye, At=eye, armature=0.0)


def _forget(key: int):
    """The callback that drops a model's plan when the model is garbage-collected."""
    def callback(_reference) -> None:
        _plans.pop(key, None)
    return callback
