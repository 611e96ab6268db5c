"""Inverse dynamics of a :class:`~rnecli.model.RobotModel`, batched over time: the public entry points.

:func:`rnea` runs the compiled recursion (:mod:`rnecli.dynamics.recursion`) on all moving joints,
block by block (:mod:`rnecli.dynamics.blocks`), in this process or shared with worker processes
(:mod:`rnecli.dynamics.pool`). :func:`inverse_dynamics` is the trajectory-level call: independent
joints in and out (mimic joints expanded and reduced, :mod:`rnecli.dynamics.mimic`), external loads
on any link, viscous and Coulomb friction.

Arrays: per-joint series are (T, n); per-joint vectors (T, n, 3). The Python loops run over joints
only; every operation works on all samples of a block at once. SI units, radians.
"""

from __future__ import annotations

import queue
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .. import native
from ..columns import scale_columns
from ..defaults import GRAVITY
from ..errors import InputError
from ..model import RobotModel
from . import compiled_friction, pool
from .blocks import BLOCK, run_blocks
from .compiled import prepare as prepare_compiled
from .kinematics import cross_rows
from .mimic import expand_mimic, reduce_mimic
from .plan import plan_for
from .recursion import base_acceleration, kernel

DEFAULT_GRAVITY = GRAVITY  # m/s², in the base frame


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
class BaseMotion:
    """The motion of a floating base (:attr:`RobotModel.floating`), T samples.

    ``orientation`` (T, 4): unit quaternion x, y, z, w, the base axes in the world (gravity's frame);
    ``angular_velocity`` (T, 3) rad/s and ``angular_acceleration`` (T, 3) rad/s², base coordinates;
    ``linear_acceleration`` (T, 3) m/s²: d²/dt² of the base origin's world position, expressed in base
    coordinates (the classical acceleration; it does not depend on the base's linear velocity).
    ``position`` (T, 3) m, world, and ``linear_velocity`` (T, 3) m/s, base coordinates, do not enter
    the dynamics (zero if not given); they are carried for outputs and momenta.
    """

    orientation: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray
    angular_acceleration: np.ndarray
    position: np.ndarray | None = None
    linear_velocity: np.ndarray | None = None

    def coordinates(self, T: int):
        """The free-flyer coordinates (q (T, 7), q̇ (T, 6), q̈ (T, 6)) of :data:`rnecli.joints.FREE_FLYER`."""
        return tuple(np.hstack(parts) for parts in self.coordinate_parts(T))

    def coordinate_parts(self, T: int):
        """:meth:`coordinates` as column parts, not copied: ((position, orientation), (linear velocity,
        angular velocity), (linear acceleration, angular acceleration)); a part not given is a
        read-only zero view (no memory)."""
        def series(name, value, width):
            if value is None:
                return np.broadcast_to(0.0, (T, width))
            array = np.asarray(value, float)
            if array.shape != (T, width):
                raise InputError(None, f"base {name}", f"expected an array of shape ({T}, {width}), got {array.shape}")
            return array
        return ((series("position", self.position, 3), series("orientation", self.orientation, 4)),
                (series("linear velocity", self.linear_velocity, 3),
                 series("angular velocity", self.angular_velocity, 3)),
                (series("linear acceleration", self.linear_acceleration, 3),
                 series("angular acceleration", self.angular_acceleration, 3)))


@dataclass(frozen=True)
class InverseDynamicsResult:
    """``tau`` (T, dof): generalised force of each independent joint, N·m (revolute) or N
    (prismatic). With ``wrenches=True``, ``joint_force``/``joint_moment`` (T, dof, 3): the force (N)
    and moment (N·m, about the joint origin) that the parent exerts on the joint's child body
    (the text's f_i, n_i), in the child link's frame. With a floating base, ``base_force`` and
    ``base_moment`` (T, 3): the free flyer's generalised force, the wrench the world must apply to
    the base (N; N·m about the base origin), base coordinates."""

    tau: np.ndarray
    joint_force: np.ndarray | None = None
    joint_moment: np.ndarray | None = None
    base_force: np.ndarray | None = None
    base_moment: np.ndarray | None = None


