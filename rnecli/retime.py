"""Time-optimal retiming of a geometric path under the robot's limits, with toppra.

A path is a list of joint-space waypoints (K, dof) without timing. It becomes a curve ``p(s)``: the
interpolating cubic spline (not-a-knot) through the waypoints, parameterised by chord length ``s``
(the cumulative Euclidean joint-space distance between consecutive waypoints, rad or m), so
consecutive duplicate waypoints are dropped first. Along it, ``q(t) = p(s(t))`` and

    q̇ = p'(s) ṡ,        q̈ = p'(s) s̈ + p''(s) ṡ²,

so every limit becomes a constraint linear in (s̈, ṡ²), which toppra's reachability analysis
(TOPP-RA) maximises ṡ against, grid point by grid point:

* joint velocity  |p'_j ṡ| ≤ v_j·velocity_scale               (an upper bound on ṡ²);
* joint acceleration  |p'_j s̈ + p''_j ṡ²| ≤ α_j;
* joint torque  τ_lo ≤ a(s) s̈ + b(s) ṡ² + c(s) ≤ τ_hi with effort·effort_scale limits, where
  a = M(q) p', b = M(q) p'' + C(q, p') p' and c = g(q) + loads + Coulomb·sign(p') come from our own
  batched Newton–Euler (``docs/method.md``, 3.13–3.26) over the whole grid at once:
  c = ID(q, 0, 0), a = ID(q, 0, p') − c, b = ID(q, p', p'') − c — three (N+1, dof) calls, the
  same coefficients toppra's ``JointTorqueConstraint`` would build with 3·(N+1) Python calls.
  Viscous damping b_i q̇_i is linear in ṡ, not ṡ², so it cannot enter this form: it is left out of
  the constraint (and reported).

toppra enforces the constraints only at the grid points. The output is the exact
constant-path-acceleration profile between grid points (s̈ constant on each grid interval, which is
what toppra's solution means; the same as toppra's ``ParametrizeConstAccel``, vectorised here), so
``q(t)`` stays exactly on the spline and passes through every waypoint. Between grid points a limit
can be exceeded by O(Δs²): after solving, every limit is checked at every output sample with our own
dynamics, and the grid is refined until no sample exceeds a limit (toppra gets the limits less
:data:`SAFETY`, 0.2 %, for room); if refinement stalls, samples within ``tolerance`` are accepted.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field
from typing import Sequence

import numpy as np

from . import defaults
from .dynamics import ExternalWrench, expand_mimic, inverse_dynamics, reduce_mimic
from .errors import InfeasibleError, InputError
from .model import RobotModel
from .streaming import Peak
from .trajectory import Trajectory

LIMIT_KINDS = ("velocity", "acceleration", "torque")
#: Consecutive waypoints closer than this (rad or m, Euclidean in joint space) are one waypoint.
DUPLICATE_TOLERANCE = 1e-9
#: Grid intervals of the first attempt (spread over the waypoint intervals by their length).
INITIAL_GRID_INTERVALS = 1000
#: How many times the grid may be doubled to bring every output sample within the limits.
MAX_REFINEMENTS = 4
#: toppra is given the limits × (1 − SAFETY), so that the O(Δs²) excursions between grid points
#: stay under the limits themselves (a later limit check then finds nothing to report).
SAFETY = 0.002
_UNBOUNDED_SD2 = 1e16  # ṡ² bound where no velocity limit applies (toppra's own JVEL_MAXSD²)


@dataclass(frozen=True)
class RetimeOptions:
    """How to retime, besides the torque model: the limits' scales, the acceleration limit of joints
    without one, whether torques are constrained, the output sample period ``dt`` (s) and the path
    speed at the ends (a fraction in [0, 1] of the fastest the velocity limits allow). The field names
    are the command-line options' (``--velocity-scale``...) and the keys of a retimed file's metadata."""

    velocity_scale: float = defaults.VELOCITY_SCALE
    acceleration_limit: float | None = None  # rad/s² or m/s²
    effort_scale: float = defaults.EFFORT_SCALE
    torque_limits: bool = defaults.TORQUE_LIMITS
    dt: float = defaults.RETIME_DT
    start_velocity: float = defaults.START_VELOCITY
    end_velocity: float = defaults.END_VELOCITY

    def record(self) -> dict:
        """The options as a retimed file's metadata records them (in this order)."""
        return asdict(self)


