"""The report accumulator: a run observer that builds the :class:`~rnecli.analysis.report.Report`
in one pass over the chunks, in O(dof) memory, so a log far larger than memory is summarised.

Integrals use the trapezoidal rule over every interval between consecutive samples, chunk edges
included, so the figures do not depend on how the file was chunked (up to floating-point rounding).

Definitions (all per independent joint, SI units; τ in N·m or N, q̇ in rad/s or m/s):

* peak |τ|, peak |q̇|: the largest absolute sample, with the time of its first occurrence.
* RMS τ: the time-weighted root mean square ``sqrt(∫τ² dt / duration)`` (the figure that sets motor
  heating); with a single sample, ``|τ|``.
* mechanical power ``P = τ·q̇`` (W): ``max_power`` is its largest value (delivered), ``min_power`` its
  smallest (absorbed, negative); positive work ``∫max(P, 0) dt`` and net work ``∫P dt`` (J).
* time outside position limits (s): the trapezoidal integral of the indicator ``q < lower or
  q > upper``: an interval between two samples counts fully when both are outside, half when one is.
* a limit is exceeded when ``|τ| > effort_margin · effort limit``, ``|q̇| > velocity_margin ·
  velocity limit``, or ``q < lower`` / ``q > upper`` at some sample (strict inequalities; an
  infinite limit is never exceeded).
* sample intervals ``dt``: min and max exactly, median at 1 ns resolution; a gap is an interval
  longer than :data:`GAP_FACTOR` × median.
* residuals (when the input has measured effort): measured − computed effort, sample RMS, mean,
  peak |r|, and the Pearson correlation of measured with computed.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import cast

import numpy as np

from .. import native
from ..columns import column_sums
from ..defaults import EFFORT_MARGIN, VELOCITY_MARGIN
from ..errors import InputError
from ..model import RobotModel
from ..streaming import DtHistogram, FirstTime, Moments, Peak, Trapezoid, column_max, column_min
from . import compiled
from .report import JointReport, Report, ResidualReport, Violation, finite_or_none

GAP_FACTOR = 1.5  # an interval longer than 1.5 × the median dt is a gap (a dropped sample gives 2×)
SUB_BLOCK = 4096  # rows per pass of the per-sample statistics (the dynamics kernel's sub-chunk, too)
#: In auto mode (``RNECLI_KERNEL``) a chunk of fewer rows stays in numpy (:data:`rnecli.native.MIN_ROWS`).
MIN_ROWS = native.MIN_ROWS

# |τ|, |q̇|, P and q of a sub-block live in one (4, rows, dof) work array, each a contiguous (rows,
# dof) block, so that their maxima are one reduction (long contiguous inner loops) and the minima of
# P and q another; the peaks of −P and ±q are minima and maxima of P and q themselves (no negated
# copies). The integrands (P, τ²,
# max(P, 0) and the outside-the-limits indicator) sit side by side in one (rows, 4·dof) array, so
# that the trapezoid's sum down the rows runs an inner loop 4·dof wide (a sum down the rows must run
# in row order to keep its bits: only its width helps; one loop over the rows instead of two).
_ABS_TAU, _ABS_QD, _P, _Q = range(4)  # the work array's blocks: the first three one Peak of 3·dof columns


def _new_hit(exceeded: np.ndarray, first: FirstTime) -> bool:
    """Whether a column exceeds its bound in this block whose first time is not known yet."""
    return bool((exceeded & np.isnan(first.time)).any())


class _PeakPart:
    """Columns ``block·n … (block+1)·n`` of a :class:`Peak` over several quantities, read like a Peak."""

    def __init__(self, peak: Peak, block: int, n: int):
        self._peak, self._span = peak, slice(block * n, (block + 1) * n)

    @property
    def value(self) -> np.ndarray:
        return self._peak.value[self._span]

    @property
    def time(self) -> np.ndarray:
        return self._peak.time[self._span]


class _TotalPart:
    """Columns ``start … stop`` of a :class:`Trapezoid`'s total, read like a Trapezoid's ``total``."""

    def __init__(self, trapezoid: Trapezoid, start: int, stop: int):
        self._trapezoid, self._span = trapezoid, slice(start, stop)

    @property
    def total(self) -> np.ndarray:
        return self._trapezoid.total[self._span]


def _finite_limit(values):
    """Limits as floats, with 0 or negative (a URDF's "no limit given") and inf meaning none."""
    values = np.asarray(values, float)
    return np.where(np.isfinite(values) & (values > 0), values, np.inf)


class ReportAccumulator:
    """Run observer that builds a :class:`Report` in one pass, O(dof) memory.

    ``effort_margin``/``velocity_margin``: the fraction of each limit above which it counts as
    exceeded (1.0 = the limit itself). After the run, ``self.report`` holds the :class:`Report`.
    """

    def __init__(self, model: RobotModel, *, effort_margin: float = EFFORT_MARGIN,
                 velocity_margin: float = VELOCITY_MARGIN):
        if not effort_margin > 0 or not velocity_margin > 0:
            raise ValueError("margins must be > 0")
        self.model = model
        self.effort_margin = float(effort_margin)
        self.velocity_margin = float(velocity_margin)
        ind = model.independent
        n = model.dof
        self.names = model.independent_names
        self.prismatic = model.is_prismatic[ind]
        self.effort_limit = _finite_limit(model.effort_limit[ind])
        self.velocity_limit = _finite_limit(model.velocity_limit[ind])
        self.lower = np.asarray(model.lower[ind], float)
        self.upper = np.asarray(model.upper[ind], float)
        self._effort_limited = bool(np.isfinite(self.effort_limit).any())
        self._velocity_limited = bool(np.isfinite(self.velocity_limit).any())
        self._position_limited = bool((self.lower > -np.inf).any() or (self.upper < np.inf).any())
        self._work: np.ndarray | None = None  # the sub-block's (4, rows, dof) |τ|, |q̇|, P, q, kept
        self._integrands: np.ndarray | None = None  # its (rows, 4·dof) P, τ², max(P, 0), outside, kept
        self._outside_zero = True  # whether the integrands' outside-the-limits block is all 0
        self._bounds: np.ndarray | None = None  # (2, rows, dof): the lower and upper limits, row by row
        self._outside: np.ndarray | None = None  # (2, rows, dof) bool: below, above the limits
        self._effort_threshold = self.effort_margin * self.effort_limit
        self._limits: np.ndarray | None = None  # the compiled path's thresholds and position limits
        self._velocity_threshold = self.velocity_margin * self.velocity_limit
        self.dof = n
        self.samples = 0
        self.t0: float | None = None  # s, the first and the last sample's time
        self.t_end: float | None = None
        self.peaks = Peak(3 * n)  # the blocks of the work array
        self.peak_effort = _PeakPart(self.peaks, _ABS_TAU, n)
        self.peak_velocity = _PeakPart(self.peaks, _ABS_QD, n)
        self.max_power = _PeakPart(self.peaks, _P, n)
        self.min_power = Peak(n)  # of −P
        self.max_q = Peak(n)
        self.min_q = Peak(n)  # of −q
        self.first_effort = FirstTime(n)
        self.first_velocity = FirstTime(n)
        self.first_above = FirstTime(n)
        self.first_below = FirstTime(n)
        # P, τ², max(P, 0) and the outside-position-limits indicator (0 or 1): one integral of 4·dof
        # columns, each summed down the rows (in row order) as it would be alone.
        self._integrals = Trapezoid(4 * n)
        # Read as before: P, τ², max(P, 0) (3·dof columns) and the indicator (dof columns).
        self.integrals = _TotalPart(self._integrals, 0, 3 * n)
        self.outside = _TotalPart(self._integrals, 3 * n, 4 * n)
        self.dt = DtHistogram()
        self.dt_min = np.inf
        self.dt_max = -np.inf
        self.dt_max_at: float | None = None
        self.residual_peak = Peak(n)
        self.residual_sq = np.zeros(n)
        self.residual_sum = np.zeros(n)
        self.moments = Moments(n)
        self.has_measured: bool | None = None  # decided by the first chunk
        self.base_peak = Peak(6) if model.floating else None  # |base force|, |base moment| per axis
        self.report: Report | None = None

    def on_chunk(self, chunk) -> None:
        traj = chunk.trajectory
        t = np.asarray(traj.time, float)
        tau = chunk.result.tau
        q, qd = traj.position, traj.velocity
        if self.t0 is None:
            self.t0 = float(t[0])
            self.has_measured = traj.effort is not None
        # Sample intervals, the one across the chunk edge included.
        edge = t if self.t_end is None else np.concatenate([[self.t_end], t])
        if edge.shape[0] > 1:
            dt = np.diff(edge)
            self.dt.update(dt)
            k = int(np.argmax(dt))
            if dt[k] > self.dt_max:
                self.dt_max, self.dt_max_at = float(dt[k]), float(edge[k])
            self.dt_min = min(self.dt_min, float(dt.min()))
        self.t_end = float(t[-1])
        self.samples += t.shape[0]

        accumulate = LIBRARY.for_rows(t.shape[0])
        if accumulate is None or not self._compiled_rows(accumulate, t, tau, q, qd):
            self._numpy_rows(t, tau, q, qd)

        result = chunk.result
        if self.base_peak is not None and result.base_force is not None and result.base_moment is not None:
            self.base_peak.update(np.abs(np.concatenate([result.base_force, result.base_moment], axis=1)), t)
        if self.has_measured and traj.effort is not None:
            residual = traj.effort - tau
            self.residual_peak.update(np.abs(residual), t)
            self.residual_sq += column_sums(residual * residual)  # residual.sum(axis=0)'s bits, faster
            self.residual_sum += column_sums(residual)
            self.moments.update(traj.effort, tau)
        else:
            self.has_measured = False

    def _numpy_rows(self, t, tau, q, qd, sub_block: int = SUB_BLOCK) -> None:
        """The per-sample statistics of one chunk's rows, in numpy (the reference for the compiled path)."""
        # A sub-block of rows at a time: every temporary then stays in the CPU cache instead of
        # streaming chunk-sized arrays through memory a dozen times (this was ~20 % of a CSV run).
        # Peaks and first times do not depend on the split; the integrals carry their running sum from
        # sub-block to sub-block, so every figure is the same bit for bit.
        self._integrals.start()
        for a in range(0, t.shape[0], sub_block):
            b = min(a + sub_block, t.shape[0])
            self._sub_block(t[a:b], tau[a:b], q[a:b], qd[a:b])
        self._integrals.finish()

    def _state_arrays(self) -> dict:
        """The state the compiled path reads and writes, by :data:`compiled.STATE` name."""
        return {"peak_value": self.peaks.value, "peak_time": self.peaks.time,
                "min_power_value": self.min_power.value, "min_power_time": self.min_power.time,
                "max_q_value": self.max_q.value, "max_q_time": self.max_q.time,
                "min_q_value": self.min_q.value, "min_q_time": self.min_q.time,
                "first_effort": self.first_effort.time, "first_velocity": self.first_velocity.time,
                "first_above": self.first_above.time, "first_below": self.first_below.time}

    def _compiled_rows(self, accumulate: compiled.Accumulate, t, tau, q, qd, sub_block: int = SUB_BLOCK) -> bool:
        """:meth:`_numpy_rows` by the compiled accumulation, the same bits; False (nothing done) when it
        cannot read the arrays in place."""
        n = self.dof
        state = np.zeros(compiled.STATE_WORDS * n + 2)
        for name, array in self._state_arrays().items():
            start, width = compiled.STATE[name]
            state[start * n:(start + width) * n] = array
        carried_time, carried = self._integrals.carried
        if carried_time is not None and carried is not None:
            start, width = compiled.STATE["carried_values"]
            state[start * n:(start + width) * n] = carried
            state[-2:] = 1.0, carried_time
        if self._limits is None:
            self._limits = np.concatenate([np.broadcast_to(np.asarray(x, float), (n,)) for x in (
                self._effort_threshold, self._velocity_threshold, self.lower, self.upper)])
        if not accumulate(t, tau, q, qd, self._limits, state, sub_block):
            return False
        part = {name: state[start * n:(start + width) * n].copy() for name, (start, width) in compiled.STATE.items()}
        self.peaks.value, self.peaks.time = part["peak_value"], part["peak_time"]
        self.min_power.value, self.min_power.time = part["min_power_value"], part["min_power_time"]
        self.max_q.value, self.max_q.time = part["max_q_value"], part["max_q_time"]
        self.min_q.value, self.min_q.time = part["min_q_value"], part["min_q_time"]
        self.first_effort.time, self.first_velocity.time = part["first_effort"], part["first_velocity"]
        self.first_above.time, self.first_below.time = part["first_above"], part["first_below"]
        if state[-2] != 0.0:
            self._integrals.carry(float(state[-1]), part["carried_values"])
        self._integrals.add_sum(part["running"])
        return True

    def _sub_block(self, t, tau, q, qd) -> None:
        n, rows = self.dof, t.shape[0]
        if self._work is None or self._integrands is None or self._work.shape[1] < rows:
            self._work = np.empty((4, rows, n))  # kept from block to block (no page faults per block)
            self._integrands = np.zeros((rows, 4 * n))
            self._outside_zero = True
            self._outside = np.empty((2, rows, n), dtype=bool)
            # The limits repeated row by row: a comparison of two (rows, dof) arrays is one long
            # contiguous loop, whereas against a (dof,) row it runs a loop of dof elements per row.
            self._bounds = np.empty((2, rows, n))
            self._bounds[0], self._bounds[1] = self.lower, self.upper
        work, integrands = self._work[:, :rows], self._integrands[:rows]
        abs_tau, abs_qd, power = work[_ABS_TAU], work[_ABS_QD], work[_P]
        np.abs(tau, out=abs_tau)
        np.abs(qd, out=abs_qd)
        np.multiply(tau, qd, out=power)  # W
        np.copyto(work[_Q], q)  # beside P: one reduction for the maxima of all four, one for P's and q's minima
        # One reduction for three peaks. The maxima (and minima) also decide the limit checks: no
        # sample of a column exceeds a bound unless its extremum does, and a first time once known
        # stays, so the per-sample comparisons run only on the rare sub-block with a new violation
        # in it; the first times are then those of comparing every sample.
        maxima = column_max(work)  # (4, n)
        self.peaks.update_blocks(work[:_Q], t, maxima[:_Q])
        minima = column_min(work[_P:])  # (2, n): P's, q's
        self.min_power.update_negated(power, t, minima[0])
        q_max, q_min = maxima[_Q], minima[1]
        self.max_q.update(q, t, q_max)
        self.min_q.update_negated(q, t, q_min)
        if self._effort_limited and _new_hit(maxima[_ABS_TAU] > self._effort_threshold, self.first_effort):
            self.first_effort.update(abs_tau > self._effort_threshold, t)
        if self._velocity_limited and _new_hit(maxima[_ABS_QD] > self._velocity_threshold, self.first_velocity):
            self.first_velocity.update(abs_qd > self._velocity_threshold, t)
        integrands[:, :n] = power
        np.multiply(tau, tau, out=integrands[:, n:2 * n])
        np.maximum(power, 0.0, out=integrands[:, 2 * n:3 * n])
        if self._position_limited and ((q_max > self.upper).any() or (q_min < self.lower).any()):
            assert self._bounds is not None and self._outside is not None
            under, over = self._outside[0, :rows], self._outside[1, :rows]
            np.less(q, self._bounds[0, :rows], out=under)
            np.greater(q, self._bounds[1, :rows], out=over)
            # Only a column without a first time yet whose extremum is beyond its bound can get one.
            if _new_hit(q_max > self.upper, self.first_above):
                self.first_above.update(over, t)
            if _new_hit(q_min < self.lower, self.first_below):
                self.first_below.update(under, t)
            np.logical_or(over, under, out=over)
            # The 0/1 indicator as float64 (added as numbers, not or-ed as booleans).
            np.copyto(integrands[:, 3 * n:], over)  # 1.0 outside, 0.0 inside
            self._outside_zero = False
        elif not self._outside_zero:
            # No sample outside: the block adds exactly +0 to the indicator's integral, once the
            # block's indicator is 0 again (in the whole buffer: a later block may be longer).
            self._integrands[:, 3 * n:] = 0.0
            self._outside_zero = True
        self._integrals.add(t, integrands)

    def finish(self, summary=None) -> Report:
        t0, t_end = self.t0, self.t_end
        if t0 is None or t_end is None:
            raise InputError(None, None, "no samples")
        n = self.model.dof
        duration = t_end - t0
        integral = self._integrals.total
        if duration > 0:
            rms = np.sqrt(integral[n:2 * n] / duration)
        else:
            rms = self.peak_effort.value.copy()  # one sample: |τ|
        with np.errstate(invalid="ignore", divide="ignore"):
            effort_pct = 100.0 * self.peak_effort.value / self.effort_limit
            velocity_pct = 100.0 * self.peak_velocity.value / self.velocity_limit
        joints = []
        for j, name in enumerate(self.names):
            joints.append(JointReport(
                name=name, effort_unit="N" if self.prismatic[j] else "N·m",
                position_unit="m" if self.prismatic[j] else "rad",
                peak_abs_effort=float(self.peak_effort.value[j]), peak_effort_time_s=float(self.peak_effort.time[j]),
                rms_effort=float(rms[j]), effort_limit=finite_or_none(self.effort_limit[j]),
                peak_effort_percent=finite_or_none(effort_pct[j]),
                peak_abs_velocity=float(self.peak_velocity.value[j]),
                peak_velocity_time_s=float(self.peak_velocity.time[j]),
                velocity_limit=finite_or_none(self.velocity_limit[j]),
                peak_velocity_percent=finite_or_none(velocity_pct[j]),
                lower_limit=finite_or_none(self.lower[j]), upper_limit=finite_or_none(self.upper[j]),
                time_outside_position_limits_s=float(integral[3 * n + j]),
                max_power_W=float(self.max_power.value[j]), max_power_time_s=float(self.max_power.time[j]),
                min_power_W=float(-self.min_power.value[j]), min_power_time_s=float(self.min_power.time[j]),
                positive_work_J=float(integral[2 * n + j]), net_work_J=float(integral[j])))

        violations = []
        for j, name in enumerate(self.names):
            if not np.isnan(self.first_effort.time[j]):
                violations.append(Violation(name, "effort", float(self.peak_effort.value[j]),
                                            float(self.effort_limit[j]),
                                            float(self.effort_margin * self.effort_limit[j]),
                                            float(self.first_effort.time[j]), float(self.peak_effort.time[j])))
            if not np.isnan(self.first_velocity.time[j]):
                violations.append(Violation(name, "velocity", float(self.peak_velocity.value[j]),
                                            float(self.velocity_limit[j]),
                                            float(self.velocity_margin * self.velocity_limit[j]),
                                            float(self.first_velocity.time[j]), float(self.peak_velocity.time[j])))
            for first, peak, sign, bound in ((self.first_below, self.min_q, -1.0, self.lower[j]),
                                             (self.first_above, self.max_q, 1.0, self.upper[j])):
                if not np.isnan(first.time[j]):
                    violations.append(Violation(name, "position", float(sign * peak.value[j]), float(bound),
                                                float(bound), float(first.time[j]), float(peak.time[j])))
        violations.sort(key=lambda v: (v.first_time_s, self.names.index(v.joint)))

        residuals = None
        if self.has_measured:
            count = self.samples
            corr = self.moments.correlation()
            residuals = [ResidualReport(name, float(np.sqrt(self.residual_sq[j] / count)),
                                        float(self.residual_sum[j] / count), float(self.residual_peak.value[j]),
                                        float(self.residual_peak.time[j]), finite_or_none(corr[j]))
                         for j, name in enumerate(self.names)]

        median = self.dt.median_ns()
        info = getattr(summary, "info", None)
        # The run's provenance (a RunInfo, or a dict such as retime's record) goes into the report too.
        provenance = (dict(info) if isinstance(info, dict) else
                      info.as_dict() if info is not None and hasattr(info, "as_dict") else None)
        if isinstance(info, dict):
            info = None
        self.report = Report(
            robot=getattr(info, "robot", "") or "", trajectory=getattr(info, "trajectory", "") or "",
            output=getattr(summary, "output", "") or "", samples=self.samples, duration_s=float(duration),
            time_start_s=t0, time_end_s=t_end,
            dt_min_s=None if median is None else self.dt_min,
            dt_median_s=None if median is None else median * 1e-9,
            dt_max_s=None if median is None else self.dt_max, dt_max_at_s=self.dt_max_at,
            gap_threshold_s=None if median is None else GAP_FACTOR * median * 1e-9,
            gap_count=0 if median is None else self.dt.count_above(GAP_FACTOR * median),
            mass_moved_kg=float(self.model.mass.sum()), effort_margin=self.effort_margin,
            velocity_margin=self.velocity_margin, joints=joints, violations=violations, residuals=residuals,
            elapsed_s=getattr(summary, "elapsed", None), provenance=provenance)
        if provenance is not None and not self.report.robot:
            self.report.robot = str(provenance.get("robot") or "")
            self.report.trajectory = str(provenance.get("trajectory") or provenance.get("path") or "")
        if self.base_peak is not None:
            value, time = self.base_peak.value, self.base_peak.time
            self.report.base_wrench = {"frame": self.model.base_link,
                                       "peak_abs_force_N": [float(v) for v in value[:3]],
                                       "peak_force_time_s": [float(v) for v in time[:3]],
                                       "peak_abs_moment_Nm": [float(v) for v in value[3:]],
                                       "peak_moment_time_s": [float(v) for v in time[3:]]}
        return self.report


# --- the compiled path ------------------------------------------------------------------------------

#: The compiled accumulation (:mod:`.compiled`), used for chunks of :data:`MIN_ROWS` rows or more.
LIBRARY = native.FixedLibrary(compiled.TEXT, what="compiled report accumulation", version=compiled.FORMAT,
                              load=compiled.load, check=lambda accumulate: self_check(accumulate))


def _check_inputs(n: int = 3, chunks: tuple[int, ...] = (500, 300, 419)):
    """Chunks for the self-check: irregular times, ties of the peaks, exact zeros of both signs (a joint
    at rest: P = ±0), excursions beyond every limit in later sub-blocks, a NaN in one column."""
    total = sum(chunks)
    k = np.arange(total, dtype=float)
    t = np.cumsum(1e-3 * (1.0 + 0.25 * np.sin(0.37 * k))) + 2.0
    t[10:40] = t[10] + 1e-3 * np.arange(30)  # a uniform stretch
    tau = np.stack([3.0 * np.sin(0.11 * k + j) for j in range(n)], axis=1)
    tau[:, 0] = np.round(tau[:, 0], 1)  # many exact ties of the peak
    qd = np.stack([np.cos(0.07 * k + 2 * j) for j in range(n)], axis=1)
    qd[200:230, 1] = 0.0  # at rest: P = −0 where τ < 0
    tau[210:220, 1] = -0.0
    q = np.stack([1.2 * np.sin(0.03 * k + j) for j in range(n)], axis=1)
    tau[450, n - 1] = np.nan  # in the first chunk's second sub-block
    rows = np.cumsum((0,) + chunks)
    return [(t[a:b], tau[a:b], q[a:b], qd[a:b]) for a, b in zip(rows[:-1], rows[1:])]


def _check_accumulator(n: int) -> ReportAccumulator:
    model = SimpleNamespace(independent=np.arange(n), dof=n, independent_names=tuple(f"j{j}" for j in range(n)),
                            is_prismatic=np.zeros(n, bool), effort_limit=np.array([2.9, 0.0, 2.5] * n)[:n],
                            velocity_limit=np.array([0.95, 0.99, np.inf] * n)[:n],
                            lower=np.array([-1.1, -np.inf, -1.19] * n)[:n], upper=np.array([1.15, 1.1, np.inf] * n)[:n],
                            floating=False, mass=np.ones(n), base_link="base")
    return ReportAccumulator(cast(RobotModel, model))


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit for bit, except that any NaN equals any NaN (their payloads carry nothing: a NaN is reported as null)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    nan = np.isnan(a)
    return a.shape == b.shape and bool((nan == np.isnan(b)).all()) and np.array_equal(
        a[~nan].view(np.int64), b[~nan].view(np.int64))


CHECK_SUB_BLOCK = 64  # rows per sub-block in the self-check: several sub-blocks per chunk, in little time


def self_check(accumulate: compiled.Accumulate) -> bool:
    """Whether ``accumulate`` gives the numpy path's state bit for bit on :func:`_check_inputs`
    (chunk by chunk, with the numpy path taking over for one chunk in the middle)."""
    n = 3
    reference, tested = _check_accumulator(n), _check_accumulator(n)
    for number, (t, tau, q, qd) in enumerate(_check_inputs(n)):
        reference._numpy_rows(t, tau, q, qd, CHECK_SUB_BLOCK)
        if number == 1:
            tested._numpy_rows(t, tau, q, qd, CHECK_SUB_BLOCK)
        elif not tested._compiled_rows(accumulate, t, tau, q, qd, CHECK_SUB_BLOCK):
            return False
        expected, got = reference._state_arrays(), tested._state_arrays()
        if not all(_same(expected[name], got[name]) for name in expected):
            return False
        if not _same(reference._integrals.total, tested._integrals.total):
            return False
        (t_a, f_a), (t_b, f_b) = reference._integrals.carried, tested._integrals.carried
        if t_a != t_b or f_a is None or f_b is None or not np.array_equal(f_a, f_b):
            return False
    return True
