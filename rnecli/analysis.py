"""Turning raw torques into answers: the run report, limit checks, torque decomposition, residuals
against measured effort, and a friction fit.

Everything here streams: :class:`ReportAccumulator` and :class:`FrictionFit` are run observers
(``on_chunk(chunk)`` then ``finish(summary)``, see :mod:`rnecli.run`) that keep O(dof) state, so a
log far larger than memory is summarised in one pass. Integrals use the trapezoidal rule over every
interval between consecutive samples, chunk edges included, so the figures do not depend on how
the file was chunked (up to floating-point rounding).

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

The torque decomposition uses the linearity of Newton–Euler in (gravity, q̈, loads) and the
quadratic velocity terms (equations 3.13–3.26): with ``rnea(q, q̇, q̈, g, loads)``,

    τ = rnea(q, 0, 0, g) + rnea(q, 0, q̈, 0) + rnea(q, q̇, 0, 0) + friction(q̇) + rnea(q, 0, 0, 0, loads)
        gravity           inertial M(q)q̈      Coriolis C(q,q̇)q̇   friction        external wrenches

each term one batched pass over the chunk (armature·q̈ is part of the inertial term).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from . import __version__
from .dynamics import body_loads, expand_mimic, friction_torque, joint_friction, reduce_mimic, rnea
from .errors import InputError
from .model import RobotModel
from .run import ExtraSeries
from .streaming import DtHistogram, FirstTime, Moments, Peak, Trapezoid

SCHEMA = "rnecli.report/1"
SCHEMA_FILE = Path(__file__).with_name("report.schema.json")
GAP_FACTOR = 1.5  # an interval longer than 1.5 × the median dt is a gap (a dropped sample gives 2×)
COMPONENTS = ("gravity", "inertial", "coriolis", "friction", "external")


def _num(value):
    """A float for JSON: non-finite values (no limit, no data) become None (null)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


# ----- the report --------------------------------------------------------------------------------


@dataclass
class JointReport:
    """One joint's figures (see the module docstring for definitions). Units: ``effort_unit``
    (N·m or N), ``position_unit`` (rad or m); times in s, power in W, work in J."""

    name: str
    effort_unit: str
    position_unit: str
    peak_abs_effort: float
    peak_effort_time_s: float
    rms_effort: float
    effort_limit: float | None
    peak_effort_percent: float | None
    peak_abs_velocity: float
    peak_velocity_time_s: float
    velocity_limit: float | None
    peak_velocity_percent: float | None
    lower_limit: float | None
    upper_limit: float | None
    time_outside_position_limits_s: float
    max_power_W: float
    max_power_time_s: float
    min_power_W: float
    min_power_time_s: float
    positive_work_J: float
    net_work_J: float


@dataclass
class Violation:
    """A limit exceeded: ``quantity`` is effort | velocity | position; ``value`` the worst sample
    (|τ|, |q̇|, or q for position), ``limit`` the limit itself, ``threshold`` what was tested
    (margin × limit; the bound itself for position), ``first_time_s`` the first sample beyond it."""

    joint: str
    quantity: str
    value: float
    limit: float
    threshold: float
    first_time_s: float
    peak_time_s: float


@dataclass
class ResidualReport:
    """Measured − computed effort of one joint: sample RMS, mean, peak |r| with its time, and the
    Pearson correlation of measured with computed (None when either is constant)."""

    name: str
    rms: float
    mean: float
    peak_abs: float
    peak_time_s: float
    correlation: float | None


@dataclass
class FrictionFitResult:
    """Fitted friction of one joint: ``measured − rigid-body τ ≈ damping·q̇ + friction·sign(q̇) +
    offset``. ``damping``/``friction`` are the joint's own coefficients (mimic followers' friction,
    which also lands on this joint, already subtracted) and None when not identifiable (``note``
    says why). RMS of the residual before (model as given) and after the fit."""

    name: str
    damping: float | None
    friction: float | None
    offset: float | None
    model_damping: float
    model_friction: float
    rms_before: float
    rms_after: float
    samples: int
    note: str | None = None


