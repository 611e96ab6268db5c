"""Excitation trajectories for identification: a periodic finite Fourier series per joint whose
base-parameter regressor is as well conditioned as the limits allow.

Per independent joint j, with ω_l = 2π l / period (l = 1 … H):

    q_j(t) = pose_j + s Σ_l (a_jl / ω_l) sin(ω_l t) − (b_jl / ω_l) (cos(ω_l t) − 1)

so q(0) = pose; q̇(0) = s Σ_l a_jl and q̈(0) = s Σ_l b_jl ω_l are made zero by solving for a_jH and b_jH.
Being periodic, it is at rest at the pose again after every period: the trajectory (``duration`` a
whole number of periods) starts and ends at rest. The amplitude s is the largest that keeps every
sample within the position limits, |q̇| ≤ velocity limit · scale and |q̈| ≤ the acceleration limit,
and, when asked, |τ| ≤ effort limit · torque scale (τ by rnecli's own inverse dynamics, friction and a
``--params`` payload included) and every link origin at least ``clearance`` above the plane
z = ``floor_height`` of the base frame (links fixed to the base are not moved by any joint and are
left out). Infeasible constraints — the pose at rest already violates them — are bad input.

The free coefficients minimise log cond(Y_B) (R.11): the condition number of the base-parameter
regressor, columns scaled to unit norm (:func:`rnecli.identify.condition_number`), over one period,
plus a smooth penalty on the torque and floor constraints at the kinematic amplitude (so the search
prefers shapes that need no amplitude cut), by scipy's L-BFGS-B with gradients by finite differences
evaluated as one batch (every perturbed trajectory stacked along time through one regressor call),
from the best of many random starts, within a time budget. The baseline reported beside it is honest:
the median condition number of several random series of the same form, each scaled to the same limits.
SI units, radians; time in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import defaults
from .errors import InputError
from .model import RobotModel


@dataclass(frozen=True)
class ExciteOptions:
    harmonics: int = defaults.EXCITE_HARMONICS
    period: float = defaults.EXCITE_PERIOD  # s
    duration: float | None = None  # s, rounded up to whole periods; None: one period
    rate: float = defaults.EXCITE_RATE  # Hz
    pose: dict | None = None  # joint name → rad or m (default: the middle of the position range, else 0)
    velocity_scale: float = 1.0
    acceleration_limit: float | None = None  # for joints without one (rad/s², m/s²)
    torque_limits: bool = False  # |τ| ≤ effort limit · torque_scale (joints without an effort limit: free)
    torque_scale: float = 1.0
    floor_height: float | None = None  # m, z of a plane in the base frame every link origin stays above
    clearance: float = 0.0  # m, above the floor
    starts: int = defaults.EXCITE_STARTS
    iterations: int = defaults.EXCITE_ITERATIONS
    budget: float = defaults.EXCITE_BUDGET  # s of optimisation
    random_draws: int = defaults.EXCITE_RANDOM_DRAWS
    seed: int = 0


@dataclass
class Excitation:
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    condition_number: float
    random_condition_number: float  # median of random Fourier series scaled to the same limits
    scale: float
    random_condition_numbers: tuple[float, ...] = ()
    limited_by: str = ""  # which constraint set the amplitude


class _Series:
    """The Fourier series of ``dof`` joints on the samples of one period."""

    def __init__(self, dof: int, harmonics: int, period: float, rate: float):
        if harmonics < 2:
            raise InputError(None, "--harmonics", f"expected at least 2 (rest at both ends takes one), got {harmonics}")
        self.dof, self.H = dof, harmonics
        n = max(int(round(period * rate)), 8)
        self.t = np.arange(n + 1) / rate
        self.w = 2 * np.pi * np.arange(1, harmonics + 1) / period
        phase = np.outer(self.t, self.w)
        self.sin, self.cos = np.sin(phase), np.cos(phase)
        self.ends = np.zeros(self.t.size, dtype=bool)
        self.ends[[0, -1]] = True

    @property
    def n_free(self) -> int:
        return 2 * self.dof * (self.H - 1)

    def coefficients(self, x: np.ndarray):
        """(a, b) (…, dof, H) of free numbers x (…, n_free)."""
        x = np.asarray(x).reshape(x.shape[:-1] + (2, self.dof, self.H - 1))
        xa, xb = x[..., 0, :, :], x[..., 1, :, :]
        a = np.concatenate([xa, -xa.sum(axis=-1, keepdims=True)], axis=-1)  # Σ a = 0: q̇(0) = 0
        b_last = -(xb * self.w[:-1]).sum(axis=-1, keepdims=True) / self.w[-1]  # Σ b ω = 0: q̈(0) = 0
        return a, np.concatenate([xb, b_last], axis=-1)

    def motion(self, x: np.ndarray, rows=slice(None)):
        """Unit-amplitude offsets from the pose and their derivatives, (…, T, dof) each, on the samples
        ``rows`` of the period, for x (…, n_free)."""
        a, b = self.coefficients(x)
        w = self.w
        sin, cos = self.sin[rows], self.cos[rows]
        q = np.einsum("th,...dh->...td", sin, a / w) - np.einsum("th,...dh->...td", cos - 1.0, b / w)
        qd = np.einsum("th,...dh->...td", cos, a) + np.einsum("th,...dh->...td", sin, b)
        qdd = np.einsum("th,...dh->...td", sin * w, -a) + np.einsum("th,...dh->...td", cos * w, b)
        # At rest at both ends exactly, not to rounding: the Coulomb column sign(q̇) of a rounding-noise q̇
        # would flip at random and make the condition number a noisy function of x.
        ends = self.ends[rows]
        qd[..., ends, :] = 0.0
        qdd[..., ends, :] = 0.0
        return q, qd, qdd


def _limits(model: RobotModel, options: ExciteOptions, pose: np.ndarray):
    idx = model.independent
    lower, upper = model.lower[idx], model.upper[idx]
    velocity = model.velocity_limit[idx] * options.velocity_scale
    acceleration = np.asarray(model.acceleration_limit, float)[idx].copy()
    if options.acceleration_limit is not None:
        acceleration = np.where(np.isfinite(acceleration), acceleration, options.acceleration_limit)
    names = model.independent_names
    for j, name in enumerate(names):
        if not np.isfinite(velocity[j]) or not np.isfinite(acceleration[j]):
            what = "velocity" if not np.isfinite(velocity[j]) else "acceleration"
            raise InputError(model.source, f"joint '{name}'", f"no {what} limit: an excitation needs one (set it in "
                             f"--params, or {'--acceleration-limit' if what == 'acceleration' else 'the robot file'})")
        if not lower[j] <= pose[j] <= upper[j]:
            raise InputError(None, f"--pose {name}",
                             f"{pose[j]:g} is outside the joint's range [{lower[j]:g}, {upper[j]:g}]")
    return lower, upper, velocity, acceleration


def _kinematic_scale(q, qd, qdd, pose, lower, upper, velocity, acceleration, margin=0.999) -> np.ndarray:
    """(…,) the largest amplitude keeping every sample of (…, T, dof) unit motions within the position,
    velocity and acceleration limits."""
    with np.errstate(divide="ignore", invalid="ignore"):
        peak_v, peak_a = np.abs(qd).max(axis=-2), np.abs(qdd).max(axis=-2)
        up, down = q.max(axis=-2), q.min(axis=-2)
        ratios = np.concatenate([np.where(peak_v > 0, velocity / peak_v, np.inf),
                                 np.where(peak_a > 0, acceleration / peak_a, np.inf),
                                 np.where(up > 0, (upper - pose) / up, np.inf),
                                 np.where(down < 0, (lower - pose) / down, np.inf)], axis=-1)
    s = ratios.min(axis=-1)
    return np.where(np.isfinite(s), margin * s, 1.0)


class _Constraints:
    """The optional torque and floor constraints, as relative violations (> 0: violated) per sample:
    |τ_j| / (effort_j · scale) − 1 per limited joint, (floor + clearance − z) / 0.1 m per moving link origin."""

    def __init__(self, model: RobotModel, options: ExciteOptions, gravity):
        self.model, self.gravity = model, gravity
        idx = model.independent
        self.torque = None
        if options.torque_limits:
            effort = model.effort_limit[idx] * options.torque_scale
            limited = np.flatnonzero(np.isfinite(effort) & (effort > 0))
            if limited.size == 0:
                raise InputError(model.source, "--torque-scale", "no joint has an effort limit (set 'effort' in "
                                 "the robot file or --params)")
            self.torque = (limited, effort[limited])
        self.floor = None
        if options.floor_height is not None:
            links = [(name, frame) for name, frame in model.frames.items() if frame.body >= 0]
            self.floor = (options.floor_height + options.clearance, [n for n, _ in links],
                          np.array([f.body for _, f in links], dtype=int),
                          np.array([f.translation for _, f in links], float).reshape(-1, 3))

    @property
    def active(self) -> bool:
        return self.torque is not None or self.floor is not None

    def violations(self, q, qd, qdd) -> list[tuple[str, np.ndarray]]:
        """[(what, (T, k) relative violation)] for (T, dof) samples."""
        from .dynamics import body_poses, expand_mimic, inverse_dynamics

        out = []
        if self.torque is not None:
            limited, effort = self.torque
            tau = inverse_dynamics(self.model, q, qd, qdd, gravity=self.gravity).tau
            out.append(("torque", np.abs(tau[:, limited]) / effort - 1.0))
        if self.floor is not None:
            height, _, bodies, offsets = self.floor
            R, p = body_poses(self.model, expand_mimic(self.model, q))
            z = p[:, bodies, 2] + np.einsum("tkj,kj->tk", R[:, bodies, 2, :], offsets)
            out.append(("floor", (height - z) / 0.1))
        return out

    def first_violation(self, q, qd, qdd) -> str | None:
        """What is violated at some sample, named for a message (None when nothing is)."""
        names = self.model.independent_names
        for what, v in self.violations(q, qd, qdd):
            if np.any(v > 0):
                t, k = np.unravel_index(int(np.argmax(v)), v.shape)
                if what == "torque":
                    joint = names[int(self.torque[0][k])]  # type: ignore[index]
                    return f"joint '{joint}' needs {100 * (1 + v[t, k]):.0f} % of its effort limit"
                assert self.floor is not None
                return f"link '{self.floor[1][k]}' is {0.1 * v[t, k]:.3g} m below floor + clearance"
        return None

    def penalty(self, q, qd, qdd) -> np.ndarray:
        """(K,) smooth penalty Σ mean(max(0, v)²) of (K, T, dof) samples: zero when every constraint holds."""
        K, T, dof = q.shape
        total = np.zeros(K)
        for _, v in self.violations(q.reshape(K * T, dof), qd.reshape(K * T, dof), qdd.reshape(K * T, dof)):
            total += (np.maximum(v, 0.0) ** 2).reshape(K, T, -1).sum(axis=2).mean(axis=1)
        return total


def excite(model: RobotModel, options: ExciteOptions = ExciteOptions(), *, gravity=defaults.GRAVITY) -> Excitation:
    """The excitation trajectory (see the module docstring)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # small dense products: BLAS threads only spin
        return _excite(model, options, gravity)


