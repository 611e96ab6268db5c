"""Trajectories: time-stamped joint series, joint-name matching, and derivative estimation.

A :class:`Trajectory` holds one chunk (or the whole) of a motion: ``time`` (T,) in seconds,
strictly increasing, and per-joint series (T, n) in the order of ``joint_names``: positions (rad or
m), and optionally velocities, accelerations and measured efforts (N·m or N).

Derivatives are estimated on non-uniform time steps by one of :data:`DERIVATIVE_METHODS`:

* ``central`` — second-order finite differences (3-point, non-uniform; f'' corrected for unequal
  steps so that it stays second order on jittered timestamps), one-sided at the ends;
* ``spline`` — the interpolating cubic spline (not-a-knot ends), differentiated;
* ``savgol`` — Savitzky–Golay: a local least-squares polynomial over a window of samples (on a
  uniform grid exactly the classic filter; on a non-uniform one the same fit in true time).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from . import compiled_differences, defaults, native
from .errors import InputError

DERIVATIVE_METHODS = defaults.DERIVE_METHODS


@dataclass
class Trajectory:
    """Joint series over time (see the module docstring). ``time_ns`` keeps absolute timestamps
    (int64 ns, e.g. from MCAP) when the source had them; ``time`` is then relative seconds."""

    time: np.ndarray
    joint_names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    effort: np.ndarray | None = None
    time_ns: np.ndarray | None = None
    source: str | None = None
    metadata: dict = field(default_factory=dict)
    #: a floating base's motion (see BASE_FIELDS), or None: position (T, 3) m and orientation (T, 4)
    #: x, y, z, w in the world; velocities and accelerations in base coordinates (docs/method.md)
    base_position: np.ndarray | None = None
    base_orientation: np.ndarray | None = None
    base_linear_velocity: np.ndarray | None = None
    base_angular_velocity: np.ndarray | None = None
    base_linear_acceleration: np.ndarray | None = None
    base_angular_acceleration: np.ndarray | None = None
    #: loads that vary in time, by link or fixed frame: (T, 6) force (N) then moment (N·m, about the
    #: link origin), link frame, what the link exerts on its environment (as ``--wrench``)
    loads: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.time.shape[0])

    def replace(self, **changes) -> "Trajectory":
        return dataclasses.replace(self, **changes)

    def slice(self, start: int, stop: int) -> "Trajectory":
        """Samples ``start:stop`` of every series."""
        def cut(a):
            return None if a is None else a[start:stop]
        return self.replace(time=self.time[start:stop], position=self.position[start:stop],
                            velocity=cut(self.velocity), acceleration=cut(self.acceleration),
                            effort=cut(self.effort), time_ns=cut(self.time_ns),
                            **{name: cut(getattr(self, name)) for name in BASE_FIELDS},
                            loads={link: values[start:stop] for link, values in self.loads.items()})


#: The Trajectory fields of a floating base's motion, carried by slice/concatenate.
BASE_FIELDS = ("base_position", "base_orientation", "base_linear_velocity", "base_angular_velocity",
               "base_linear_acceleration", "base_angular_acceleration")


def concatenate(chunks: Sequence[Trajectory]) -> Trajectory:
    """One trajectory from consecutive chunks of the same joints."""
    first = chunks[0]
    if len(chunks) == 1:
        return first

    def cat(name):
        parts = [getattr(c, name) for c in chunks]
        return None if any(p is None for p in parts) else np.concatenate(parts)
    return first.replace(time=cat("time"), position=cat("position"), velocity=cat("velocity"),
                         acceleration=cat("acceleration"), effort=cat("effort"), time_ns=cat("time_ns"),
                         **{name: cat(name) for name in BASE_FIELDS},
                         loads={link: np.concatenate([c.loads[link] for c in chunks]) for link in first.loads})


def check_time(time: np.ndarray, source: str | None, *, first_row: int = 1, column: str = "time") -> None:
    """Raise :class:`InputError` unless ``time`` is finite and strictly increasing."""
    bad = np.flatnonzero(~np.isfinite(time))
    if bad.size:
        raise InputError(source, f"row {first_row + bad[0]}, column '{column}'",
                         f"expected a finite time in seconds, got {time[bad[0]]}")
    steps = np.diff(time)
    bad = np.flatnonzero(~(steps > 0))
    if bad.size:
        k = bad[0] + 1
        raise InputError(source, f"row {first_row + k}, column '{column}'",
                         f"expected strictly increasing time, got {float(time[k])!r} after {float(time[k - 1])!r}")


def check_finite(values: np.ndarray, names: Sequence[str], source: str | None, quantity: str | None,
                 *, first_row: int = 1) -> None:
    """Raise :class:`InputError` naming the first row and column that holds NaN or infinity.
    The column is ``<quantity>/<name>``, or ``name`` itself when ``quantity`` is None (the file's
    own header)."""
    finite = np.isfinite(values)
    if finite.all():  # the common case, without the scan for where (argwhere was 5 % of a CSV reader's time)
        return
    bad = np.argwhere(~finite)
    if bad.size:
        row, col = bad[0]
        column = names[col] if quantity is None else f"{quantity}/{names[col]}"
        raise InputError(source, f"row {first_row + row}, column '{column}'",
                         f"expected a finite number, got {values[row, col]}")


def match_joints(trajectory: Trajectory, joint_names: Sequence[str], *,
                 default_position: Mapping[str, float] | None = None,
                 prismatic: Sequence[bool] | None = None) -> Trajectory:
    """Reorder a trajectory's columns to ``joint_names`` (the model's independent joints).

    Extra joints in the file are ignored. A model joint missing from the file is an error naming it,
    unless ``default_position`` gives it a value: it is then held still (zero velocity and
    acceleration, and no measured effort for the whole trajectory). A joint in ``default_position``
    is held at that value even when the file has it (the option wins, as with MCAP input, whose
    reader does not decode held joints); :func:`rnecli.run.run_torques` warns when that happens.
    """
    default_position = dict(default_position or {})
    index = {name: k for k, name in enumerate(trajectory.joint_names) if name not in default_position}
    missing = [name for name in joint_names if name not in index and name not in default_position]
    if missing:
        have = ", ".join(trajectory.metadata.get("file_joints", trajectory.joint_names)) or "none"
        raise InputError(trajectory.source, f"joint '{missing[0]}'",
                         f"the model's joint is not in the trajectory (found joints: {have}; "
                         f"missing: {', '.join(missing)}; hold a joint still with --default-position "
                         f"{missing[0]}=VALUE)")
    unknown = [name for name in default_position if name not in joint_names]
    if unknown:
        raise InputError(None, f"--default-position {unknown[0]}",
                         f"no such joint in the model (joints: {', '.join(joint_names)})")
    T = trajectory.n_samples
    if not default_position and tuple(joint_names) == tuple(trajectory.joint_names):
        return trajectory  # already the model's joints in the model's order: no copy (~5 % of a big run)

    def pick(values, fill):
        if values is None:
            return None
        out = np.empty((T, len(joint_names)))
        for j, name in enumerate(joint_names):
            out[:, j] = values[:, index[name]] if name in index else fill(name)
        return out
    effort = trajectory.effort
    if effort is not None and any(name not in index for name in joint_names):
        effort = None
    return trajectory.replace(
        joint_names=tuple(joint_names),
        position=pick(trajectory.position, lambda name: default_position[name]),
        velocity=pick(trajectory.velocity, lambda name: 0.0),
        acceleration=pick(trajectory.acceleration, lambda name: 0.0),
        effort=pick(effort, lambda name: np.nan),
    )


# ----- derivatives -------------------------------------------------------------------------------


def central_differences(time: np.ndarray, values: np.ndarray):
    """First and second derivatives (T, n) of ``values`` (T, n) on the non-uniform grid ``time``.

    Second-order 3-point formulas: with h1 = t_i − t_{i−1}, h2 = t_{i+1} − t_i,
    f'_i = (−h2² f_{i−1} + (h2² − h1²) f_i + h1² f_{i+1}) / (h1 h2 (h1 + h2)),
    f''_i = 2 (h2 f_{i−1} − (h1 + h2) f_i + h1 f_{i+1}) / (h1 h2 (h1 + h2));
    at the ends the one-sided second-order f' and f'' (f'' from the last four samples; with only
    three, the parabola's f''). Needs T ≥ 3.
    """
    t = np.asarray(time, float)
    f = np.asarray(values, float)
    T = t.shape[0]
    if T < 3:
        raise ValueError("central differences need at least 3 samples")
    h1 = (t[1:-1] - t[:-2])[:, None]
    h2 = (t[2:] - t[1:-1])[:, None]
    first = np.empty_like(f)
    second = np.empty_like(f)
    central = DIFFERENCES.for_rows(T) if f.ndim == 2 else None
    if central is None or not central(t, f, first, second):
        _interior_differences(f, h1, h2, first, second)
    if T >= 4:
        _correct_uneven_steps(t, f, h1[:, 0], h2[:, 0], second)
    # One-sided, second order: at t_0 with h1 = t_1 − t_0, h2 = t_2 − t_1, and mirrored at the end.
    a, b = t[1] - t[0], t[2] - t[1]
    first[0] = ((a + b) ** 2 * (f[1] - f[0]) - a * a * (f[2] - f[0])) / (a * b * (a + b))
    a, b = t[-1] - t[-2], t[-2] - t[-3]
    first[-1] = ((a + b) ** 2 * (f[-1] - f[-2]) - a * a * (f[-1] - f[-3])) / (a * b * (a + b))
    if T >= 4:
        # One-sided, second order: the second derivative at the end of the cubic through the last
        # four samples (copying the neighbour's value, as before, is only first order).
        # The weights sum to 0 (a constant has f'' = 0): apply them to differences from the end value.
        second[0] = _second_derivative_weights(t[:4], t[0])[1:] @ (f[1:4] - f[0])
        second[-1] = _second_derivative_weights(t[-4:], t[-1])[:-1] @ (f[-4:-1] - f[-1])
    else:
        second[0] = second[1]  # three samples: the parabola's (constant) second derivative
        second[-1] = second[-2]
    return first, second


def _interior_differences(f: np.ndarray, h1: np.ndarray, h2: np.ndarray, first: np.ndarray,
                          second: np.ndarray) -> None:
    """Rows 1 … T−2 of ``first`` and ``second`` by :func:`central_differences`' formulas, in numpy (the
    reference for :mod:`rnecli.compiled_differences`); ``h1``, ``h2`` (T−2, 1) the steps before and after."""
    denom = h1 * h2 * (h1 + h2)
    # Written on differences of f (the same formulas regrouped): a joint that holds still gets a
    # derivative of exactly 0, not ±1e-17 — which sign(q̇) in Coulomb friction would turn into ±c.
    # f'_i = ((h2²)(f_i − f_{i−1}) + (h1²)(f_{i+1} − f_i)) / denom and
    # f''_i = 2 (h1 (f_{i+1} − f_i) − h2 (f_i − f_{i−1})) / denom (h2 (f_{i−1} − f_i) + h1 (f_{i+1} − f_i)
    # with the negation moved: the same bits), in row blocks with scratch arrays reused, so the
    # temporaries stay in the CPU cache instead of a dozen chunk-sized passes through memory.
    inner = f.shape[0] - 2
    width = f.shape[1:]
    d10, d21, a, b, d = (np.empty((min(_DERIVATIVE_BLOCK, inner),) + width) for _ in range(5))
    for start in range(0, inner, _DERIVATIVE_BLOCK):
        stop = min(start + _DERIVATIVE_BLOCK, inner)
        rows = stop - start
        x10, x21, xa, xb = d10[:rows], d21[:rows], a[:rows], b[:rows]
        g1, g2 = h1[start:stop], h2[start:stop]
        # The denominators repeated across the columns once: the two divisions (the slowest
        # operations here) then run as contiguous loops, not as one loop of a row's width per row.
        den = d[:rows]
        np.copyto(den, denom[start:stop].reshape((rows,) + (1,) * len(width)))
        np.subtract(f[start + 1:stop + 1], f[start:stop], out=x10)
        np.subtract(f[start + 2:stop + 2], f[start + 1:stop + 1], out=x21)
        np.multiply(g2 * g2, x10, out=xa)
        np.multiply(g1 * g1, x21, out=xb)
        np.add(xa, xb, out=xa)
        np.divide(xa, den, out=first[start + 1:stop + 1])
        np.multiply(g1, x21, out=xa)
        np.multiply(g2, x10, out=xb)
        np.subtract(xa, xb, out=xa)
        np.multiply(2.0, xa, out=xa)
        np.divide(xa, den, out=second[start + 1:stop + 1])


def _check_differences(central: compiled_differences.Central) -> bool:
    """Whether ``central`` gives :func:`_interior_differences`' bits on irregular steps (a uniform
    stretch, a hold, a jump) with strided input and output."""
    T = 67
    k = np.arange(T, dtype=float)
    t = np.cumsum(1e-3 * (1.0 + 0.3 * np.sin(1.7 * k))) + 5.0
    t[20:30] = t[20] + 1e-3 * np.arange(10)
    f = np.asfortranarray(np.stack([np.sin(0.2 * k), np.round(np.cos(0.1 * k), 2), 1e-9 * k ** 3], axis=1))
    f[40:50, 1] = 0.25
    h1, h2 = (t[1:-1] - t[:-2])[:, None], (t[2:] - t[1:-1])[:, None]
    expected = np.zeros((2, T, 3))
    got = np.zeros((3, 2, T)).transpose(1, 2, 0)  # strided rows
    _interior_differences(f, h1, h2, expected[0], expected[1])
    if not central(t, f, got[0], got[1]):
        return False
    return bool(np.array_equal(expected[:, 1:-1].view(np.int64), got[:, 1:-1].view(np.int64)))


#: The compiled interior (:mod:`rnecli.compiled_differences`), for long chunks (auto mode: see
#: :class:`rnecli.native.FixedLibrary`).
DIFFERENCES = native.FixedLibrary(compiled_differences.TEXT, what="compiled central differences",
                                  version=compiled_differences.FORMAT, load=compiled_differences.load,
                                  check=_check_differences)


#: Rows per pass of :func:`central_differences` (its scratch arrays stay in the CPU cache).
_DERIVATIVE_BLOCK = 4096

#: Steps that differ by at most this fraction of their sum count as equal in :func:`central_differences`
#: (timestamps rounded to ~1e-10 relative, as k·dt is): the skipped correction is then below 1e-8·h·|f'''|.
UNEVEN_STEP_TOLERANCE = 1e-8


def _correct_uneven_steps(t: np.ndarray, f: np.ndarray, h1: np.ndarray, h2: np.ndarray, second: np.ndarray) -> None:
    """Make the 3-point f''_i second order where h1 ≠ h2, in place on ``second[1:-1]`` (3.61).

    Taylor expansion of the 3-point formula gives f'' + (h2 − h1)/3 · f''' + O(h²): with jittered
    steps (h2 − h1 = O(h)) it is only first order. Subtracting (h2 − h1)/3 · f''' with f''' from the
    cubics through the neighbouring four samples (6 × the third divided difference, accurate to O(h))
    leaves O(h²). Where the steps are equal to rounding the correction is skipped, so uniform grids
    give exactly the plain 3-point values (bit for bit), as before.
    """
    uneven = np.abs(h2 - h1) > UNEVEN_STEP_TOLERANCE * (h1 + h2)
    if not uneven.any():
        return  # uniform steps: nothing to correct (and nothing to compute)
    T = t.shape[0]
    # Third divided differences f[t_k, …, t_{k+3}], k = 0 … T−4, built from differences of f.
    d1 = (f[1:] - f[:-1]) / (t[1:] - t[:-1])[:, None]
    d2 = (d1[1:] - d1[:-1]) / (t[2:] - t[:-2])[:, None]
    d3 = 6.0 * (d2[1:] - d2[:-1]) / (t[3:] - t[:-3])[:, None]  # f''' of each cubic
    # Sample i (1 … T−2) lies in the windows starting at i−2 and i−1: average those that exist.
    third = np.empty((T - 2,) + f.shape[1:])
    both = slice(1, T - 3)  # i = 2 … T−3
    third[both] = 0.5 * (d3[:-1] + d3[1:])
    third[0] = d3[0]
    third[-1] = d3[-1]
    # Steps equal to rounding get a factor of exactly 0: their values stay the plain 3-point ones.
    second[1:-1] -= np.where(uneven, (h2 - h1) / 3.0, 0.0)[:, None] * third