@dataclass
class Report:
    """The whole run's report; ``to_dict()`` follows the versioned JSON schema :data:`SCHEMA`
    (``rnecli/report.schema.json``, documented in the README)."""

    robot: str
    trajectory: str
    output: str
    samples: int
    duration_s: float
    time_start_s: float
    time_end_s: float
    dt_min_s: float | None
    dt_median_s: float | None
    dt_max_s: float | None
    dt_max_at_s: float | None
    gap_threshold_s: float | None
    gap_count: int
    mass_moved_kg: float
    effort_margin: float
    velocity_margin: float
    joints: list[JointReport]
    violations: list[Violation]
    residuals: list[ResidualReport] | None = None
    friction_fit: list[FrictionFitResult] | None = None
    elapsed_s: float | None = None

    @property
    def passed(self) -> bool:
        """No limit exceeded."""
        return not self.violations

    def to_dict(self) -> dict:
        def clean(obj):
            if isinstance(obj, dict):
                return {k: clean(v) for k, v in obj.items()}
            if isinstance(obj, list):
                return [clean(v) for v in obj]
            if isinstance(obj, (float, np.floating)):
                return _num(obj)
            if isinstance(obj, np.integer):
                return int(obj)
            return obj

        body = asdict(self)
        out = {"schema": SCHEMA, "tool": "rnecli", "version": __version__, "passed": self.passed}
        run = {k: body[k] for k in ("robot", "trajectory", "output", "samples", "duration_s", "time_start_s",
                                    "time_end_s", "mass_moved_kg", "elapsed_s")}
        run["dt"] = {"min_s": body["dt_min_s"], "median_s": body["dt_median_s"], "max_s": body["dt_max_s"],
                     "max_at_s": body["dt_max_at_s"], "gap_threshold_s": body["gap_threshold_s"],
                     "gap_count": body["gap_count"]}
        out["run"] = run
        out["margins"] = {"effort": body["effort_margin"], "velocity": body["velocity_margin"]}
        out["joints"] = body["joints"]
        out["violations"] = body["violations"]
        out["residuals"] = body["residuals"]
        out["friction_fit"] = body["friction_fit"]
        return clean(out)

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False, ensure_ascii=False)

    # ----- tables ---------------------------------------------------------------------------
    def _rows(self):
        header = ["joint", "peak |τ|", "at s", "RMS τ", "% limit", "peak |q̇|", "at s", "% limit",
                  "outside s", "max P W", "+work J", "net J"]
        rows = []
        for j in self.joints:
            rows.append([j.name, _g(j.peak_abs_effort) + " " + j.effort_unit, _g(j.peak_effort_time_s),
                         _g(j.rms_effort), _pct(j.peak_effort_percent), _g(j.peak_abs_velocity),
                         _g(j.peak_velocity_time_s), _pct(j.peak_velocity_percent),
                         _g(j.time_outside_position_limits_s), _g(j.max_power_W), _g(j.positive_work_J),
                         _g(j.net_work_J)])
        return header, rows

    def _run_line(self) -> str:
        if self.dt_median_s is None:
            timing = "one sample"
        else:
            gaps = "no gaps" if not self.gap_count else f"{self.gap_count} gap(s) > {_g(self.gap_threshold_s)} s"
            timing = (f"dt min {_g(self.dt_min_s)} / median {_g(self.dt_median_s)} / max {_g(self.dt_max_s)} s"
                      f" ({gaps})")
        return (f"{self.samples} samples over {_g(self.duration_s)} s ({_g(self.time_start_s)} → "
                f"{_g(self.time_end_s)} s), {timing}; mass moved {_g(self.mass_moved_kg)} kg")

    def _violation_lines(self):
        margins = f"effort margin {self.effort_margin:g}, velocity margin {self.velocity_margin:g}"
        if not self.violations:
            return [f"limits: none exceeded ({margins})"]
        lines = [f"limits exceeded: {len(self.violations)} ({margins})"]
        for v in self.violations:
            lines.append(violation_line(v))
        return lines

    def _residual_rows(self):
        header = ["joint", "RMS", "mean", "peak |r|", "at s", "corr"]
        return header, [[r.name, _g(r.rms), _g(r.mean), _g(r.peak_abs), _g(r.peak_time_s),
                         "-" if r.correlation is None else f"{r.correlation:.6f}"] for r in self.residuals]

    def format_text(self) -> str:
        header, rows = self._rows()
        lines = [self._run_line(), *_text_table(header, rows), *self._violation_lines()]
        if self.residuals:
            lines.append("residuals (measured − computed effort):")
            lines += _text_table(*self._residual_rows())
        if self.friction_fit:
            lines.append("friction fit (measured − rigid-body τ = damping·q̇ + friction·sign q̇ + offset):")
            lines += _text_table(*_fit_rows(self.friction_fit))
        return "\n".join(lines)

    def format_markdown(self) -> str:
        header, rows = self._rows()
        lines = [self._run_line(), "", *_markdown_table(header, rows), ""]
        lines += [f"- {line.strip()}" if k else line for k, line in enumerate(self._violation_lines())]
        if self.residuals:
            lines += ["", "Residuals (measured − computed effort):", "", *_markdown_table(*self._residual_rows())]
        if self.friction_fit:
            lines += ["", "Friction fit:", "", *_markdown_table(*_fit_rows(self.friction_fit))]
        return "\n".join(lines)

    def format(self, kind: str) -> str:
        """The report as ``text``, ``markdown`` or ``json``."""
        if kind == "text":
            return self.format_text()
        if kind == "markdown":
            return self.format_markdown()
        if kind == "json":
            return self.to_json()
        raise ValueError(f"unknown report format {kind!r}")