@dataclass(frozen=True)
class JointLimits:
    """Per independent joint, symmetric limits: velocity (rad/s or m/s), acceleration (rad/s² or
    m/s²), torque (N·m or N); ``inf`` where there is none. Scales are already applied."""

    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray


@dataclass
class RetimeResult:
    """A retimed path.

    ``trajectory``: samples every ``dt`` from 0 to ``duration`` (the last step may be shorter), with
    position, velocity and acceleration of the model's independent joints. ``duration`` (s);
    ``grid_size``: toppra's grid points; ``return_code``: toppra's, as text.
    ``utilisation[kind]`` (dof,): peak |value|/limit over the samples (``nan`` where a joint has
    no such limit) for ``velocity``, ``acceleration``, ``torque`` (the constraint's torque model:
    rigid body + loads + Coulomb) and ``torque_with_viscous`` (that plus viscous damping, which the
    constraint cannot include); ``peak_time[kind]`` (dof,) s, where each peak is.
    ``waypoint_times`` (K,): when the trajectory passes each distinct waypoint; ``kept_waypoints``:
    their row indices in the input. ``refinements``: grid doublings needed. ``effort`` (T, dof):
    the joint torques/forces the samples need, N·m or N (friction, viscous included, as set).
    """

    trajectory: Trajectory
    duration: float
    grid_size: int
    utilisation: dict
    peak_time: dict
    return_code: str
    waypoint_times: np.ndarray
    kept_waypoints: np.ndarray
    limits: JointLimits
    refinements: int = 0
    use_torque: bool = True
    profile: "PathProfile | None" = field(default=None, repr=False)
    effort: np.ndarray | None = field(default=None, repr=False)
    binding: list = field(default_factory=list)  # [BindingStretch]: which limit binds where
    peak_effort: np.ndarray | None = None  # (dof,) peak |effort| over the samples, N·m or N
    peak_effort_time: np.ndarray | None = None  # (dof,) s, when

    @property
    def joint_names(self) -> tuple:
        return self.trajectory.joint_names

    @property
    def peak_utilisation(self) -> float:
        """The largest utilisation of any constrained limit (the torque one as constrained)."""
        kinds = [k for k in LIMIT_KINDS if k != "torque" or self.use_torque]
        values = np.concatenate([self.utilisation[k] for k in kinds])
        return float(np.nanmax(values)) if np.isfinite(values).any() else float("nan")


# ----- the geometric path -------------------------------------------------------------------------


def distinct_waypoints(waypoints: np.ndarray, source: str | None = None):
    """Drop consecutive duplicates (closer than :data:`DUPLICATE_TOLERANCE`).

    Returns (kept waypoints (K', dof), their row indices). Raises :class:`InputError` for a path of
    fewer than two distinct points."""
    waypoints = np.asarray(waypoints, float)
    if waypoints.ndim != 2 or waypoints.shape[0] == 0:
        raise InputError(source, None, "expected at least two waypoints, got none")
    step = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    keep = np.concatenate([[True], step > DUPLICATE_TOLERANCE])
    # A run of duplicates keeps its first row; chord length between kept rows is then > 0.
    index = np.flatnonzero(keep)
    if index.size < 2:
        raise InputError(source, None, f"the path has {waypoints.shape[0]} waypoint(s) but only one distinct "
                         "point: there is nothing to retime (expected at least two different waypoints)")
    return waypoints[index], index