def _second_derivative_weights(nodes: np.ndarray, x: float) -> np.ndarray:
    """Weights w with f''(x) ≈ Σ_j w_j f(nodes_j) for four nodes: the second derivative of the
    Lagrange basis cubic L_j(x) = Π_{k≠j}(x − x_k) / Π_{k≠j}(x_j − x_k), which is
    L_j''(x) = 2·Σ_{k≠j}(x − x_k) / Π_{k≠j}(x_j − x_k)."""
    n = nodes.shape[0]
    weights = np.empty(n)
    for j in range(n):
        others = np.delete(nodes, j)
        weights[j] = 2.0 * (x - others).sum() / np.prod(nodes[j] - others)
    return weights


def spline_derivatives(time: np.ndarray, values: np.ndarray):
    """First and second derivatives from the interpolating cubic spline (not-a-knot)."""
    from scipy.interpolate import CubicSpline

    values = np.asarray(values, float)
    # Fitted to values − values[0]: a joint that holds still gets derivatives of exactly 0.
    spline = CubicSpline(np.asarray(time, float), values - values[:1], axis=0, bc_type="not-a-knot")
    return spline(time, 1), spline(time, 2)


def savgol_derivatives(time: np.ndarray, values: np.ndarray, window: int, order: int = defaults.SAVGOL_ORDER):
    """First and second derivatives from a local least-squares polynomial of degree ``order`` over
    ``window`` samples (odd) around each sample; at the ends the window is shifted inwards.

    The fit is made in true time (each window's own times, centred and scaled), so non-uniform steps
    are handled; on a uniform grid this is exactly the Savitzky–Golay filter.
    """
    t = np.asarray(time, float)
    f = np.asarray(values, float)
    T = t.shape[0]
    if window % 2 == 0 or window < 3:
        raise ValueError("the Savitzky–Golay window must be an odd number of samples ≥ 3")
    if order < 2 or order >= window:
        raise ValueError("the Savitzky–Golay polynomial order must be ≥ 2 and < window")
    if T < window:
        raise ValueError(f"Savitzky–Golay needs at least window = {window} samples")
    half = window // 2
    start = np.clip(np.arange(T) - half, 0, T - window)  # first sample of each window
    idx = start[:, None] + np.arange(window)[None, :]  # (T, w)
    # Fit in a variable centred on each window and scaled to [−1, 1]: the monomials' normal
    # equations stay well conditioned even for the end windows, where the sample sits at the
    # window's edge (in t − t_i, x ∈ [0, 1] there, they lost ~8 digits at degree 6).
    centre = 0.5 * (t[idx[:, 0]] + t[idx[:, -1]])[:, None]
    scale = np.maximum(0.5 * (t[idx[:, -1]] - t[idx[:, 0]]), 1e-300)[:, None]
    x = (t[idx] - centre) / scale  # (T, w)
    powers = np.arange(order + 1)
    V = x[:, :, None] ** powers[None, None, :]  # (T, w, p+1)
    Vt = np.transpose(V, (0, 2, 1))
    projector = np.linalg.solve(Vt @ V, Vt)  # (T, p+1, w): c = (VᵀV)⁻¹Vᵀ · y
    x0 = (t[:, None] - centre) / scale  # (T, 1) where each sample sits in its window
    k = powers[1:]
    d1_row = np.einsum("tk,tkw->tw", k * x0 ** (k - 1), projector[:, 1:, :])
    k = powers[2:]
    d2_row = np.einsum("tk,tkw->tw", k * (k - 1) * x0 ** (k - 2), projector[:, 2:, :])
    # The derivative weights sum to 0: apply them to differences from the sample's own value, so a
    # joint that holds still gets exactly 0.
    window_values = f[idx] - f[:, None, :]  # (T, w, n)
    first = np.einsum("tw,twn->tn", d1_row, window_values) / scale
    second = np.einsum("tw,twn->tn", d2_row, window_values) / scale**2
    return first, second