def rnea(model: RobotModel, q_full, qd_full, qdd_full, *, gravity=DEFAULT_GRAVITY,
         body_force=None, body_moment=None, wrenches: bool = True, threads: int = 1, block: int = BLOCK,
         base: BaseMotion | None = None):
    """Recursive Newton–Euler on all moving joints (mimic joints as if independent), no friction.

    ``q_full``, ``qd_full``, ``qdd_full``: (T, n) rad, rad/s, rad/s² (m, m/s, m/s² if prismatic).
    ``gravity``: (3,) (or (T, 3)) m/s² in the base frame. ``body_force``/``body_moment``: (T, n, 3) or
    None, the load each body exerts on its environment (N, N·m about the body origin), body coordinates.
    Returns ``tau`` (T, n) including armature·q̈, and the joint reaction ``force``, ``moment`` (T, n, 3)
    exerted on each body by its parent, in body coordinates, moment about the body origin (None, None
    with ``wrenches=False``, which saves their cost).

    ``threads``: with 2 or more, the samples are shared between this process and ``threads`` − 1
    worker processes (started on first use, kept for later calls; inputs and outputs pass through
    shared memory) — see :mod:`rnecli.dynamics.pool`. The result is bit-identical for any ``threads``
    and ``block``, and for any split of the samples into calls.

    A floating base (``model.floating``) needs ``base``, its motion; ``gravity`` is then in the world
    frame, the body loads have n + 1 rows (the last: the base body's), and ``tau`` is (T, n + 6): its
    last six columns are the base's generalised force (force, moment about the base origin; base
    coordinates). With ``threads`` ≥ 2 it is shared with the worker processes like any other call.
    """
    q_full = np.asarray(q_full, float)
    qd_full = np.asarray(qd_full, float)
    qdd_full = np.asarray(qdd_full, float)
    T, n = q_full.shape
    plan = plan_for(model)
    g = np.asarray(gravity, float)
    width = n
    q_in: np.ndarray | tuple = q_full
    qd_in: np.ndarray | tuple = qd_full
    qdd_in: np.ndarray | tuple = qdd_full
    if model.floating:
        if base is None:
            raise InputError(model.source, "floating base", "its motion is needed (rnea(..., base=BaseMotion(...)))")
        # The free flyer's coordinates follow the joints' (the kernel's q_{n+k}, qd_{n+k}, tau_{n+k}),
        # as column parts: each block is transposed from both into one row array, so the whole log is
        # never copied into one wider array first (that copy was a quarter of a floating call's time).
        q_base, qd_base, qdd_base = base.coordinate_parts(T)
        q_in, qd_in, qdd_in = (q_full, *q_base), (qd_full, *qd_base), (qdd_full, *qdd_base)
        width = n + 6
    tau = np.empty((T, width))
    force = moment = None
    if wrenches:
        force = np.empty((T, n, 3))
        moment = np.empty((T, n, 3))
    if T == 0 or width == 0:
        tau.fill(0.0)
        if force is not None and moment is not None:
            force.fill(0.0)
            moment.fill(0.0)
        return tau, force, moment
    block = max(1, int(block))
    starts = list(range(0, T, block))
    # Base: w_0 = ẇ_0 = 0 and v̇_0 = −g (gravity as a fictitious upward acceleration of the base).
    base_input = base_acceleration(g)
    loads = body_force is not None
    compiled = kernel(plan, base_input, loads, wrenches)
    prepare_compiled(compiled, T)  # its machine-code form, if worth having (rnecli.dynamics.compiled)
    inputs = (q_in, qd_in, qdd_in, None if g.ndim == 1 else g, body_force, body_moment)
    outputs = (tau, force, moment)
    threads = max(1, int(threads))
    if threads > 1 and len(starts) > 1:
        if pool.run(plan, (base_input, loads, wrenches), threads, block, inputs, outputs):
            return tau, force, moment
    workspaces: queue.SimpleQueue = queue.SimpleQueue()
    # One call for the whole range (run_blocks goes block by block itself): the compiled kernel is
    # chosen by the work of the call, which one block alone would never reach.
    run_blocks(compiled, inputs, outputs, 0, T, block, workspaces)
    return tau, force, moment