def violation_line(v: Violation) -> str:
    """One line naming a violation: joint, quantity, value, limit, first time."""
    if v.quantity == "position":
        side = "below lower" if v.value < v.limit else "above upper"
        what = f"position {v.value:.6g} {side} limit {v.limit:.6g}"
    else:
        what = f"{v.quantity} {v.value:.6g} > {v.threshold:.6g} (limit {v.limit:.6g})"
    return f"  {v.joint}: {what}, first at t = {v.first_time_s:.6g} s, worst at t = {v.peak_time_s:.6g} s"


def _g(value) -> str:
    return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.6g}"


def _pct(value) -> str:
    return "-" if value is None else f"{value:.1f}"


def _fit_rows(fits):
    header = ["joint", "damping", "friction", "offset", "RMS before", "RMS after", "note"]
    return header, [[f.name, _g(f.damping), _g(f.friction), _g(f.offset), _g(f.rms_before), _g(f.rms_after),
                     f.note or ""] for f in fits]


def _text_table(header, rows):
    widths = [max(len(str(c)) for c in column) for column in zip(header, *rows)]

    def line(cells):
        return "  ".join(str(c).ljust(w) if k == 0 else str(c).rjust(w)
                         for k, (c, w) in enumerate(zip(cells, widths))).rstrip()
    return [line(header), "  ".join("-" * w for w in widths), *(line(r) for r in rows)]


def _markdown_table(header, rows):
    def cell(value):
        return str(value).replace("|", "\\|")  # a literal bar would end the cell
    header = [cell(h) for h in header]
    rows = [[cell(c) for c in r] for r in rows]
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" if k == 0 else "---:" for k in range(len(header))) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out


def _finite_limit(values):
    """Limits as floats, with 0 or negative (a URDF's "no limit given") and inf meaning none."""
    values = np.asarray(values, float)
    return np.where(np.isfinite(values) & (values > 0), values, np.inf)


# ----- the report accumulator --------------------------------------------------------------------


