"""Excitation trajectories for identification: a periodic finite Fourier series per joint whose
base-parameter regressor is as well conditioned as the limits allow.

Per independent joint j, with ω_l = 2π l / period (l = 1 … H):

    q_j(t) = pose_j + s Σ_l (a_jl / ω_l) sin(ω_l t) − (b_jl / ω_l) (cos(ω_l t) − 1)

so q(0) = pose; q̇(0) = s Σ_l a_jl and q̈(0) = s Σ_l b_jl ω_l are made zero by solving for a_jH and b_jH.
Being periodic, it is at rest at the pose again after every period: the trajectory (``duration`` a
whole number of periods) starts and ends at rest. The amplitude s is the largest that keeps every
sample within the position limits, |q̇| ≤ velocity limit · scale and |q̈| ≤ the acceleration limit.
The free coefficients are chosen to minimise the condition number of the base-parameter regressor
(columns scaled to unit norm; :func:`rnecli.identify.condition_number`) over one period, by
scipy's L-BFGS-B from the best of a few random starts. SI units, radians; time in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import defaults
from .dynamics import regressor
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
    starts: int = defaults.EXCITE_STARTS
    iterations: int = defaults.EXCITE_ITERATIONS
    seed: int = 0


@dataclass
class Excitation:
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    condition_number: float
    random_condition_number: float  # a random Fourier series with the same limits, for comparison
    scale: float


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

    @property
    def n_free(self) -> int:
        return 2 * self.dof * (self.H - 1)

    def coefficients(self, x: np.ndarray):
        x = x.reshape(2, self.dof, self.H - 1)
        a = np.concatenate([x[0], -x[0].sum(axis=1, keepdims=True)], axis=1)  # Σ a = 0: q̇(0) = 0
        b_last = -(x[1] * self.w[:-1]).sum(axis=1, keepdims=True) / self.w[-1]  # Σ b ω = 0: q̈(0) = 0
        return a, np.concatenate([x[1], b_last], axis=1)

    def motion(self, x: np.ndarray):
        """Unit-amplitude offsets from the pose, and their derivatives, (T, dof) each."""
        a, b = self.coefficients(x)
        w = self.w
        q = self.sin @ (a / w).T - (self.cos - 1.0) @ (b / w).T
        qd = self.cos @ a.T + self.sin @ b.T
        qdd = -(self.sin * w) @ a.T + (self.cos * w) @ b.T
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


def _scale(q, qd, qdd, pose, lower, upper, velocity, acceleration, margin=0.999) -> float:
    """The largest amplitude that keeps every sample within every limit."""
    s = math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        peak_v, peak_a = np.abs(qd).max(axis=0), np.abs(qdd).max(axis=0)
        s = min(s, float(np.min(np.where(peak_v > 0, velocity / peak_v, np.inf))))
        s = min(s, float(np.min(np.where(peak_a > 0, acceleration / peak_a, np.inf))))
        up, down = q.max(axis=0), q.min(axis=0)
        s = min(s, float(np.min(np.where(up > 0, (upper - pose) / up, np.inf))))
        s = min(s, float(np.min(np.where(down < 0, (lower - pose) / down, np.inf))))
    return margin * s if math.isfinite(s) else 1.0


def excite(model: RobotModel, options: ExciteOptions = ExciteOptions(), *, gravity=defaults.GRAVITY) -> Excitation:
    """The excitation trajectory (see the module docstring)."""
    from scipy.optimize import minimize
    from threadpoolctl import threadpool_limits

    from .identify import IdentifyOptions, base_parameters, condition_number, parameter_layout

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
    series = _Series(dof, options.harmonics, options.period, options.rate)
    layout = parameter_layout(model, IdentifyOptions(), model.source)
    free = layout.free_index
    rng = np.random.default_rng(options.seed)
    # a coarser grid for the objective (the limits are checked on every output sample afterwards)
    step = max(1, series.t.size // 400)

    def state(x):
        q, qd, qdd = series.motion(x)
        s = _scale(q, qd, qdd, pose, lower, upper, velocity, acceleration)
        return pose + s * q, s * qd, s * qdd, s

    base_columns = None

    def cond(x):
        q, qd, qdd, _ = state(x)
        Y = regressor(model, q[::step], qd[::step], qdd[::step], gravity=gravity)[:, :, free[base_columns]]
        Yf = Y.reshape(-1, Y.shape[2])
        value = condition_number(Yf.T @ Yf)
        return math.log(value) if math.isfinite(value) and value > 0 else 1e3

    with threadpool_limits(limits=1, user_api="blas"):
        # which columns are base parameters: from a random, generic motion of this series
        x_random = rng.normal(size=series.n_free)
        q, qd, qdd, _ = state(x_random)
        Y = regressor(model, q, qd, qdd, gravity=gravity)[:, :, free].reshape(-1, free.size)
        base_columns = base_parameters(Y.T @ Y, defaults.IDENTIFY_RANK_TOLERANCE).independent
        random_value = math.exp(cond(x_random))
        starts = [x_random] + [rng.normal(size=series.n_free) for _ in range(max(0, options.starts - 1))]
        best = min(starts, key=cond)
        result = minimize(cond, best, method="L-BFGS-B", options={"maxiter": options.iterations})
        x = result.x if result.fun <= cond(best) else best
    q1, qd1, qdd1, s = state(x)
    periods = 1 if options.duration is None else max(1, math.ceil(options.duration / options.period - 1e-9))
    n = series.t.size - 1  # samples per period (the last sample of a period is the next one's first)
    time = np.arange(periods * n + 1) / options.rate

    def tile(a):
        return np.concatenate([np.tile(a[:-1], (periods, 1)), a[-1:]], axis=0)
    position, velocity_out, acceleration_out = tile(q1), tile(qd1), tile(qdd1)
    return Excitation(time, position, velocity_out, acceleration_out, math.exp(cond(x)), random_value, s)


def check_limits(model: RobotModel, excitation: Excitation, options: ExciteOptions, pose=None) -> list[str]:
    """Every limit at every sample: the violations (empty when none)."""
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
    return out