def start_workers(threads: int) -> None:
    """Start the worker processes that ``rnea(..., threads=threads)`` uses (they start on first use
    otherwise). Cheaper early in a program, while the process is small (see
    :func:`rnecli.dynamics.pool.start`); a no-op for ``threads`` < 2 or when already started."""
    if int(threads) > 1:
        pool.start(int(threads))


def friction_torque(model: RobotModel, qd_full: np.ndarray, coulomb_velocity: float = 0.0) -> np.ndarray:
    """(T, n) joint friction: viscous b_i q̇_i (3.26) plus Coulomb friction·sign(q̇_i), or with
    ``coulomb_velocity`` V > 0 (rad/s or m/s) the smooth friction·tanh(q̇_i/V) (3.62)."""
    return _friction(np.asarray(qd_full, float), model.damping, model.friction, coulomb_velocity)


def _friction(qd: np.ndarray, damping, friction, coulomb_velocity: float = 0.0) -> np.ndarray:
    """:func:`friction_torque` for viscous coefficients ``damping`` and Coulomb ``friction`` (n,)."""
    # b·q̇ + c·shape, the products in wide rows (scale_columns: the same bits as broadcasting).
    viscous = scale_columns(qd, damping)
    coulomb = scale_columns(coulomb_shape(qd, coulomb_velocity), friction)
    return np.add(viscous, coulomb, out=viscous)


def coulomb_shape(qd: np.ndarray, coulomb_velocity: float = 0.0) -> np.ndarray:
    """sign(q̇), or tanh(q̇/V) for V = ``coulomb_velocity`` > 0 (3.62): near zero velocity, noise that
    flips the sign of q̇ then moves the friction by ≈ 2·friction·|q̇|/V instead of 2·friction."""
    if coulomb_velocity > 0:
        return np.tanh(np.asarray(qd, float) / coulomb_velocity)
    return np.sign(qd)


def _with_friction(model: RobotModel, tau: np.ndarray, qd: np.ndarray, coulomb_velocity: float) -> np.ndarray:
    """``tau + friction_torque(model, qd, coulomb_velocity)``, bit for bit: by the compiled friction in
    place (``tau``, the kernel's fresh output, is not shared) when it is there, for the sign form. Only
    on a C-contiguous ``tau`` (a fixed base's): the result then has the layout numpy's sum would give
    it, and a matrix product downstream (whose rounding can depend on the layout) the same bits."""
    if coulomb_velocity <= 0 and tau.flags.c_contiguous:
        add = FRICTION.for_rows(tau.shape[0])
        if add is not None and add(tau, qd, model.damping, model.friction):
            return tau
    return tau + friction_torque(model, qd, coulomb_velocity)


def _check_friction(add: compiled_friction.Friction) -> bool:
    """Whether ``add`` gives the numpy path's bits, on velocities of ±0, NaN and both signs and on torques
    of ±0, with strided arrays."""
    T, n = 40, 4
    k = np.arange(T * n, dtype=float).reshape(T, n)
    qd = np.asfortranarray(np.sin(0.77 * k) * 3.0)
    qd[3], qd[4], qd[5, 1] = 0.0, -0.0, np.nan
    tau = np.cos(0.31 * k) * 10.0
    tau[6:9] = [0.0, -0.0, 0.0, -0.0]
    damping, friction = np.array([0.0, 0.25, 1.5, -0.0]), np.array([0.0, 0.7, 0.0, 2.0])
    expected = tau + _friction(qd, damping, friction)
    got = np.asfortranarray(tau)
    if not add(got, qd, damping, friction):
        return False
    nan = np.isnan(expected)
    return bool((nan == np.isnan(got)).all() and np.array_equal(expected[~nan].view(np.int64),
                                                                  got[~nan].view(np.int64)))