class ReportAccumulator:
    """Run observer that builds a :class:`Report` in one pass, O(dof) memory.

    ``effort_margin``/``velocity_margin``: the fraction of each limit above which it counts as
    exceeded (1.0 = the limit itself). After the run, ``self.report`` holds the :class:`Report`.
    """

    def __init__(self, model: RobotModel, *, effort_margin: float = 1.0, velocity_margin: float = 1.0):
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
        self.samples = 0
        self.t0 = self.t_end = None
        self.peak_effort = Peak(n)
        self.peak_velocity = Peak(n)
        self.max_power = Peak(n)
        self.min_power = Peak(n)  # of −P
        self.max_q = Peak(n)
        self.min_q = Peak(n)  # of −q
        self.first_effort = FirstTime(n)
        self.first_velocity = FirstTime(n)
        self.first_above = FirstTime(n)
        self.first_below = FirstTime(n)
        self.integrals = Trapezoid(4 * n)  # τ², P, max(P, 0), outside-indicator
        self.dt = DtHistogram()
        self.dt_min = np.inf
        self.dt_max = -np.inf
        self.dt_max_at = None
        self.residual_peak = Peak(n)
        self.residual_sq = np.zeros(n)
        self.residual_sum = np.zeros(n)
        self.moments = Moments(n)
        self.has_measured = None
        self.report: Report | None = None

    def on_chunk(self, chunk) -> None:
        traj = chunk.trajectory
        t = np.asarray(traj.time, float)
        tau = chunk.result.tau
        q, qd = traj.position, traj.velocity
        n = self.model.dof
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

        abs_tau, abs_qd = np.abs(tau), np.abs(qd)
        power = tau * qd  # W
        self.peak_effort.update(abs_tau, t)
        self.peak_velocity.update(abs_qd, t)
        self.max_power.update(power, t)
        self.min_power.update(-power, t)
        self.max_q.update(q, t)
        self.min_q.update(-q, t)
        self.first_effort.update(abs_tau > self.effort_margin * self.effort_limit, t)
        self.first_velocity.update(abs_qd > self.velocity_margin * self.velocity_limit, t)
        above, below = q > self.upper, q < self.lower
        self.first_above.update(above, t)
        self.first_below.update(below, t)
        stacked = np.empty((t.shape[0], 4 * n))
        stacked[:, :n] = tau * tau
        stacked[:, n:2 * n] = power
        stacked[:, 2 * n:3 * n] = np.maximum(power, 0.0)
        stacked[:, 3 * n:] = above | below
        self.integrals.update(t, stacked)

        if self.has_measured and traj.effort is not None:
            residual = traj.effort - tau
            self.residual_peak.update(np.abs(residual), t)
            self.residual_sq += (residual * residual).sum(axis=0)
            self.residual_sum += residual.sum(axis=0)
            self.moments.update(traj.effort, tau)
        else:
            self.has_measured = False

    def finish(self, summary=None) -> Report:
        if self.t0 is None:
            raise InputError(None, None, "no samples")
        n = self.model.dof
        duration = self.t_end - self.t0
        integral = self.integrals.total
        if duration > 0:
            rms = np.sqrt(integral[:n] / duration)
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
                rms_effort=float(rms[j]), effort_limit=_num(self.effort_limit[j]),
                peak_effort_percent=_num(effort_pct[j]),
                peak_abs_velocity=float(self.peak_velocity.value[j]),
                peak_velocity_time_s=float(self.peak_velocity.time[j]),
                velocity_limit=_num(self.velocity_limit[j]), peak_velocity_percent=_num(velocity_pct[j]),
                lower_limit=_num(self.lower[j]), upper_limit=_num(self.upper[j]),
                time_outside_position_limits_s=float(integral[3 * n + j]),
                max_power_W=float(self.max_power.value[j]), max_power_time_s=float(self.max_power.time[j]),
                min_power_W=float(-self.min_power.value[j]), min_power_time_s=float(self.min_power.time[j]),
                positive_work_J=float(integral[2 * n + j]), net_work_J=float(integral[n + j])))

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
                                        float(self.residual_peak.time[j]), _num(corr[j]))
                         for j, name in enumerate(self.names)]

        median = self.dt.median_ns()
        info = getattr(summary, "info", None)
        self.report = Report(
            robot=getattr(info, "robot", "") or "", trajectory=getattr(info, "trajectory", "") or "",
            output=getattr(summary, "output", "") or "", samples=self.samples, duration_s=float(duration),
            time_start_s=self.t0, time_end_s=self.t_end,
            dt_min_s=None if median is None else self.dt_min,
            dt_median_s=None if median is None else median * 1e-9,
            dt_max_s=None if median is None else self.dt_max, dt_max_at_s=self.dt_max_at,
            gap_threshold_s=None if median is None else GAP_FACTOR * median * 1e-9,
            gap_count=0 if median is None else self.dt.count_above(GAP_FACTOR * median),
            mass_moved_kg=float(self.model.mass.sum()), effort_margin=self.effort_margin,
            velocity_margin=self.velocity_margin, joints=joints, violations=violations, residuals=residuals,
            elapsed_s=getattr(summary, "elapsed", None))
        return self.report


