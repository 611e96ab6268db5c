"""The traced recursive Newton–Euler algorithm: one forward and one backward pass over a kinematic tree.

This is the moving-frames recursion of ``docs/method.md`` (equations 3.13–3.26), generalised to a
tree: each body's velocities and accelerations come from its parent's, and each body's force and
moment are added into its parent's in the backward pass. It is written once, over symbolic values
(:mod:`rnecli.tracer`), for one block of samples, and each body's joint kind (:mod:`rnecli.joints`)
supplies the joint's own part of each step. Tracing it once per model and variant records the
element-wise numpy calls; compiled, they are one straight-line Python function (:func:`kernel`, whose
text :func:`kernel_source` returns) that :mod:`rnecli.dynamics.blocks` runs on every block.

Frames: everything of body ``i`` is expressed in its aligned frame (:mod:`rnecli.dynamics.plan`),
whose origin is on joint ``i``'s axis (the text's frame ``i-1`` origin, where ``z_{i-1}`` is the joint
axis); so the text's ``p_i^*`` (origin to origin, fixed in the body that carries it) is the joint
placement's translation expressed in the child's coordinates, and ``p_i^* + s̄_i`` is the centre of
mass. Gravity is a fictitious acceleration of the base: ω_0 = ω̇_0 = 0, v̇_0 = −g.

Every sample goes through the same sequence of IEEE operations whatever its position, the block
size or the thread count (only element-wise ufuncs: no BLAS reductions, whose kernels differ at
block edges), so results are bit-identical however a trajectory is split.
"""

from __future__ import annotations

import numpy as np

from ..defaults import GRAVITY
from ..model import RobotModel
from ..tracer import Kernel, Program, Scalar, Vec, compile_program, cross
from .plan import Plan, plan_for


def base_acceleration(gravity) -> tuple:
    """The kernel's base input, v̇_0 = −g per component: a float, None (zero), or "array" for all three
    components of a per-sample (T, 3) gravity (an input of the kernel)."""
    g = np.asarray(gravity, float)
    if g.ndim == 1:
        return tuple(None if x == 0.0 else float(-x) for x in g)
    return ("array",) * 3