#: The compiled friction (:mod:`.compiled_friction`), for long calls (auto mode: see
#: :class:`rnecli.native.FixedLibrary`).
FRICTION = native.FixedLibrary(compiled_friction.TEXT, what="compiled friction", version=compiled_friction.FORMAT,
                               load=compiled_friction.load, check=_check_friction)


def joint_friction(model: RobotModel, qd: np.ndarray, coulomb_velocity: float = 0.0) -> np.ndarray:
    """(T, dof) friction of the independent joints at independent-joint velocities ``qd`` (T, dof): every
    moving joint's viscous and Coulomb friction (:func:`friction_torque`), a mimic joint's acting on its
    master through its multiplier."""
    return reduce_mimic(model, friction_torque(model, expand_mimic(model, qd, derivative=True), coulomb_velocity))


def body_loads(model: RobotModel, wrenches: Sequence[ExternalWrench], T: int):
    """Sum external wrenches into per-body (T, n, 3) force and moment arrays, body coordinates.

    A wrench on a link fixed to a body is moved to the body origin: f_b = R f, n_b = R n + p × R f.
    Loads on links fixed to the base are carried by the base and change no joint torque.
    With a floating base the arrays have one more row, the base body's (index n), which then carries
    the loads on links fixed to the base.
    """
    n = model.n_joints
    force = np.zeros((T, n + model.floating, 3))
    moment = np.zeros((T, n + model.floating, 3))
    for wrench in wrenches:
        frame = model.frame(wrench.link)
        f = np.broadcast_to(np.asarray(wrench.force, float), (T, 3))
        m = np.broadcast_to(np.asarray(wrench.moment, float), (T, 3))
        body = frame.body if frame.body >= 0 else n
        if body == n and not model.floating:
            continue
        f_body = f @ frame.rotation.T
        force[:, body] += f_body
        moment[:, body] += m @ frame.rotation.T + cross_rows(frame.translation, f_body)
    return force, moment


def _check_series(name, array, T, dof):
    array = np.asarray(array, float)
    if array.ndim != 2 or array.shape != (T, dof):
        raise InputError(None, name, f"expected an array of shape ({T}, {dof}), got {array.shape}")
    return array


def inverse_dynamics(model: RobotModel, q, qd, qdd, *, gravity=DEFAULT_GRAVITY,
                     external_wrenches: Sequence[ExternalWrench] = (), friction: bool = True,
                     wrenches: bool = False, threads: int = 1, coulomb_velocity: float = 0.0,
                     base: BaseMotion | None = None) -> InverseDynamicsResult:
    """Joint generalised forces along a trajectory of the independent joints.

    ``q``, ``qd``, ``qdd``: (T, dof) in the model's independent-joint order (rad, rad/s, rad/s²;
    m, m/s, m/s² for prismatic joints). ``gravity``: (3,) m/s², base frame.
    ``friction``: add viscous b_i q̇_i and Coulomb friction·sign(q̇_i) (3.26); with
    ``coulomb_velocity`` V > 0 (rad/s or m/s), the smooth Coulomb friction·tanh(q̇_i/V) (3.62).
    ``threads``: parallel workers for the dynamics (processes; same result for any number).
    ``base``: a floating base's motion (needed when ``model.floating``; ``gravity`` is then in the world).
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
                                   threads=threads, base=base)
    base_force = base_moment = None
    if model.floating:  # the free flyer's six columns follow the joints'
        n = model.n_joints
        base_force, base_moment = tau_full[:, n:n + 3], tau_full[:, n + 3:n + 6]
        tau_full = tau_full[:, :n]
    if friction:
        tau_full = _with_friction(model, tau_full, qd_full, coulomb_velocity)
    tau = reduce_mimic(model, tau_full)
    if not wrenches or force is None or moment is None:
        return InverseDynamicsResult(tau, base_force=base_force, base_moment=base_moment)
    independent = model.independent
    return InverseDynamicsResult(tau, force[:, independent], moment[:, independent], base_force, base_moment)