def derive(time: np.ndarray, position: np.ndarray, method: str = defaults.DERIVE, *,
           window: int = defaults.SAVGOL_WINDOW, order: int = defaults.SAVGOL_ORDER):
    """(velocity, acceleration) estimated from positions; see :data:`DERIVATIVE_METHODS`."""
    if method == "central":
        return central_differences(time, position)
    if method == "spline":
        return spline_derivatives(time, position)
    if method == "savgol":
        return savgol_derivatives(time, position, window, order)
    raise ValueError(f"unknown derivative method {method!r} (expected one of {', '.join(DERIVATIVE_METHODS)})")


def second_derivative_from_velocity(time: np.ndarray, velocity: np.ndarray, method: str = defaults.DERIVE,
                                    *, window: int = defaults.SAVGOL_WINDOW, order: int = defaults.SAVGOL_ORDER):
    """Acceleration (T, n) from given velocities: the first derivative of ``velocity``."""
    return derive(time, velocity, method, window=window, order=order)[0]


def minimum_samples(method: str, window: int = defaults.SAVGOL_WINDOW) -> int:
    return window if method == "savgol" else (4 if method == "spline" else 3)


def needs_derivatives(trajectory: Trajectory) -> bool:
    """True if some velocity or acceleration, of the joints or of a floating base, is to be derived."""
    if trajectory.velocity is None or trajectory.acceleration is None:
        return True
    return trajectory.base_orientation is not None and any(
        getattr(trajectory, name) is None for name in BASE_FIELDS[2:])


