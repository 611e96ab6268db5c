"""The Newton–Euler core: inverse dynamics of a :class:`~rnecli.model.RobotModel`, batched over time.

This is the moving-frames recursion of ``newton-euler.md`` (equations 3.13–3.26), generalised to a
kinematic tree: each body's forward quantities come from its parent, and each body's force and
moment are added into its parent's in the backward pass. Everything of body ``i`` is expressed in
body frame ``i``, whose origin is on joint ``i``'s axis (the text's frame ``i-1`` origin, where
``z_{i-1}`` is the joint axis); so the text's ``p_i^*`` (origin to origin, fixed in the body that
carries it) is our joint placement translation expressed in the child's coordinates, and the
text's ``p_i^* + s̄_i`` is our centre of mass ``com[i]``.

Arrays: per-joint series are (T, n); per-joint vectors (T, n, 3). The Python loops run over
joints only; every line inside them works on all T samples at once. SI units, radians.
"""

from __future__ import annotations

import itertools
import queue
import weakref
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .errors import InputError
from .model import RobotModel

DEFAULT_GRAVITY = (0.0, 0.0, -9.81)  # m/s², in the base frame


@dataclass(frozen=True)
class ExternalWrench:
    """A load on a link: the force (N) and moment (N·m) that the link exerts on its environment
    (the text's f_{n+1}, n_{n+1}), in the link's frame, moment about the link frame's origin.

    ``force`` and ``moment`` are (3,) constants or (T, 3) series.
    """

    link: str
    force: np.ndarray
    moment: np.ndarray


@dataclass(frozen=True)
class InverseDynamicsResult:
    """``tau`` (T, dof): generalised force of each independent joint, N·m (revolute) or N
    (prismatic). With ``wrenches=True``, ``joint_force``/``joint_moment`` (T, dof, 3): the force (N)
    and moment (N·m, about the joint origin) that the parent exerts on the joint's child body
    (the text's f_i, n_i), in the child link's frame."""

    tau: np.ndarray
    joint_force: np.ndarray | None = None
    joint_moment: np.ndarray | None = None