# ----- torque decomposition ----------------------------------------------------------------------


def _full_state(model, chunk):
    traj = chunk.trajectory
    return (expand_mimic(model, traj.position), expand_mimic(model, traj.velocity, derivative=True),
            expand_mimic(model, traj.acceleration, derivative=True))


def torque_component(model: RobotModel, chunk, options, component: str) -> np.ndarray:
    """One term of the decomposition (module docstring) for a result chunk: (T, dof), N·m or N.

    The five terms sum to the chunk's total τ up to rounding. One batched N–E pass per term.
    """
    q, qd, qdd = _full_state(model, chunk)
    zero = np.zeros_like(q)
    none = (0.0, 0.0, 0.0)
    if component == "gravity":
        tau = rnea(model, q, zero, zero, gravity=options.gravity, wrenches=False)[0]
    elif component == "inertial":
        tau = rnea(model, q, zero, qdd, gravity=none, wrenches=False)[0]  # M(q) q̈, armature·q̈ included
    elif component == "coriolis":
        tau = rnea(model, q, qd, zero, gravity=none, wrenches=False)[0]  # C(q, q̇) q̇
    elif component == "friction":
        tau = friction_torque(model, qd) if options.friction else zero
    elif component == "external":
        wrenches = options.external_wrenches  # constant loads (the pipeline refuses series)
        if not wrenches:
            tau = zero
        else:
            force, moment = body_loads(model, wrenches, q.shape[0])
            tau = rnea(model, q, zero, zero, gravity=none, body_force=force, body_moment=moment,
                       wrenches=False)[0]
    else:
        raise ValueError(f"unknown torque component {component!r} (expected one of {', '.join(COMPONENTS)})")
    return reduce_mimic(model, tau)


def component_series(components: Sequence[str] = COMPONENTS) -> list[ExtraSeries]:
    """Extra output series ``<component>/<joint>`` for ``run_torques(..., extra_series=...)``."""
    def make(name):
        return ExtraSeries(name, lambda model, chunk, options: torque_component(model, chunk, options, name))
    return [make(name) for name in components]


def residual_series() -> ExtraSeries:
    """``residual/<joint>`` = measured − computed effort; written only when the input has effort."""
    return ExtraSeries("residual", lambda model, chunk, options: chunk.trajectory.effort - chunk.result.tau,
                       when=lambda chunk: chunk.trajectory.effort is not None)


# ----- friction fit ------------------------------------------------------------------------------