def chord_parameters(waypoints: np.ndarray) -> np.ndarray:
    """Path position of each waypoint: cumulative joint-space chord length, starting at 0."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))])


def make_grid(knots: np.ndarray, intervals: int) -> np.ndarray:
    """Grid points that contain every knot, with about ``intervals`` intervals in total spread over
    the knot intervals in proportion to their length (at least 2 per knot interval)."""
    lengths = np.diff(knots)
    per = np.maximum(2, np.ceil(intervals * lengths / lengths.sum()).astype(int))
    fractions = [np.arange(n) / n for n in per]
    grid = np.concatenate([knots[k] + lengths[k] * f for k, f in enumerate(fractions)] + [knots[-1:]])
    return grid


# ----- limits -------------------------------------------------------------------------------------


def joint_limits(model: RobotModel, *, velocity_scale: float = defaults.VELOCITY_SCALE,
                 acceleration_limit: float | None = None, effort_scale: float = defaults.EFFORT_SCALE,
                 source: str | None = None) -> JointLimits:
    """The limits of the independent joints as retiming uses them.

    Velocity: the model's (URDF/DH ``velocity``) × ``velocity_scale``. Acceleration: the model's
    (``acceleration`` in a params file) where given, else ``acceleration_limit`` for every other
    joint; every joint needs one. Torque: ``effort`` × ``effort_scale``. A mimic joint's velocity and
    acceleration limits constrain its master through the multiplier.
    """
    for name, value in (("--velocity-scale", velocity_scale), ("--effort-scale", effort_scale)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(None, name, f"expected a number > 0, got {value}")
    if acceleration_limit is not None and not (np.isfinite(acceleration_limit) and acceleration_limit > 0):
        raise InputError(None, "--acceleration-limit",
                         f"expected a number > 0 (rad/s² or m/s²), got {acceleration_limit}")
    acceleration = np.array(model.acceleration_limit, float)
    if acceleration_limit is not None:
        acceleration = np.where(np.isfinite(acceleration), acceleration, acceleration_limit)
    velocity = np.array(model.velocity_limit, float) * velocity_scale
    independent = model.independent
    # Fold mimic joints into their masters: |k q̇_master| ≤ v_mimic ⇔ |q̇_master| ≤ v_mimic/|k|.
    for m in np.flatnonzero(model.mimic_master >= 0):
        k = abs(model.mimic_multiplier[m])
        if k > 0:
            master = model.mimic_master[m]
            velocity[master] = min(velocity[master], velocity[m] / k)
            acceleration[master] = min(acceleration[master], acceleration[m] / k)
    velocity, acceleration = velocity[independent], acceleration[independent]
    missing = [model.independent_names[j] for j in np.flatnonzero(~np.isfinite(acceleration))]
    if missing:
        raise InputError(source, f"joint '{missing[0]}'",
                         f"no acceleration limit for {len(missing)} joint(s) ({', '.join(missing)}): URDF has "
                         "none, so pass --acceleration-limit VALUE (rad/s², m/s² for prismatic joints) or set "
                         "'acceleration' per joint (or at the top level) in the --params file")
    torque = np.array(model.effort_limit, float)[independent] * effort_scale
    return JointLimits(velocity, acceleration, torque)


# ----- dynamics along the path --------------------------------------------------------------------


def coulomb_torque(model: RobotModel, qd: np.ndarray) -> np.ndarray:
    """(T, dof) Coulomb friction friction·sign(q̇) of every moving joint, reduced to independent
    joints (a mimic joint's friction acts on its master through the multiplier)."""
    qd_full = expand_mimic(model, qd, derivative=True)
    return reduce_mimic(model, model.friction * np.sign(qd_full))


def torque_coefficients(model: RobotModel, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, *,
                        gravity=defaults.GRAVITY, external_wrenches: Sequence[ExternalWrench] = (),
                        coulomb: bool = True, direction_sign: np.ndarray | None = None):
    """Coefficients of τ = a s̈ + b ṡ² + c along a path, each (N+1, dof), from three batched N–E calls.

    ``q``, ``dq``, ``ddq``: p(s), p'(s), p''(s) at the grid points. With ``coulomb``, c includes
    friction·sign(q̇) with sign(q̇) = sign(p') (ṡ > 0), or ``direction_sign`` (N+1, dof) if given.
    """
    zeros = np.zeros_like(q)

    def tau(qd, qdd):
        return inverse_dynamics(model, q, qd, qdd, gravity=gravity, external_wrenches=external_wrenches,
                                friction=False).tau
    c = tau(zeros, zeros)  # g(q) + loads: the static term
    a = tau(zeros, dq) - c  # M(q) p'
    b = tau(dq, ddq) - c  # M(q) p'' + C(q, p') p'
    if coulomb:
        c = c + coulomb_torque(model, dq if direction_sign is None else direction_sign)
    return a, b, c


def _linear_constraint_class():
    """A toppra constraint ``lo ≤ a s̈ + b ṡ² + c ≤ hi`` from coefficient arrays computed by us
    (defined lazily: toppra is imported only when retiming)."""
    from toppra.constraint import DiscretizationType
    from toppra.constraint.linear_constraint import LinearConstraint, canlinear_colloc_to_interpolate

    class CoefficientConstraint(LinearConstraint):
        def __init__(self, gridpoints, a, b, c, lower, upper, label):
            super().__init__()
            keep = np.isfinite(upper) | np.isfinite(lower)
            self.gridpoints = np.asarray(gridpoints)
            self.a, self.b, self.c = a[:, keep], b[:, keep], c[:, keep]
            m = int(keep.sum())
            self.dof = a.shape[1]
            self.F = np.vstack([np.eye(m), -np.eye(m)])
            self.g = np.concatenate([upper[keep], -lower[keep]])
            self.identical = True
            self.label = label
            self.set_discretization_type(DiscretizationType.Interpolation)
            self._format_string = f"    {label} limits on {m} joints\n"

        def get_dof(self):
            return self.dof

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            if len(gridpoints) != len(self.gridpoints) or not np.array_equal(gridpoints, self.gridpoints):
                raise ValueError("coefficients were computed for another grid")
            # Interpolation: each grid interval's (s̈, ṡ²) must satisfy the limits at both ends.
            return canlinear_colloc_to_interpolate(self.a, self.b, self.c, self.F, self.g, None, None,
                                                   self.gridpoints, identical=True)

    class VelocityBound(LinearConstraint):
        """|p'_j(s)| ṡ ≤ v_j as an upper bound on ṡ² at every grid point."""

        def __init__(self, gridpoints, dq, vlim):
            super().__init__()
            self.gridpoints = np.asarray(gridpoints)
            self.dof = dq.shape[1]
            self.label = "velocity"
            with np.errstate(divide="ignore"):
                bound = np.where(np.isfinite(vlim) & (np.abs(dq) > 0), (vlim / np.abs(dq)) ** 2, np.inf)
            upper = np.minimum(bound.min(axis=1), _UNBOUNDED_SD2)
            self.xbound = np.column_stack([np.zeros_like(upper), upper])
            self._format_string = "    velocity limits\n"

        def get_dof(self):
            return self.dof

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return None, None, None, None, None, None, self.xbound

    return CoefficientConstraint, VelocityBound


# ----- the time profile ---------------------------------------------------------------------------


@dataclass
class PathProfile:
    """The solution along the path: grid ``s`` (N+1,), path speed ``sd`` (N+1,) at each grid point,
    the constant path acceleration ``u`` (N,) on each interval and the grid-point times ``t`` (N+1,)."""

    path: object  # the spline p(s): path(s, order) -> (…, dof)
    s: np.ndarray
    sd: np.ndarray
    u: np.ndarray
    t: np.ndarray

    @classmethod
    def from_solution(cls, path, s, sd):
        s = np.asarray(s, float)
        sd = np.maximum(np.asarray(sd, float), 0.0)
        x = sd * sd
        ds = np.diff(s)
        u = (x[1:] - x[:-1]) / (2.0 * ds)  # x_{k+1} = x_k + 2 u_k Δs_k
        mean_speed = sd[1:] + sd[:-1]
        if np.any(mean_speed <= 0):
            k = int(np.flatnonzero(mean_speed <= 0)[0])
            raise InfeasibleError("ErrZeroSpeed", "velocity",
                                  f"the limits allow no motion over path interval s = [{s[k]:.6g}, {s[k + 1]:.6g}]")
        dt = 2.0 * ds / mean_speed  # constant s̈ over Δs: Δt = 2Δs/(ṡ_k + ṡ_{k+1})
        return cls(path, s, sd, u, np.concatenate([[0.0], np.cumsum(dt)]))

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def evaluate(self, times):
        """(s, ṡ, s̈, q, q̇, q̈) at the given times (s), clipped to [0, duration]."""
        times = np.clip(np.asarray(times, float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, self.u.size - 1)
        tau = times - self.t[k]
        u = self.u[k]
        sd = np.maximum(self.sd[k] + u * tau, 0.0)
        s = np.clip(self.s[k] + self.sd[k] * tau + 0.5 * u * tau * tau, self.s[k], self.s[k + 1])
        dq, ddq = self.path(s, 1), self.path(s, 2)
        q = self.path(s)
        qd = dq * sd[:, None]
        qdd = dq * u[:, None] + ddq * (sd * sd)[:, None]
        return s, sd, u, q, qd, qdd


def check_sample_count(samples: int, duration: float, dt: float, dof: int | None = None) -> None:
    """Refuse, before allocating, an output of more than ``defaults.RETIME_MAX_SAMPLES`` samples
    (a tiny ``--dt`` on a long path): the samples, their derivatives and the torques checked at
    each are held in memory at once, ~``RETIME_BYTES_PER_SAMPLE`` bytes a sample."""
    if samples <= defaults.RETIME_MAX_SAMPLES:
        return
    need = samples * defaults.RETIME_BYTES_PER_SAMPLE
    raise InputError(None, "--dt", f"{dt:g} s over the {duration:.6g} s trajectory is {samples:,} samples, "
                     f"which would need ~{need / 2**30:.1f} GiB of memory; the limit is "
                     f"{defaults.RETIME_MAX_SAMPLES:,} samples: use a larger --dt")


def sample_times(duration: float, dt: float) -> np.ndarray:
    """0, dt, 2dt, … and the duration itself (a last step shorter than dt; a sample within 1e-6·dt
    of the end is moved onto it)."""
    n = int(np.floor(duration / dt + 1e-6))
    check_sample_count(n + 2, duration, dt)
    times = np.arange(n + 1) * dt
    if duration - times[-1] > 1e-6 * dt:
        times = np.append(times, duration)
    else:
        times[-1] = duration
    return times


# ----- the whole job ------------------------------------------------------------------------------


def _solve(toppra_mods, path, grid, constraints, sd_start, sd_end):
    algorithm = toppra_mods.algorithm
    instance = algorithm.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel")
    instance.compute_parameterization(sd_start, sd_end)
    data = instance.problem_data
    return data, data.return_code == algorithm.ParameterizationReturnCode.Ok


def retime(model: RobotModel, waypoints: np.ndarray, *, velocity_scale: float = defaults.VELOCITY_SCALE,
           acceleration_limit: float | None = None, effort_scale: float = defaults.EFFORT_SCALE,
           use_torque: bool = defaults.TORQUE_LIMITS, gravity=defaults.GRAVITY,
           external_wrenches: Sequence[ExternalWrench] = (), friction: bool = defaults.FRICTION,
           dt: float = defaults.RETIME_DT, start_velocity: float = defaults.START_VELOCITY,
           end_velocity: float = defaults.END_VELOCITY, tolerance: float = defaults.RETIME_TOLERANCE,
           grid_intervals: int = INITIAL_GRID_INTERVALS, source: str | None = None) -> RetimeResult:
    """The time-optimal trajectory along ``waypoints`` (K, dof; model independent-joint order).

    ``start_velocity``/``end_velocity``: path speed at the ends as a fraction in [0, 1] of the
    fastest the velocity limits allow there (0: at rest). ``friction``: Coulomb friction in the
    torque constraint (viscous damping cannot be; it is in ``utilisation['torque_with_viscous']``).
    ``tolerance``: how far above a limit an output sample may be when grid refinement cannot bring
    it under (0.005 = 0.5 %; normally every sample is at or under every limit).
    Raises :class:`InputError` for bad input and :class:`InfeasibleError` when no trajectory
    satisfies the limits.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(None, "--dt", f"expected a time step > 0 s, got {dt}")
    for name, value in (("--start-velocity", start_velocity), ("--end-velocity", end_velocity)):
        if not (np.isfinite(value) and 0.0 <= value <= 1.0):
            raise InputError(None, name, f"expected a fraction of the top path speed in [0, 1], got {value}")
    waypoints = np.asarray(waypoints, float)
    if waypoints.ndim != 2 or waypoints.shape[1] != model.dof:
        raise InputError(source, None, f"expected waypoints of shape (K, {model.dof}), got {waypoints.shape}")
    limits = joint_limits(model, velocity_scale=velocity_scale, acceleration_limit=acceleration_limit,
                          effort_scale=effort_scale, source=source)
    kept, kept_index = distinct_waypoints(waypoints, source)
    knots = chord_parameters(kept)

    import toppra  # slow (≈0.7 s): only here
    import toppra.algorithm  # noqa: F401
    logging.getLogger("toppra").setLevel(logging.ERROR)
    CoefficientConstraint, VelocityBound = _linear_constraint_class()
    path = toppra.SplineInterpolator(knots, kept, bc_type="not-a-knot")
    use_torque = use_torque and bool(np.isfinite(limits.torque).any())

    def constraints_on(grid):
        dq, ddq = path(grid, 1), path(grid, 2)
        room = 1.0 - SAFETY
        built = {"velocity": VelocityBound(grid, dq, room * limits.velocity),
                 "acceleration": CoefficientConstraint(grid, dq, ddq, np.zeros_like(dq), -room * limits.acceleration,
                                                       room * limits.acceleration, "acceleration")}
        if use_torque:
            sign = np.sign(dq)
            # At an end where the path is at rest q̇ = 0 exactly, and so is Coulomb friction.
            if start_velocity == 0.0:
                sign[0] = 0.0
            if end_velocity == 0.0:
                sign[-1] = 0.0
            a, b, c = torque_coefficients(model, path(grid), dq, ddq, gravity=gravity,
                                          external_wrenches=external_wrenches, coulomb=friction,
                                          direction_sign=sign)
            built["torque"] = CoefficientConstraint(grid, a, b, c, -room * limits.torque, room * limits.torque,
                                                    "torque")
        return built

    def end_speed(grid, fraction, at):
        if fraction == 0.0:
            return 0.0
        dq = path(grid[[at]], 1)
        top = float(np.sqrt(VelocityBound(grid[[at]], dq, limits.velocity).xbound[0, 1]))
        room = float(np.sqrt(VelocityBound(grid[[at]], dq, (1.0 - SAFETY) * limits.velocity).xbound[0, 1]))
        return min(fraction * top, room)  # a fraction of the true top speed, within what toppra is given

    intervals = int(grid_intervals)
    for refinement in range(MAX_REFINEMENTS + 1):  # noqa: B007 (the count of the last one is reported)
        grid = make_grid(knots, intervals)
        built = constraints_on(grid)
        sd_start, sd_end = end_speed(grid, start_velocity, 0), end_speed(grid, end_velocity, -1)
        data, ok = _solve(toppra, path, grid, list(built.values()), sd_start, sd_end)
        if not ok:
            raise _infeasible(toppra, path, grid, built, data, sd_start, sd_end, knots, kept_index, model,
                              limits, gravity, external_wrenches)
        profile = PathProfile.from_solution(path, grid, data.sd_vec)
        times = sample_times(profile.duration, dt)
        s, sd, u, q, qd, qdd = profile.evaluate(times)
        utilisation, peak_time, effort, ratios = _utilisation(model, times, q, qd, qdd, limits, gravity,
                                                              external_wrenches, friction)
        worst = max(np.nanmax(np.append(utilisation[k], 0.0)) for k in built)
        if worst <= 1.0:
            break
        intervals *= 2
    if worst > 1.0 + tolerance:
        raise InfeasibleError("ErrGrid", "grid", f"after {MAX_REFINEMENTS} grid refinements a sample is still "
                              f"{100 * (worst - 1):.2g} % over a limit (grid of {grid.size} points)")
    # + 0.0 turns the −0.0 of a joint at rest (ṡ = 0 times a negative p') into 0: the file says "0".
    q, qd, qdd, effort = q + 0.0, qd + 0.0, qdd + 0.0, effort + 0.0
    binding = binding_stretches(times, s / knots[-1], {k: ratios[k] for k in built}, model.independent_names)
    peak = Peak(model.dof, value=0.0, time=0.0)
    peak.update(np.abs(effort), times)
    trajectory = Trajectory(time=times, joint_names=model.independent_names, position=q, velocity=qd,
                            acceleration=qdd, source=source,
                            metadata={"retimed": True, "duration": profile.duration, "grid_size": int(grid.size)})
    waypoint_times = profile.t[np.searchsorted(grid, knots)]
    return RetimeResult(trajectory=trajectory, duration=profile.duration, grid_size=int(grid.size),
                        utilisation=utilisation, peak_time=peak_time, return_code=str(data.return_code.value),
                        waypoint_times=waypoint_times, kept_waypoints=kept_index, limits=limits,
                        refinements=refinement, use_torque=use_torque, profile=profile, effort=effort,
                        binding=binding, peak_effort=peak.value, peak_effort_time=peak.time)


def _utilisation(model, times, q, qd, qdd, limits, gravity, external_wrenches, friction):
    """Peak |value|/limit per joint over the samples, and when, for every limit kind."""
    rigid = inverse_dynamics(model, q, qd, qdd, gravity=gravity, external_wrenches=external_wrenches,
                             friction=False).tau
    coulomb = coulomb_torque(model, qd) if friction else 0.0
    constrained = rigid + coulomb
    with_viscous = (inverse_dynamics(model, q, qd, qdd, gravity=gravity, external_wrenches=external_wrenches,
                                     friction=True).tau if friction else constrained)
    series = {"velocity": (qd, limits.velocity), "acceleration": (qdd, limits.acceleration),
              "torque": (constrained, limits.torque), "torque_with_viscous": (with_viscous, limits.torque)}
    utilisation, peak_time, ratios = {}, {}, {}
    for kind, (values, limit) in series.items():
        peak = Peak(values.shape[1])
        ratios[kind] = np.abs(values) / np.where(np.isfinite(limit), limit, np.inf)
        peak.update(ratios[kind], times)
        utilisation[kind] = np.where(np.isfinite(limit), peak.value, np.nan)
        peak_time[kind] = peak.time
    return utilisation, peak_time, with_viscous, ratios


#: A sample is "at a limit" when its largest |value|/limit is at least this (toppra is given the
#: limits less SAFETY, and between grid points the profile dips slightly under them).
BINDING_THRESHOLD = 0.97
#: Stretches shorter than this fraction of the duration are folded into the one before them.
BINDING_MIN_FRACTION = 0.01


@dataclass(frozen=True)
class BindingStretch:
    """A stretch of the retimed path where one limit binds: from ``t_start`` to ``t_end`` (s), path
    fraction ``s_start`` to ``s_end`` (0 … 1 of the chord length), ``kind`` (velocity, acceleration,
    torque, or ``None`` where no limit is within 3 % of binding) of joint ``joint``, with its peak
    utilisation ``peak`` (|value|/limit) over the stretch."""

    t_start: float
    t_end: float
    s_start: float
    s_end: float
    kind: str | None
    joint: str | None
    peak: float


def binding_stretches(times: np.ndarray, s: np.ndarray, ratios: dict, names: Sequence[str]) -> list:
    """Which limit binds where: per sample the (kind, joint) of the largest |value|/limit among the
    constrained ``ratios`` (kind → (T, dof)), as runs of consecutive samples; runs shorter than
    :data:`BINDING_MIN_FRACTION` of the duration are folded into the run before them."""
    kinds = list(ratios)
    stacked = np.concatenate([np.nan_to_num(ratios[k], nan=0.0, posinf=0.0) for k in kinds], axis=1)
    best = np.argmax(stacked, axis=1)
    value = stacked[np.arange(stacked.shape[0]), best]
    label = np.where(value >= BINDING_THRESHOLD, best, -1)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(label)) + 1])
    ends = np.concatenate([starts[1:], [label.size]])
    runs: list[list] = []  # [start, end, label]
    shortest = BINDING_MIN_FRACTION * (times[-1] - times[0])
    for a, b in zip(starts, ends):
        lab = int(label[a])
        if runs and (runs[-1][2] == lab or times[b - 1] - times[a] < shortest):
            runs[-1][1] = b
        else:
            runs.append([a, b, lab])
    if len(runs) > 1 and times[runs[0][1] - 1] - times[0] < shortest:  # a short first run: into the next
        runs[1][0] = 0
        runs.pop(0)
    n = len(names)
    out = []
    for a, b, lab in runs:
        kind = None if lab < 0 else kinds[lab // n]
        joint = None if lab < 0 else names[lab % n]
        peak = float(stacked[a:b, lab].max()) if lab >= 0 else float(value[a:b].max())
        last = min(b, times.size - 1)  # the stretch ends where the next begins
        out.append(BindingStretch(float(times[a]), float(times[last]), float(s[a]), float(s[last]), kind, joint,
                                  peak))
    return out


def _infeasible(toppra, path, grid, built, data, sd_start, sd_end, knots, kept_index, model, limits, gravity,
                external_wrenches) -> InfeasibleError:
    """Why toppra found no trajectory: its return code, and the constraint that makes it fail."""
    code = data.return_code
    code_text = f"toppra: {code.name} ({code.value})"
    names = model.independent_names

    def where(k):
        s = grid[k]
        w = int(np.clip(np.searchsorted(knots, s, side="right") - 1, 0, knots.size - 2))
        frac = (s - knots[w]) / (knots[w + 1] - knots[w])
        return f"path position s = {s:.6g} ({100 * s / knots[-1]:.3g} % of the path, {frac:.2f} of the way from " \
               f"waypoint {kept_index[w] + 1} to {kept_index[w + 1] + 1})"

    if "torque" in built:
        # Holding still (s̈ = 0, ṡ = 0) must be possible for any motion: c(s) within the torque limits.
        static = inverse_dynamics(model, path(grid), np.zeros((grid.size, model.dof)),
                                  np.zeros((grid.size, model.dof)), gravity=gravity,
                                  external_wrenches=external_wrenches, friction=False).tau
        excess = np.abs(static) / limits.torque
        if np.nanmax(excess) > 1.0:
            k, j = np.unravel_index(np.nanargmax(excess), excess.shape)
            return InfeasibleError(code.name, "torque",
                                   f"no feasible time parameterisation ({code_text}); active constraint: torque "
                                   f"of joint '{names[j]}': holding still at {where(k)} alone needs "
                                   f"{static[k, j]:.6g} (gravity and loads) but its limit is ±{limits.torque[j]:.6g} "
                                   "(effort × --effort-scale)")
    failing = []
    for name, constraint in built.items():
        _, ok = _solve(toppra, path, grid, [constraint], sd_start, sd_end)
        if not ok:
            failing.append(name)
    K = getattr(data, "K", None)
    location = ""
    if K is not None:
        bad = np.flatnonzero(np.isnan(np.asarray(K, float)).any(axis=1))
        if bad.size:
            location = f", from {where(int(bad.max()))} backwards"
    if failing:
        active = " and ".join(failing) + (" (infeasible even alone)" if len(failing) == 1 else
                                          " (each infeasible even alone)")
    else:
        active = " + ".join(built) + " together (each alone is feasible)"
    ends = ""
    if sd_start > 0 or sd_end > 0:
        ends = "; --start-velocity/--end-velocity ask for motion at the ends"
        if K is not None and np.all(np.isfinite(K[0])) and sd_start**2 > K[0][1]:
            ends += (f": from the start speed asked the path cannot be followed to the end within the limits "
                     f"(at most {100 * np.sqrt(K[0][1]) / sd_start:.3g} % of that speed can)")
        ends += "; try lower values"
    return InfeasibleError(code.name, failing[0] if len(failing) == 1 else "combined",
                           f"no feasible time parameterisation ({code_text}); active constraint: {active}"
                           f"{location}{ends}")