def complete_base_derivatives(trajectory: Trajectory, method: str = defaults.DERIVE, *,
                              window: int = defaults.SAVGOL_WINDOW, order: int = defaults.SAVGOL_ORDER) -> Trajectory:
    """Fill in a floating base's missing velocities/accelerations, as for joints: a rate from the
    given series below it (position → velocity → acceleration).

    Angular: ω and ω̇ from the quaternion series made hemisphere-continuous, its components
    differentiated by ``method``, then (3.73); given ω without ω̇: ω̇ = dω/dt. Linear, base coordinates
    (3.74): v = Rᵀ ṗ and a = Rᵀ p̈ from the world position; given v without a: a = v̇ + ω × v
    (d/dt of ṗ = R v is R (v̇ + ω × v))."""
    from . import rotations

    t = trajectory
    if t.base_orientation is None or not any(getattr(t, name) is None for name in BASE_FIELDS[2:]):
        return t
    time = t.time
    changes: dict = {}
    w, dw = t.base_angular_velocity, t.base_angular_acceleration
    if w is None:
        q = rotations.hemisphere_continuous(t.base_orientation)
        q_dot, q_ddot = derive(time, q, method, window=window, order=order)
        w_derived, dw_derived = rotations.body_rates(q, q_dot, q_ddot)
        w = changes["base_angular_velocity"] = w_derived
        if dw is None:
            dw = changes["base_angular_acceleration"] = dw_derived
    elif dw is None:
        dw = changes["base_angular_acceleration"] = derive(time, w, method, window=window, order=order)[0]
    v, a = t.base_linear_velocity, t.base_linear_acceleration
    if v is None:
        assert t.base_position is not None, "a base pose has a position"
        p_dot, p_ddot = derive(time, t.base_position, method, window=window, order=order)
        v = changes["base_linear_velocity"] = rotations.rotate_back(t.base_orientation, p_dot)
        if a is None:
            changes["base_linear_acceleration"] = rotations.rotate_back(t.base_orientation, p_ddot)
    elif a is None:
        v_dot = derive(time, v, method, window=window, order=order)[0]
        changes["base_linear_acceleration"] = v_dot + np.cross(w, v)
    return t.replace(**changes)