class FrictionFit:
    """Run observer fitting per-joint viscous and Coulomb friction (and an offset) by linear least
    squares, streaming: the 3×3 normal equations of each joint are summed chunk by chunk.

    Target: ``y = measured − τ_rigid``, where ``τ_rigid`` is the computed τ without the model's
    friction term; model ``y ≈ b·q̇ + c·sign(q̇) + o``. The fitted ``b``, ``c`` are then the total
    friction seen by the joint; the friction of mimic followers (which reaches the master as
    k²·b_m, |k|·c_m) is subtracted so that the printed coefficients are the joint's own, ready for
    ``--params``. A term is dropped (None, with a note) when the motion cannot identify it: no
    Coulomb term unless the joint moved both ways, nothing but the offset if it never moved.
    """

    def __init__(self, model: RobotModel, options, *, source: str | None = None):
        self.model = model
        self.options = options
        self.source = source
        n = model.dof
        self.gram = np.zeros((n, 3, 3))
        self.rhs = np.zeros((n, 3))
        self.yy = np.zeros(n)
        self.before = np.zeros(n)  # Σ (measured − τ)²
        self.positive = np.zeros(n, dtype=np.int64)
        self.negative = np.zeros(n, dtype=np.int64)
        self.samples = 0
        self.results: list[FrictionFitResult] | None = None

    def on_chunk(self, chunk) -> None:
        traj = chunk.trajectory
        if traj.effort is None:
            raise InputError(traj.source, "header", "--fit-friction needs measured effort: "
                             "expected 'effort/<joint>' columns for every joint")
        model = self.model
        tau = chunk.result.tau
        rigid = tau
        if self.options.friction:
            rigid = tau - joint_friction(model, traj.velocity)
        y = traj.effort - rigid
        qd = traj.velocity
        phi = np.stack([qd, np.sign(qd), np.ones_like(qd)], axis=2)  # (T, dof, 3)
        self.gram += np.einsum("tja,tjb->jab", phi, phi)
        self.rhs += np.einsum("tja,tj->ja", phi, y)
        self.yy += (y * y).sum(axis=0)
        residual = traj.effort - tau
        self.before += (residual * residual).sum(axis=0)
        self.positive += (qd > 0).sum(axis=0)
        self.negative += (qd < 0).sum(axis=0)
        self.samples += traj.n_samples

    def _followers(self, master_full_index):
        model = self.model
        idx = np.flatnonzero(model.mimic_master == master_full_index)
        k = model.mimic_multiplier[idx]
        return float((k * k * model.damping[idx]).sum()), float((np.abs(k) * model.friction[idx]).sum())

    def finish(self, summary=None) -> list[FrictionFitResult]:
        model = self.model
        results = []
        if self.samples == 0:
            raise InputError(self.source, None, "--fit-friction: no samples")
        for j, full in enumerate(model.independent):
            name = model.joint_names[full]
            moved = self.positive[j] + self.negative[j] > 0
            both = self.positive[j] > 0 and self.negative[j] > 0
            if both:
                terms, note = [0, 1, 2], None
            elif moved:
                terms, note = [0, 2], "Coulomb not identifiable: the joint moved in one direction only"
            else:
                terms, note = [2], "not identifiable: the joint did not move"
            if terms == [0, 1, 2] and not _well_posed(self.gram[j], terms):
                terms, note = [0, 2], "Coulomb not separable from viscous friction in this motion (too few speeds)"
            if terms == [0, 2] and not _well_posed(self.gram[j], terms):
                terms, note = [2], "not identifiable: the joint moved at one speed only"
            A = self.gram[j][np.ix_(terms, terms)]
            b = self.rhs[j][terms]
            x = np.linalg.solve(A, b)
            coef = dict(zip(terms, x))
            rss = self.yy[j] - 2.0 * float(x @ b) + float(x @ A @ x)
            follower_damping, follower_friction = self._followers(full)
            damping = coef.get(0)
            friction = coef.get(1)
            results.append(FrictionFitResult(
                name=name,
                damping=None if damping is None else float(damping - follower_damping),
                friction=None if friction is None else float(friction - follower_friction),
                offset=float(coef[2]), model_damping=float(model.damping[full]),
                model_friction=float(model.friction[full]),
                rms_before=float(np.sqrt(self.before[j] / self.samples)),
                rms_after=float(np.sqrt(max(rss, 0.0) / self.samples)), samples=self.samples, note=note))
        self.results = results
        return results

    def to_toml(self, *, robot: str | None = None, trajectory: str | None = None) -> str:
        """The fit as a ``--params`` TOML file ([joint.NAME] damping, friction; the offset, which is no
        model parameter, as a comment)."""
        if self.results is None:
            raise RuntimeError("FrictionFit.finish() first")
        return friction_toml(self.results, self.model, robot=robot, trajectory=trajectory)