def _cross(a, b):
    """Row-wise cross product of (..., 3) arrays (component-wise: faster than np.cross on small rows)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _mat_vec(R, v):
    """R @ v for (..., 3, 3) R and (..., 3) v."""
    return np.einsum("...ij,...j->...i", R, v)


def _mat_t_vec(R, v):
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
    prismatic = model.is_prismatic
    for i in range(n):
        a = model.axis[i]
        J = model.joint_rotation[i]
        if prismatic[i]:
            rotation[:, i] = J
            translation[:, i] = model.joint_translation[i] + np.outer(q_full[:, i], J @ a)
        else:
            # Rodrigues: Rot(a, q) = 1 + sin q [a]x + (1 − cos q) [a]x²
            K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            s, c = np.sin(q_full[:, i]), np.cos(q_full[:, i])
            motion = np.eye(3) + s[:, None, None] * K + (1.0 - c)[:, None, None] * (K @ K)
            rotation[:, i] = J @ motion
            translation[:, i] = model.joint_translation[i]
    return rotation, translation


def expand_mimic(model: RobotModel, values: np.ndarray, *, derivative: bool = False) -> np.ndarray:
    """Independent-joint series (T, dof) to all moving joints (T, n): q_m = k·q_master + offset
    (``derivative=True`` for q̇, q̈: no offset)."""
    values = np.asarray(values, float)
    independent = model.independent
    if independent.size == model.n_joints:
        return values
    full = np.empty((values.shape[0], model.n_joints))
    full[:, independent] = values
    for m in np.flatnonzero(model.mimic_master >= 0):
        full[:, m] = model.mimic_multiplier[m] * full[:, model.mimic_master[m]]
        if not derivative:
            full[:, m] += model.mimic_offset[m]
    return full


def reduce_mimic(model: RobotModel, tau_full: np.ndarray) -> np.ndarray:
    """Generalised forces of all moving joints (T, n) to independent joints (T, dof):
    τ_master += k·τ_mimic (virtual work of q_m = k·q_master + offset)."""
    independent = model.independent
    if independent.size == model.n_joints:
        return tau_full
    tau = tau_full.copy()
    for m in np.flatnonzero(model.mimic_master >= 0):
        tau[:, model.mimic_master[m]] += model.mimic_multiplier[m] * tau_full[:, m]
    return tau[:, independent]


# ----- the fast kernel ---------------------------------------------------------------------------
#
# ``rnea`` runs the recursion of (3.13)–(3.26) on sub-chunks of ``_BLOCK`` samples so that every
# temporary stays in cache, on contiguous per-component rows (one (N,) array per x/y/z component:
# no (T, 3, 3) matrices, no einsum), with constant per-joint matrices precomputed once per model
# (:class:`_Plan`). Each body is worked in an *aligned* frame: the body frame turned by a constant
# rotation ``A`` so that the joint axis is z. The joint's motion is then a rotation about z — a sine
# and cosine per sample, obtained from one tan(q/2) — and the fixed part of the placement is a
# constant matrix, applied component-wise, skipping zero coefficients (URDF placements are mostly
# 0/±1 matrices, so most of them vanish).
#
# The recursion is written once, in :func:`_trace`, over symbolic values: ``None`` (identically
# zero), a float (the same for every sample, e.g. gravity), a traced (N,) array or its negation.
# Zeros, constants and signs are folded while tracing; what remains is compiled (:func:`_compile`)
# into one straight-line Python function of numpy ufunc calls with preallocated ``out`` buffers,
# assigned by liveness so that the working set stays in cache. It is traced and compiled once per
# model (and gravity, loads, wrench outputs) and run on every sub-chunk.
#
# Every sample goes through the same sequence of IEEE operations whatever its position, the block
# size or the thread count (only element-wise ufuncs: no BLAS reductions, whose kernels differ at
# block edges), so results are bit-identical however a trajectory is split.

_BLOCK = 4096  # samples per sub-chunk: the 7-DOF arm's ~56 temporaries of 32 KiB fit a 2 MiB L2 cache
_SNAP = 1e-15  # rotation entries this close to 0 or ±1 are taken as exact (URDF rpy = π/2 gives 6e-17);
# only rotations (dimensionless) are snapped, never lengths, masses or inertias, whatever their scale


def _snap(matrix) -> np.ndarray:
    m = np.array(matrix, float)
    for value in (0.0, 1.0, -1.0):
        m[np.abs(m - value) < _SNAP] = value
    return m


def _skew(v) -> np.ndarray:
    """[v]×, the matrix of v × ·"""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _aligning_rotation(axis) -> np.ndarray:
    """A rotation A with A e_z = axis (its columns: the aligned frame's axes in body coordinates).
    Exact (a signed permutation) when the axis is a coordinate axis."""
    a = np.asarray(axis, float)
    helper = np.zeros(3)
    helper[int(np.argmin(np.abs(a)))] = 1.0
    x = np.cross(helper, a)
    x /= np.linalg.norm(x)
    y = np.cross(a, x)
    return np.column_stack([x, y, a])


@dataclass(frozen=True)
class _JointPlan:
    index: int
    parent: int
    prismatic: bool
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


@dataclass(frozen=True)
class _Plan:
    joints: tuple
    n: int
    kernels: dict = field(default_factory=dict)  # (base, loads, wrenches) → (kernel, buffer count, lines)
    token: int = field(default_factory=lambda: next(_plan_tokens))  # names the model to worker processes

    def kernel(self, base, loads: bool, wrenches: bool):
        key = (base, loads, wrenches)
        if key not in self.kernels:
            self.kernels[key] = _compile(_trace(self, base, loads, wrenches))
        return self.kernels[key]


_plans: dict = {}
_plan_tokens = itertools.count(1)


def _plan(model: RobotModel) -> _Plan:
    """Per-model constants of the fast kernel, cached while the model lives."""
    key = id(model)
    cached = _plans.get(key)
    if cached is not None and cached[0]() is model:
        return cached[1]
    n = model.n_joints
    align = [_aligning_rotation(model.axis[i]) for i in range(n)]
    joints = []
    # Depth-first order (parents before children, each subtree contiguous): the kernel finishes a
    # subtree's backward pass as soon as its forward pass is done, so only one root-to-leaf path of
    # body forces is alive at a time and the working set stays small on large trees.
    children = {k: [] for k in range(-1, n)}
    for k in model.forward_order:
        children[int(model.parent[k])].append(int(k))
    order, stack = [], list(reversed(children[-1]))
    while stack:
        k = stack.pop()
        order.append(k)
        stack.extend(reversed(children[k]))
    for i in order:
        p = int(model.parent[i])
        A = align[i]
        Ap = np.eye(3) if p < 0 else align[p]
        C = _snap(Ap.T @ model.joint_rotation[i] @ A)  # (this frame at q=0) in parent aligned coords
        t = Ap.T @ model.joint_translation[i]  # joint origin in parent aligned coords, m
        Ct = C.T
        tc = Ct @ t  # the same vector in this frame (t' = the text's p* at q = 0)
        c = A.T @ model.com[i]
        m = float(model.mass[i])
        h = m * c  # first moment of mass, kg·m
        inertia_com = A.T @ model.inertia[i] @ A
        Io = inertia_com + m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))  # parallel axes
        joints.append(_JointPlan(
            index=i, parent=p, prismatic=bool(model.is_prismatic[i]), Ct=Ct,
            L=np.hstack([Ct, -_skew(tc) @ Ct]), U=-_skew(tc), C=C, NC=np.hstack([C, _skew(t) @ C]),
            F=np.hstack([m * np.eye(3), -_skew(h)]), N=np.hstack([Io, _skew(h)]), H=-_skew(h), Io=Io,
            A=_snap(A), At=_snap(A.T), armature=float(model.armature[i])))
    plan = _Plan(tuple(joints), n)
    _plans[key] = (weakref.ref(model, lambda _, key=key: _plans.pop(key, None)), plan)
    return plan


class _Sym:
    """A traced (N,) array: an intermediate (``name`` None, given a buffer at compile time) or an
    input/output row of the block (``name`` set)."""

    __slots__ = ("id", "name")

    def __init__(self, id_, name=None):
        self.id = id_
        self.name = name


class _Neg:
    """The negation of a traced value, kept symbolic."""

    __slots__ = ("x",)

    def __init__(self, x):
        self.x = x


class _Tracer:
    """Records the kernel's element-wise operations once per model, folding zeros (None) and
    constants (floats), so the compiled kernel is straight-line numpy calls with ``out=`` buffers."""

    def __init__(self):
        self.code: list = []  # (ufunc name, output _Sym or output row name, operands)
        self.count = 0
        self.inputs: dict = {}

    def _new(self, name=None):
        self.count += 1
        return _Sym(self.count, name)

    def input(self, name):
        if name not in self.inputs:
            self.inputs[name] = self._new(name)
        return self.inputs[name]

    def _op(self, ufunc, *args):
        out = self._new()
        self.code.append((ufunc, out, args))
        return out

    # Values: None (zero), a float (constant over the block), a _Sym, or a _Neg (the negation of a
    # _Sym, never materialised: the operation that consumes it flips a sign instead).

    def neg(self, a):
        if a is None or isinstance(a, float):
            return None if a is None else -a
        return a.x if isinstance(a, _Neg) else _Neg(a)

    def add(self, a, b):
        if a is None:
            return b
        if b is None:
            return a
        if isinstance(a, float) and isinstance(b, float):
            return a + b
        if isinstance(a, _Neg) and isinstance(b, _Neg):
            return _Neg(self._op("add", a.x, b.x))
        if isinstance(a, _Neg):
            return self._op("subtract", b, a.x)
        if isinstance(b, _Neg):
            return self._op("subtract", a, b.x)
        return self._op("add", a, b)

    def sub(self, a, b):
        return self.add(a, self.neg(b))

    def mul(self, a, b):
        if a is None or b is None:
            return None
        if isinstance(a, float) and isinstance(b, float):
            return a * b
        if isinstance(a, float):
            a, b = b, a
        sign = False
        if isinstance(a, _Neg):
            a, sign = a.x, not sign
        if isinstance(b, _Neg):
            b, sign = b.x, not sign
        if isinstance(b, float):
            if sign:
                b, sign = -b, False
            if b == 1.0:
                return a
            if b == -1.0:
                return _Neg(a)
        out = self._op("multiply", a, b)
        return _Neg(out) if sign else out

    def lin(self, row, xs):
        """Σ row[k]·xs[k]: zero coefficients and zero values skipped, ±1 need no multiplication."""
        constant = 0.0
        terms = []
        for c, x in zip(row, xs):
            c = float(c)
            if c == 0.0 or x is None:
                continue
            if isinstance(x, float):
                constant += c * x
            else:
                terms.append((c, x))
        out = None
        for c, x in terms:
            out = self.add(out, self.mul(x, c))
        return self.add(out, constant if constant != 0.0 else None)

    def mat(self, matrix, xs):
        return [self.lin(row, xs) for row in matrix]

    def cross(self, a, b):
        return [self.sub(self.mul(a[1], b[2]), self.mul(a[2], b[1])),
                self.sub(self.mul(a[2], b[0]), self.mul(a[0], b[2])),
                self.sub(self.mul(a[0], b[1]), self.mul(a[1], b[0]))]

    def vadd(self, a, b):
        return [self.add(x, y) for x, y in zip(a, b)]

    def sincos(self, q):
        """sin q, cos q from one tan(q/2): s = 2t/(1+t²), c = (1−t²)/(1+t²) = 2/(1+t²) − 1. numpy's tan costs a
        fraction of its sin and cos; tan(q/2) of a double is finite, so no angle needs special care.
        Agrees with np.sin/np.cos to ~2e-16 absolute."""
        t = self._op("tan", self._op("multiply", q, 0.5))
        inv2 = self._op("divide", 2.0, self._op("add", self._op("multiply", t, t), 1.0))  # 2/(1+t²)
        return self._op("multiply", t, inv2), self._op("subtract", inv2, 1.0)

    def store(self, name, value):
        if isinstance(value, _Neg):
            self.code.append(("negate_to", name, (value.x,)))
        elif isinstance(value, _Sym):
            self.code.append(("copyto", name, (value,)))
        else:
            self.code.append(("fill", name, (0.0 if value is None else value,)))


def _trace(plan: _Plan, base, loads: bool, wrenches: bool) -> _Tracer:
    """The kernel's operations for one block. ``base``: −g per component, a float, None (zero) or
    "array" (a per-sample input)."""
    tr = _Tracer()
    base_acc = [tr.input(f"g_{k}") if b == "array" else b for k, b in enumerate(base)]
    state = {}  # body → (w, ẇ, v̇), aligned coordinates
    body_loads = {}  # body → (f, n): force and moment on the body from its parent, aligned coordinates
    trig = {}

    def finish(j):
        """The backward pass of body j, once its whole subtree has added its forces into it."""
        i, p = j.index, j.parent
        f, n = body_loads[i]
        # (3.26): τ_i = n_iᵀ z (revolute) or f_iᵀ z (prismatic), z = e_z here; armature·q̈ is the rotor's.
        along = f[2] if j.prismatic else n[2]
        tr.store(f"tau_{i}", tr.add(along, tr.mul(tr.input(f"qdd_{i}"), j.armature) if j.armature else None))
        if wrenches:
            for k in range(3):
                tr.store(f"fo_{i}_{k}", tr.lin(j.A[k], f))
                tr.store(f"mo_{i}_{k}", tr.lin(j.A[k], n))
        if p < 0:
            return
        if j.prismatic:  # the child's origin is z q further along the axis than at q = 0
            qi = tr.input(f"q_{i}")
            fr = f
            nr = [tr.sub(n[0], tr.mul(qi, f[1])), tr.add(n[1], tr.mul(qi, f[0])), n[2]]
        else:
            s, c = trig[i]

            def turn(v):  # Rz(q) v
                return [tr.sub(tr.mul(c, v[0]), tr.mul(s, v[1])), tr.add(tr.mul(s, v[0]), tr.mul(c, v[1])), v[2]]
            fr, nr = turn(f), turn(n)
        # (3.24): f_p += C f_i; (3.25): n_p += C n_i + p* × (C f_i), in the parent's aligned frame
        fp, np_ = body_loads[p]
        body_loads[p] = (tr.vadd(fp, tr.mat(j.C, fr)), tr.vadd(np_, tr.mat(j.NC, nr + fr)))
        pending[p] -= 1
        if pending[p] == 0:
            finish(by_index[p])

    by_index = {j.index: j for j in plan.joints}
    pending = {j.index: 0 for j in plan.joints}  # children whose subtree is not finished yet
    for j in plan.joints:
        if j.parent >= 0:
            pending[j.parent] += 1
    for j in plan.joints:
        i, p = j.index, j.parent
        w_p, dw_p, dv_p = state[p] if p >= 0 else ([None] * 3, [None] * 3, base_acc)
        qi, qdi, qddi = tr.input(f"q_{i}"), tr.input(f"qd_{i}"), tr.input(f"qdd_{i}")
        W = tr.mat(j.Ct, w_p)  # (3.13) the parent's w, in this joint's frame at q = 0
        D = tr.mat(j.Ct, dw_p)  # (3.14) the parent's ẇ
        # (3.18) the origin's acceleration from the parent's motion: v̇_p + ẇ_p × p* + w_p × (w_p × p*)
        acc = tr.vadd(tr.mat(j.L, list(dv_p) + list(dw_p)), tr.cross(W, tr.mat(j.U, W)))
        if j.prismatic:
            # (3.13), (3.14): w and ẇ pass through. (3.18) with p* = t' + z q adds ẇ × z q + w × (w × z q)
            # + 2 w × z q̇ + z q̈; written out with z = e_z, w × e_z = (w_y, −w_x, 0).
            w, dw = W, D
            two_qd = tr.mul(qdi, 2.0)
            dv = [tr.add(tr.add(acc[0], tr.mul(qi, tr.add(D[1], tr.mul(W[2], W[0])))), tr.mul(two_qd, W[1])),
                  tr.sub(tr.add(acc[1], tr.mul(qi, tr.sub(tr.mul(W[2], W[1]), D[0]))), tr.mul(two_qd, W[0])),
                  tr.add(tr.sub(acc[2], tr.mul(qi, tr.add(tr.mul(W[0], W[0]), tr.mul(W[1], W[1])))), qddi)]
        else:
            s, c = tr.sincos(qi)
            trig[i] = (s, c)

            def turn(v, s=s, c=c):  # Rz(q)ᵀ v
                return [tr.add(tr.mul(c, v[0]), tr.mul(s, v[1])), tr.sub(tr.mul(c, v[1]), tr.mul(s, v[0])), v[2]]
            wr = turn(W)
            w = [wr[0], wr[1], tr.add(wr[2], qdi)]  # (3.13): w_i = w_{i−1} + z q̇_i
            dr = turn(D)
            # (3.14): ẇ_i = ẇ_{i−1} + z q̈_i + w_{i−1} × z q̇_i
            dw = [tr.add(dr[0], tr.mul(wr[1], qdi)), tr.sub(dr[1], tr.mul(wr[0], qdi)), tr.add(dr[2], qddi)]
            dv = turn(acc)
        state[i] = (w, dw, dv)
        # (3.18), (3.19), (3.25) about the body origin: f = m v̇ + ẇ × h + w × (w × h),
        # n = I_o ẇ + w × (I_o w) + h × v̇, with h = m s̄ and I_o the inertia about the origin.
        f = tr.vadd(tr.mat(j.F, list(dv) + list(dw)), tr.cross(w, tr.mat(j.H, w)))
        n = tr.vadd(tr.mat(j.N, list(dw) + list(dv)), tr.cross(w, tr.mat(j.Io, w)))
        if loads:  # (3.24), (3.25) with the link's own load f_{n+1}, n_{n+1}
            f = tr.vadd(f, tr.mat(j.At, [tr.input(f"bf_{i}_{k}") for k in range(3)]))
            n = tr.vadd(n, tr.mat(j.At, [tr.input(f"bm_{i}_{k}") for k in range(3)]))
        body_loads[i] = (f, n)
        if pending[i] == 0:
            finish(j)

    return tr


_UFUNCS = {"add": "_add", "subtract": "_sub", "multiply": "_mul", "negative": "_neg", "tan": "_tan",
           "divide": "_div"}


def _compile(tr: _Tracer):
    """Straight-line Python over numpy ufuncs, with each intermediate given a scratch buffer by
    liveness (a buffer is reused as soon as its value is dead, so the working set stays small)."""
    code = tr.code
    used = set()
    live_code = []
    for instruction in reversed(code):  # drop operations whose result nobody reads
        kind, out, args = instruction
        if isinstance(out, _Sym) and out.id not in used:
            continue
        live_code.append(instruction)
        used.update(a.id for a in args if isinstance(a, _Sym))
    live_code.reverse()
    last = {}
    for k, (_, _, args) in enumerate(live_code):
        for a in args:
            if isinstance(a, _Sym):
                last[a.id] = k
    free: list = []
    buffer_of: dict = {}
    n_buffers = 0
    lines = []

    constants: dict = {}

    def operand(a):
        if isinstance(a, _Sym):
            return a.name if a.name is not None else f"w{buffer_of[a.id]}"
        # A 0-d array: numpy takes it faster than a Python float, and computes the same.
        return constants.setdefault(float(a), f"k{len(constants)}")
    for k, (kind, out, args) in enumerate(live_code):
        text = [operand(a) for a in args]
        for a in args:  # operands dead after this operation give their buffer to its result
            if isinstance(a, _Sym) and a.name is None and last[a.id] == k and a.id in buffer_of:
                free.append(buffer_of.pop(a.id))
        if kind == "copyto":
            lines.append(f"_copyto({out}, {text[0]})")
        elif kind == "negate_to":
            lines.append(f"_neg({text[0]}, {out})")
        elif kind == "fill":
            lines.append(f"{out}.fill({text[0]})")
        else:
            if free:
                slot = free.pop()
            else:
                slot = n_buffers
                n_buffers += 1
            buffer_of[out.id] = slot
            lines.append(f"{_UFUNCS[kind]}({', '.join(text)}, w{slot})")
    prelude = ["def kernel(q, qd, qdd, g, bf, bm, tau, fo, mo, W):"]
    if n_buffers:
        prelude.append("    " + ", ".join(f"w{k}" for k in range(n_buffers)) + ", = W")
    names = list(tr.inputs) + sorted({out for kind, out, _ in live_code if kind in ("copyto", "negate_to", "fill")})
    for name in names:  # q_3 = q[3]; bf_3_1 = bf[:, 3, 1]; fo_3_1 = fo[3, 1]; g_0 = g[0]
        array, *index = name.split("_")
        prelude.append(f"    {name} = {array}[{':, ' if array in ('bf', 'bm') else ''}{', '.join(index)}]")
    source = "\n".join(prelude + ["    " + line for line in lines]) + "\n"
    namespace = {"_add": np.add, "_sub": np.subtract, "_mul": np.multiply, "_neg": np.negative,
                 "_tan": np.tan, "_div": np.divide, "_copyto": np.copyto}
    namespace.update({name: np.array(value) for value, name in constants.items()})
    exec(compile(source, "<rnecli rnea kernel>", "exec"), namespace)
    return namespace["kernel"], n_buffers, len(lines)


def rnea(model: RobotModel, q_full, qd_full, qdd_full, *, gravity=DEFAULT_GRAVITY,
         body_force=None, body_moment=None, wrenches: bool = True, threads: int = 1, block: int = _BLOCK):
    """Recursive Newton–Euler on all moving joints (mimic joints as if independent), no friction.

    ``q_full``, ``qd_full``, ``qdd_full``: (T, n) rad, rad/s, rad/s² (m, m/s, m/s² if prismatic).
    ``gravity``: (3,) (or (T, 3)) m/s² in the base frame. ``body_force``/``body_moment``: (T, n, 3) or
    None, the load each body exerts on its environment (N, N·m about the body origin), body coordinates.
    Returns ``tau`` (T, n) including armature·q̈, and the joint reaction ``force``, ``moment`` (T, n, 3)
    exerted on each body by its parent, in body coordinates, moment about the body origin (None, None
    with ``wrenches=False``, which saves their cost).

    ``threads``: with 2 or more, the samples are shared between this process and ``threads`` − 1
    worker processes (started on first use, kept for later calls; inputs and outputs pass through
    shared memory) — see :mod:`rnecli._rnea_pool`. The result is bit-identical for any ``threads``
    and ``block``, and for any split of the samples into calls.
    """
    q_full = np.asarray(q_full, float)
    qd_full = np.asarray(qd_full, float)
    qdd_full = np.asarray(qdd_full, float)
    T, n = q_full.shape
    plan = _plan(model)
    g = np.asarray(gravity, float)
    tau = np.empty((T, n))
    force = moment = None
    if wrenches:
        force = np.empty((T, n, 3))
        moment = np.empty((T, n, 3))
    if T == 0 or n == 0:
        tau.fill(0.0)
        if wrenches:
            force.fill(0.0)
            moment.fill(0.0)
        return tau, force, moment
    block = max(1, int(block))
    starts = list(range(0, T, block))
    # Base: w_0 = ẇ_0 = 0 and v̇_0 = −g (gravity as a fictitious upward acceleration of the base).
    if g.ndim == 1:
        base = tuple(None if x == 0.0 else float(-x) for x in g)
    else:
        base = ("array",) * 3
    loads = body_force is not None
    kernel, n_buffers, _ = plan.kernel(base, loads, wrenches)
    g_array = None if g.ndim == 1 else g
    threads = max(1, int(threads))
    if threads > 1 and len(starts) > 1:
        from . import _rnea_pool

        if _rnea_pool.run(plan, (base, loads, wrenches), threads, block, (q_full, qd_full, qdd_full, g_array,
                                                                          body_force, body_moment),
                          (tau, force, moment)):
            return tau, force, moment
    workspaces = queue.SimpleQueue()
    for start in starts:
        _run_blocks(kernel, n_buffers, (q_full, qd_full, qdd_full, g_array, body_force, body_moment),
                    (tau, force, moment), start, min(start + block, T), block, workspaces)
    return tau, force, moment


def _run_blocks(kernel, n_buffers, inputs, outputs, start, stop, block, workspaces):
    """Run ``kernel`` on samples ``start:stop`` of ``inputs`` (q, q̇, q̈ (T, n), gravity (T, 3) or None,
    body force and moment (T, n, 3) or None), ``block`` samples at a time, into ``outputs`` (τ (T, n),
    joint force and moment (T, n, 3) or None). ``workspaces``: a queue of reusable scratch buffers."""
    q_full, qd_full, qdd_full, g, body_force, body_moment = inputs
    tau, force, moment = outputs
    n = tau.shape[1]
    for first in range(start, stop, block):
        last = min(first + block, stop)
        size = last - first
        try:
            ws = workspaces.get_nowait()
        except queue.Empty:
            ws = None
        if ws is None or ws[0].shape[0] != size:
            ws = [np.empty(size) for _ in range(n_buffers)]
        rows = [np.ascontiguousarray(a[first:last].T) for a in (q_full, qd_full, qdd_full)]
        g_rows = None if g is None else np.ascontiguousarray(-g[first:last].T)
        bf = bm = None
        if body_force is not None:
            bf, bm = body_force[first:last], body_moment[first:last]
        tau_rows = np.empty((n, size))
        f_rows = m_rows = None
        if force is not None:
            f_rows = np.empty((n, 3, size))
            m_rows = np.empty((n, 3, size))
        kernel(*rows, g_rows, bf, bm, tau_rows, f_rows, m_rows, ws)
        tau[first:last] = tau_rows.T
        if force is not None:
            force[first:last] = f_rows.transpose(2, 0, 1)
            moment[first:last] = m_rows.transpose(2, 0, 1)
        if size == block:
            workspaces.put(ws)


def start_workers(threads: int) -> None:
    """Start the worker processes that ``rnea(..., threads=threads)`` uses (they start on first use
    otherwise). Cheaper early in a program, while the process is small (see
    :func:`rnecli._rnea_pool.start`); a no-op for ``threads`` < 2 or when already started."""
    if int(threads) > 1:
        from . import _rnea_pool

        _rnea_pool.start(int(threads))


def friction_torque(model: RobotModel, qd_full: np.ndarray) -> np.ndarray:
    """(T, n) joint friction: viscous b_i q̇_i (3.26) plus Coulomb friction·sign(q̇_i)."""
    qd_full = np.asarray(qd_full, float)
    return model.damping * qd_full + model.friction * np.sign(qd_full)


def joint_friction(model: RobotModel, qd: np.ndarray) -> np.ndarray:
    """(T, dof) friction of the independent joints at independent-joint velocities ``qd`` (T, dof): every
    moving joint's viscous and Coulomb friction (:func:`friction_torque`), a mimic joint's acting on its
    master through its multiplier."""
    return reduce_mimic(model, friction_torque(model, expand_mimic(model, qd, derivative=True)))


def body_loads(model: RobotModel, wrenches: Sequence[ExternalWrench], T: int):
    """Sum external wrenches into per-body (T, n, 3) force and moment arrays, body coordinates.

    A wrench on a link fixed to a body is moved to the body origin: f_b = R f, n_b = R n + p × R f.
    Loads on links fixed to the base are carried by the base and change no joint torque.
    """
    force = np.zeros((T, model.n_joints, 3))
    moment = np.zeros((T, model.n_joints, 3))
    for wrench in wrenches:
        frame = model.frame(wrench.link)
        f = np.broadcast_to(np.asarray(wrench.force, float), (T, 3))
        m = np.broadcast_to(np.asarray(wrench.moment, float), (T, 3))
        if frame.body < 0:
            continue
        f_body = f @ frame.rotation.T
        force[:, frame.body] += f_body
        moment[:, frame.body] += m @ frame.rotation.T + _cross(frame.translation, f_body)
    return force, moment


def _check_series(name, array, T, dof):
    array = np.asarray(array, float)
    if array.ndim != 2 or array.shape != (T, dof):
        raise InputError(None, name, f"expected an array of shape ({T}, {dof}), got {array.shape}")
    return array


def inverse_dynamics(model: RobotModel, q, qd, qdd, *, gravity=DEFAULT_GRAVITY,
                     external_wrenches: Sequence[ExternalWrench] = (), friction: bool = True,
                     wrenches: bool = False, threads: int = 1) -> InverseDynamicsResult:
    """Joint generalised forces along a trajectory of the independent joints.

    ``q``, ``qd``, ``qdd``: (T, dof) in the model's independent-joint order (rad, rad/s, rad/s²;
    m, m/s, m/s² for prismatic joints). ``gravity``: (3,) m/s², base frame.
    ``friction``: add viscous b_i q̇_i and Coulomb friction·sign(q̇_i) (3.26).
    ``threads``: parallel workers for the dynamics (processes; same result for any number).
    Returns :class:`InverseDynamicsResult`.
    """
    q = np.asarray(q, float)
    if q.ndim != 2:
        raise InputError(None, "q", f"expected a (T, {model.dof}) array, got shape {q.shape}")
    T, dof = q.shape[0], model.dof
    q = _check_series("q", q, T, dof)
    qd = _check_series("qd", qd, T, dof)
    qdd = _check_series("qdd", qdd, T, dof)
    q_full = expand_mimic(model, q)
    qd_full = expand_mimic(model, qd, derivative=True)
    qdd_full = expand_mimic(model, qdd, derivative=True)
    body_force = body_moment = None
    if external_wrenches:
        body_force, body_moment = body_loads(model, external_wrenches, T)
    tau_full, force, moment = rnea(model, q_full, qd_full, qdd_full, gravity=gravity,
                                   body_force=body_force, body_moment=body_moment, wrenches=wrenches,
                                   threads=threads)
    if friction:
        tau_full = tau_full + friction_torque(model, qd_full)
    tau = reduce_mimic(model, tau_full)
    if not wrenches:
        return InverseDynamicsResult(tau)
    independent = model.independent
    return InverseDynamicsResult(tau, force[:, independent], moment[:, independent])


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
            world_p[:, i] = world_p[:, parent] + _mat_vec(world_R[:, parent], translation[:, i])
    return world_R, world_p


def energies(model: RobotModel, q, qd, *, gravity=DEFAULT_GRAVITY):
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
    prismatic = model.is_prismatic
    kinetic = 0.5 * (model.armature * qd_full**2).sum(axis=1)
    potential = np.zeros(T)
    g = np.asarray(gravity, float)
    for i in model.forward_order:
        parent = model.parent[i]
        R = rotation[:, i]
        a = model.axis[i]
        qd = qd_full[:, i, None]
        w_parent = np.zeros((T, 3)) if parent < 0 else _mat_t_vec(R, w[:, parent])
        v_parent = np.zeros((T, 3)) if parent < 0 else _mat_t_vec(R, v[:, parent])
        p = _mat_t_vec(R, translation[:, i])
        # (3.17): v_i = w × p* + v_{i−1} (+ z q̇ if prismatic), p* fixed in the parent
        v[:, i] = _cross(w_parent, p) + v_parent + (a * qd if prismatic[i] else 0.0)
        w[:, i] = w_parent + (0.0 if prismatic[i] else a * qd)  # (3.13)
        c = model.com[i]
        v_com = v[:, i] + _cross(w[:, i], c)
        Iw = w[:, i] @ model.inertia[i].T
        kinetic += 0.5 * model.mass[i] * (v_com * v_com).sum(axis=1) + 0.5 * (w[:, i] * Iw).sum(axis=1)
        com_world = world_p[:, i] + _mat_vec(world_R[:, i], np.broadcast_to(c, (T, 3)))
        potential -= model.mass[i] * (com_world @ g)
    return kinetic, potential