class _OutOfTime(Exception):
    pass


def _excite(model: RobotModel, options: ExciteOptions, gravity) -> Excitation:
    import time

    from scipy.optimize import minimize

    from .dynamics.regressor import regressor_rows
    from .identify import IdentifyOptions, base_parameters, parameter_layout

    started = time.perf_counter()
    dof = model.dof
    names = model.independent_names
    idx = model.independent
    middle = 0.5 * (model.lower[idx] + model.upper[idx])
    pose = np.where(np.isfinite(middle), middle, 0.0)
    for name, value in (options.pose or {}).items():
        if name not in names:
            raise InputError(None, f"--pose {name}", f"no such joint (joints: {', '.join(names)})")
        pose[names.index(name)] = value
    lower, upper, velocity, acceleration = _limits(model, options, pose)
    constraints = _Constraints(model, options, gravity)
    if constraints.active:  # at rest at the pose, before any motion
        rest = np.zeros((1, dof))
        bad = constraints.first_violation(pose[None], rest, rest)
        if bad:
            flag = "--torque-scale" if bad.startswith("joint") else "--floor-height"
            raise InputError(None, flag, f"infeasible: at rest at the start pose, {bad} (change --pose, or relax "
                             "the limit)")
    series = _Series(dof, options.harmonics, options.period, options.rate)
    layout = parameter_layout(model, IdentifyOptions(), model.source)
    free = layout.free_index
    rng = np.random.default_rng(options.seed)
    baseline_rng = np.random.default_rng(options.seed + 1)
    coarse = slice(None, None, max(1, series.t.size // 160))  # the objective's samples (limits: all of them)
    friction = layout.n_std > 10 * model.n_joints

    buffers: dict = {}

    def grams(q, qd, qdd, columns) -> np.ndarray:
        """(K, B, B) normal matrices YᵀY of K trajectories (K, T, dof) on ``columns`` of Y: the trajectories
        stacked along time through the regressor, a few thousand samples per call (cache-sized blocks)."""
        K, T, _ = q.shape
        per = max(1, 4096 // T)
        out = np.empty((K, columns.size, columns.size))
        # one work buffer, reused: a fresh one per call spends its time in page faults (see regressor_rows)
        if buffers.get(T) is None:
            buffers[T] = np.zeros((model.n_joints, layout.n_std, per * T))
        for k0 in range(0, K, per):
            k1 = min(K, k0 + per)
            Y = regressor_rows(model, q[k0:k1].reshape(-1, dof), qd[k0:k1].reshape(-1, dof),
                               qdd[k0:k1].reshape(-1, dof), gravity=gravity, friction=friction,
                               out=buffers[T][:, :, :(k1 - k0) * T])[:, columns]
            Z = Y.reshape(dof, columns.size, k1 - k0, T).transpose(2, 1, 0, 3).reshape(k1 - k0, columns.size, -1)
            out[k0:k1] = Z @ Z.transpose(0, 2, 1)
        return out

    def log_cond(G) -> np.ndarray:
        """(K,) log of the condition number of the column-scaled regressor, from (K, B, B) normal matrices
        (:func:`rnecli.identify.condition_number`, batched)."""
        d = np.sqrt(np.maximum(np.einsum("kii->ki", G), 1e-300))
        eig = np.linalg.eigvalsh(G / (d[:, :, None] * d[:, None, :]))
        return 0.5 * (np.log(eig[:, -1]) - np.log(np.maximum(eig[:, 0], 1e-300)))

    # which columns are base parameters: from a random, generic motion of this series
    x_random = rng.normal(size=series.n_free)
    q, qd, qdd = series.motion(x_random)
    s = _kinematic_scale(q, qd, qdd, pose, lower, upper, velocity, acceleration)
    G = grams(pose + s * q[None], s * qd[None], s * qdd[None], free)[0]
    base_columns = free[base_parameters(G, defaults.IDENTIFY_RANK_TOLERANCE).independent]

    def objective(xs: np.ndarray) -> np.ndarray:
        """(K,) log cond + penalty of K coefficient vectors, at their kinematic amplitude, coarse samples."""
        q, qd, qdd = series.motion(xs, coarse)
        fq, fqd, fqdd = series.motion(xs)
        s = _kinematic_scale(fq, fqd, fqdd, pose, lower, upper, velocity, acceleration)[:, None, None]
        q, qd, qdd = pose + s * q, s * qd, s * qdd
        value = log_cond(grams(q, qd, qdd, base_columns))
        if constraints.active:
            value = value + 100.0 * constraints.penalty(q, qd, qdd)
        return value

    best: dict = {"f": math.inf, "x": None}
    deadline = started + options.budget

    def value_and_gradient(x):
        # forward differences, every perturbed trajectory in one batch
        h = 1e-6 * np.maximum(1.0, np.abs(x))
        xs = np.vstack([x, x + np.diag(h)])
        f = objective(xs)
        if f[0] < best["f"]:
            best["f"], best["x"] = float(f[0]), x.copy()
        if time.perf_counter() > deadline:
            raise _OutOfTime
        return f[0], (f[1:] - f[0]) / h

    # many random starts, evaluated as one batch; the best few are optimised, the time shared among them
    starts = rng.normal(size=(max(options.starts, 1), series.n_free))
    starts[0] = x_random
    values = objective(starts)
    order = np.argsort(values)
    best["f"], best["x"] = float(values[order[0]]), starts[order[0]].copy()
    for k in order[:2]:
        try:
            minimize(value_and_gradient, starts[k], jac=True, method="L-BFGS-B",
                     options={"maxiter": options.iterations})
        except _OutOfTime:
            break
    x = best["x"]

    def final(x):
        """The trajectory of one period at the largest amplitude within every limit at every sample."""
        q, qd, qdd = series.motion(x)
        s_kin = float(_kinematic_scale(q, qd, qdd, pose, lower, upper, velocity, acceleration))
        s, limited_by = s_kin, "position, velocity and acceleration limits"
        if constraints.active and constraints.first_violation(pose + s * q, s * qd, s * qdd):
            low, high = 0.0, s_kin  # the pose at rest is feasible (checked): bisect on the amplitude
            for _ in range(40):
                mid = 0.5 * (low + high)
                if constraints.first_violation(pose + mid * q, mid * qd, mid * qdd):
                    high = mid
                else:
                    low = mid
            s = low
            limited_by = "torque or floor constraints"
            if s < 1e-3 * s_kin:
                raise InputError(None, "--torque-scale" if constraints.torque is not None else "--floor-height",
                                 "infeasible: the constraints leave no room to move from the start pose")
        return pose + s * q, s * qd, s * qdd, s, limited_by

    def fine_condition(q, qd, qdd) -> float:
        return math.exp(log_cond(grams(q[None], qd[None], qdd[None], base_columns))[0])

    q1, qd1, qdd1, s, limited_by = final(x)
    achieved = fine_condition(q1, qd1, qdd1)
    draws = []
    for _ in range(max(1, options.random_draws)):  # the baseline: random series under the same limits
        try:
            draws.append(fine_condition(*final(baseline_rng.normal(size=series.n_free))[:3]))
        except InputError:
            continue
    random_value = float(np.median(draws)) if draws else math.inf
    periods = 1 if options.duration is None else max(1, math.ceil(options.duration / options.period - 1e-9))
    n = series.t.size - 1  # samples per period (the last sample of a period is the next one's first)
    time_out = np.arange(periods * n + 1) / options.rate

    def tile(a):
        return np.concatenate([np.tile(a[:-1], (periods, 1)), a[-1:]], axis=0)
    return Excitation(time_out, tile(q1), tile(qd1), tile(qdd1), achieved, random_value, s,
                      tuple(draws), limited_by)


def check_limits(model: RobotModel, excitation: Excitation, options: ExciteOptions, pose=None, *,
                 gravity=defaults.GRAVITY) -> list[str]:
    """Every limit at every sample: the violations (empty when none). Torques by rnecli's inverse dynamics,
    link origins by its forward kinematics, when the options ask for those constraints."""
    idx = model.independent
    out = []
    acceleration = np.asarray(model.acceleration_limit, float)[idx].copy()
    if options.acceleration_limit is not None:
        acceleration = np.where(np.isfinite(acceleration), acceleration, options.acceleration_limit)
    for j, name in enumerate(model.independent_names):
        q, qd, qdd = excitation.position[:, j], excitation.velocity[:, j], excitation.acceleration[:, j]
        if q.min() < model.lower[idx[j]] or q.max() > model.upper[idx[j]]:
            out.append(f"{name}: position")
        if np.abs(qd).max() > model.velocity_limit[idx[j]] * options.velocity_scale:
            out.append(f"{name}: velocity")
        if np.abs(qdd).max() > acceleration[j]:
            out.append(f"{name}: acceleration")
    constraints = _Constraints(model, options, gravity)
    if constraints.active:
        bad = constraints.first_violation(excitation.position, excitation.velocity, excitation.acceleration)
        if bad:
            out.append(bad)
    return out