def _well_posed(gram, terms, tolerance=1e-10) -> bool:
    """Whether the normal equations of ``terms`` determine them: the smallest eigenvalue of the
    scale-normalised Gram matrix (a correlation-like matrix, eigenvalues in [0, len(terms)]) is
    not lost in rounding."""
    A = gram[np.ix_(terms, terms)]
    d = np.sqrt(np.diag(A))
    if np.any(d == 0):
        return False
    return bool(np.linalg.eigvalsh(A / np.outer(d, d))[0] > tolerance)


def friction_toml(results: Sequence[FrictionFitResult], model: RobotModel, *, robot=None, trajectory=None) -> str:
    lines = ["# Joint friction fitted by `rnecli torques --fit-friction` (linear least squares):",
             "#   measured effort − rigid-body τ = damping·q̇ + friction·sign(q̇) + offset",
             f"# robot: {robot or model.source or model.name}; trajectory: {trajectory or '?'}; "
             f"{results[0].samples if results else 0} samples",
             "# Feed it back with --params (merge these [joint.*] tables into an existing params file).", ""]
    for r in results:
        unit_b, unit_c = ("N·s/m", "N") if model.joint_kinds[model.joint_index(r.name)] == "prismatic" \
            else ("N·m·s/rad", "N·m")
        lines.append(f"[joint.{_toml_key(r.name)}]")
        if r.damping is not None:
            lines.append(f"damping = {r.damping!r}  # {unit_b}; model had {r.model_damping!r}")
        if r.friction is not None:
            lines.append(f"friction = {r.friction!r}  # {unit_c}; model had {r.model_friction!r}")
        lines.append(f"# offset = {r.offset!r} {unit_c} (not a model parameter: a sensor bias or an unmodelled "
                     f"constant load)")
        lines.append(f"# RMS residual {r.rms_before:.6g} {unit_c} with the model's friction, "
                     f"{r.rms_after:.6g} {unit_c} with the fit")
        if r.note:
            lines.append(f"# {r.note}")
        lines.append("")
    return "\n".join(lines)


def _toml_key(name: str) -> str:
    import re
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else json.dumps(name)


# ----- progress ----------------------------------------------------------------------------------


def estimate_rows(path) -> int | None:
    """Rough number of data rows of a CSV file, from its size and the length of its first lines."""
    path = Path(str(path))
    if path.suffix.lower() != ".csv" or not path.is_file():
        return None
    size = path.stat().st_size
    with open(path, "rb") as handle:
        head = handle.read(1 << 16)
    lines = head.split(b"\n")
    header = len(lines[0]) + 1
    body = lines[1:-1] if len(lines) > 2 else lines[1:]
    if not body:
        return None
    per_row = sum(len(line) + 1 for line in body) / len(body)
    return max(1, int(round((size - header) / per_row)))


class ProgressObserver:
    """A progress bar on standard error (click's), advanced by the samples of every chunk."""

    def __init__(self, total_samples: int, *, label: str = "rnecli torques", file=None):
        import sys

        import click

        self._bar = click.progressbar(length=int(total_samples), label=label, file=file or sys.stderr,
                                      show_pos=False, show_percent=True, show_eta=True)
        self._bar.__enter__()
        self._done = 0
        self._total = int(total_samples)
        self._closed = False

    def on_chunk(self, chunk) -> None:
        n = chunk.trajectory.n_samples
        step = max(0, min(n, self._total - self._done))  # the total is an estimate: never overshoot
        self._done += step
        if step:
            self._bar.update(step)

    def finish(self, summary=None) -> None:
        """The run is complete: fill the bar (the total was an estimate) and close it."""
        if not self._closed and self._total > self._done:
            self._bar.update(self._total - self._done)
            self._done = self._total
        self.close()

    def close(self) -> None:
        """Close the bar where it stands (also after a failed run)."""
        if not self._closed:
            self._closed = True
            self._bar.__exit__(None, None, None)