def trace(plan: Plan, base, loads: bool, wrenches: bool) -> Program:
    """The kernel's operations for one block. ``base``: see :func:`base_acceleration`. ``loads``: the
    bodies' own loads are inputs (``bf``, ``bm``); ``wrenches``: the joint reaction wrenches are
    outputs (``fo``, ``mo``) besides τ."""
    program = Program()
    g = Vec(*(program.input(f"g_{k}") if b == "array" else b for k, b in enumerate(base)))
    zero = Vec.zero()
    state: dict = {}  # body → (ω, ω̇, v̇), aligned coordinates
    body_loads: dict = {}  # body → (f, n): force and moment on the body from its parent, aligned coordinates
    motions: dict = {}  # body → what its joint kind's backward step needs (e.g. the joint's rotation)
    by_index = {j.index: j for j in plan.joints}
    pending = {j.index: 0 for j in plan.joints}  # children whose subtree is not finished yet
    for j in plan.joints:
        if j.parent >= 0:
            pending[j.parent] += 1

    def finish(j):
        """The backward pass of body j, once its whole subtree has added its forces into it, then of
        each ancestor this completes. A loop, not recursion (the same operations in the same order):
        a 1000-joint chain would exceed Python's recursion limit."""
        while True:
            i, p = j.index, j.parent
            f, n = body_loads[i]
            if j.kind.nv != 1:  # a floating base: its generalised force is its wrench, tau_{n+k} (it has no parent)
                for k, component in enumerate(j.kind.generalised_force(f, n)):
                    program.store(f"tau_{i + k}", component)
                return
            # (3.26): τ_i = Sᵀ (n_i, f_i), plus armature·q̈_i, the rotor's inertia (friction is added outside)
            (tau,) = j.kind.generalised_force(f, n)
            if j.armature:
                tau = tau + program.input(f"qdd_{i}") * j.armature
            program.store(f"tau_{i}", tau)
            if wrenches:  # the reaction on the body, in body coordinates: A f, A n
                for k in range(3):
                    program.store(f"fo_{i}_{k}", j.A[k] @ f)
                    program.store(f"mo_{i}_{k}", j.A[k] @ n)
            if p < 0:
                return
            fr, nr = j.kind.backward(motions[i], f, n)  # in this joint's frame at q = 0
            # (3.24): f_p += C f_i; (3.25): n_p += C n_i + p* × (C f_i), in the parent's aligned frame
            f_p, n_p = body_loads[p]
            body_loads[p] = (f_p + j.C @ fr, n_p + j.NC @ Vec(*nr, *fr))
            pending[p] -= 1
            if pending[p] != 0:
                return
            j = by_index[p]

    for j in plan.joints:
        i, p = j.index, j.parent
        w_p, dw_p, dv_p = state[p] if p >= 0 else (zero, zero, g)
        q: Scalar | Vec
        qd: Scalar | Vec
        qdd: Scalar | Vec
        if j.kind.nq == 1:
            q, qd, qdd = program.input(f"q_{i}"), program.input(f"qd_{i}"), program.input(f"qdd_{i}")
        else:  # a floating base, body n: its coordinates follow the joints' (q_{n+k}, qd_{n+k}, qdd_{n+k})
            q = program.inputs_of(f"q_{i + k}" for k in range(j.kind.nq))
            qd = program.inputs_of(f"qd_{i + k}" for k in range(j.kind.nv))
            qdd = program.inputs_of(f"qdd_{i + k}" for k in range(j.kind.nv))
        W = j.Ct @ w_p  # (3.13) the parent's ω, in this joint's frame at q = 0
        D = j.Ct @ dw_p  # (3.14) the parent's ω̇
        # (3.18) the origin's acceleration from the parent's motion: v̇_p + ω̇_p × p* + ω_p × (ω_p × p*)
        acc = j.L @ Vec(*dv_p, *dw_p) + cross(W, j.U @ W)
        # (3.13), (3.14), (3.18): the joint's own motion, by its kind
        w, dw, dv, motions[i] = j.kind.forward(W, D, acc, q, qd, qdd)
        state[i] = (w, dw, dv)
        # (3.18), (3.19), (3.25) about the body origin: f = m v̇ + ω̇ × h + ω × (ω × h),
        # n = I_o ω̇ + ω × (I_o ω) + h × v̇, with h = m s̄ and I_o the inertia about the origin.
        f = j.F @ Vec(*dv, *dw) + cross(w, j.H @ w)
        n = j.N @ Vec(*dw, *dv) + cross(w, j.Io @ w)
        if loads:  # (3.24), (3.25) with the link's own load f_{n+1}, n_{n+1}
            f = f + j.At @ program.inputs_of(f"bf_{i}_{k}" for k in range(3))
            n = n + j.At @ program.inputs_of(f"bm_{i}_{k}" for k in range(3))
        body_loads[i] = (f, n)
        if pending[i] == 0:
            finish(j)

    return program


def kernel(plan: Plan, base, loads: bool, wrenches: bool) -> Kernel:
    """The compiled kernel of ``plan`` for one variant, traced and compiled on first use (cached in the plan)."""
    key = (base, loads, wrenches)
    if key not in plan.kernels:
        plan.kernels[key] = compile_program(trace(plan, base, loads, wrenches))
    return plan.kernels[key]


def kernel_source(model: RobotModel, *, gravity=GRAVITY, loads: bool = False, wrenches: bool = True) -> str:
    """The Python source of the compiled kernel that ``rnea`` runs for ``model`` with this ``gravity``
    ((3,) m/s², or a (T, 3) array for per-sample gravity), body ``loads`` and joint ``wrenches`` outputs:
    one numpy call per line on rows of a block of samples (``q_3`` is joint 3's positions, ``w7`` a
    scratch buffer, ``k0`` a constant)."""
    return kernel(plan_for(model), base_acceleration(gravity), bool(loads), bool(wrenches)).source