def complete_derivatives(trajectory: Trajectory, method: str = defaults.DERIVE, *,
                         window: int = defaults.SAVGOL_WINDOW, order: int = defaults.SAVGOL_ORDER) -> Trajectory:
    """Fill in missing velocities/accelerations: q̇ from q, q̈ from q̇ when it was given, else from q
    (a floating base's too: :func:`complete_base_derivatives`)."""
    if not needs_derivatives(trajectory):
        return trajectory
    needed = minimum_samples(method, window)
    if trajectory.n_samples < needed:
        missing = "velocities" if trajectory.velocity is None else "accelerations"
        raise InputError(trajectory.source, None,
                         f"{trajectory.n_samples} samples: deriving {missing} with --derive {method} needs at "
                         f"least {needed}")
    trajectory = complete_base_derivatives(trajectory, method, window=window, order=order)
    velocity, acceleration = trajectory.velocity, trajectory.acceleration
    if velocity is not None and acceleration is not None:
        return trajectory
    if velocity is None:
        velocity, derived_acceleration = derive(trajectory.time, trajectory.position, method,
                                                window=window, order=order)
        if acceleration is None:
            acceleration = derived_acceleration
    elif acceleration is None:
        acceleration = second_derivative_from_velocity(trajectory.time, velocity, method,
                                                       window=window, order=order)
    return trajectory.replace(velocity=velocity, acceleration=acceleration)
