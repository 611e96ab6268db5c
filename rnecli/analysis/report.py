"""The run report: its dataclasses, the versioned JSON form, and the text and Markdown tables.

:class:`Report` is what :class:`~rnecli.analysis.accumulate.ReportAccumulator` builds (the
definitions of every figure are in that module's docstring); ``to_dict()`` follows the JSON schema
:data:`SCHEMA` (``rnecli/report.schema.json``, :data:`SCHEMA_FILE`). Units: τ in N·m (revolute) or
N (prismatic), q in rad or m, q̇ in rad/s or m/s, times in s, power in W, work in J. In JSON, a
non-finite figure (no limit, no data) is ``null``.
"""

from __future__ import annotations

import json
import math
import unicodedata
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .. import __version__

SCHEMA = "rnecli.report/1"
# The schema stays at the package root, where the README links it.
SCHEMA_FILE = Path(__file__).parent.parent / "report.schema.json"


def finite_or_none(value):
    """A float for JSON: non-finite values (no limit, no data) become None (null)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


@dataclass
class JointReport:
    """One joint's figures (defined in :mod:`rnecli.analysis.accumulate`). Units: ``effort_unit``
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
    provenance: dict | None = None  # what the result was computed from (the output's metadata record)
    #: a floating base's wrench peaks (see the schema's ``base_wrench``), None for a fixed base
    base_wrench: dict | None = None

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
                return finite_or_none(obj)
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
        if self.provenance is not None:
            out["provenance"] = self.provenance
        if self.base_wrench is not None:
            out["base_wrench"] = body["base_wrench"]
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

    def _base_line(self) -> str:
        b = self.base_wrench or {}

        def peaks(values, times, unit):
            return ", ".join(f"{axis} {_g(v)} {unit} at {_g(t)} s" for axis, v, t in zip("xyz", values, times))
        force = peaks(b["peak_abs_force_N"], b["peak_force_time_s"], "N")
        moment = peaks(b["peak_abs_moment_Nm"], b["peak_moment_time_s"], "N·m")
        return f"base wrench peaks ({b.get('frame', '')} frame): |force| {force}; |moment| {moment}"

    def format_text(self, width: int | None = None) -> str:
        """The report as text tables. ``width``: the terminal's columns; the main table then
        keeps the columns that fit, most telling first (:data:`COLUMN_PRIORITY`), and says which
        it left out, or stacks each joint's figures when not even three fit. None: every column."""
        header, rows = self._rows()
        lines = [*_wrap(self._run_line(), width), *fit_table(header, rows, width, COLUMN_PRIORITY),
                 *(wrapped for line in self._violation_lines() for wrapped in _wrap(line, width))]
        if self.base_wrench is not None:
            lines += _wrap(self._base_line(), width)
        if self.residuals:
            lines.append("residuals (measured − computed effort):")
            residual_header, residual_rows = self._residual_rows()
            lines += fit_table(residual_header, residual_rows, width)
        if self.friction_fit:
            lines.append("friction fit (measured − rigid-body τ = damping·q̇ + friction·sign q̇ + offset):")
            fit_header, fit_rows = _fit_rows(self.friction_fit)
            lines += fit_table(fit_header, fit_rows, width)
        return "\n".join(lines)

    def format_markdown(self) -> str:
        header, rows = self._rows()
        lines = [self._run_line(), "", *_markdown_table(header, rows), ""]
        lines += [f"- {line.strip()}" if k else line for k, line in enumerate(self._violation_lines())]
        if self.base_wrench is not None:
            lines += ["", self._base_line()]
        if self.residuals:
            lines += ["", "Residuals (measured − computed effort):", "", *_markdown_table(*self._residual_rows())]
        if self.friction_fit:
            lines += ["", "Friction fit:", "", *_markdown_table(*_fit_rows(self.friction_fit))]
        return "\n".join(lines)

    def format(self, kind: str, width: int | None = None) -> str:
        """The report as ``text`` (fitted to ``width`` columns, see :meth:`format_text`), ``markdown``
        or ``json`` (both always whole)."""
        if kind == "text":
            return self.format_text(width)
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


#: the main table's columns in the order they are kept when the terminal is narrow (by index into
#: :meth:`Report._rows`' header): the joint, its peak torque and its share of the limit first.
COLUMN_PRIORITY = (0, 1, 4, 5, 7, 2, 3, 8, 6, 9, 10, 11)


def display_width(text: str) -> int:
    """Columns ``text`` takes on a terminal: combining marks (the dot of q̇) and zero-width
    formatting characters take none, East Asian wide and full-width characters two."""
    width = 0
    for char in str(text):
        if unicodedata.combining(char) or unicodedata.category(char) in ("Mn", "Me", "Cf"):
            continue
        width += 2 if unicodedata.east_asian_width(char) in ("W", "F") else 1
    return width


def _pad(text: str, width: int, left: bool) -> str:
    fill = " " * max(0, width - display_width(text))
    return text + fill if left else fill + text


def _wrap(text: str, width: int | None) -> list[str]:
    """``text`` as lines of at most ``width`` columns (None: one line), continued lines indented."""
    if width is None or display_width(text) <= width:
        return [text]
    import textwrap

    return textwrap.wrap(text, width=max(20, width), subsequent_indent="  ", break_on_hyphens=False)


def _text_table(header, rows):
    widths = [max(display_width(str(c)) for c in column) for column in zip(header, *rows)]

    def line(cells):
        return "  ".join(_pad(str(c), w, k == 0) for k, (c, w) in enumerate(zip(cells, widths))).rstrip()
    return [line(header), "  ".join("-" * w for w in widths), *(line(r) for r in rows)]


def fit_table(header, rows, width: int | None, priority=None) -> list[str]:
    """A text table in at most ``width`` display columns (None: no limit): the columns of
    ``priority`` (indices, most wanted first; default left to right) that fit, in their original
    order, with a line naming those left out; when fewer than three fit, each row stacked as
    ``header: value`` lines under its first cell."""
    table = _text_table(header, rows)
    if width is None or max(display_width(line) for line in table) <= width:
        return table
    order = list(priority) if priority is not None else list(range(len(header)))
    widths = [max(display_width(str(c)) for c in column) for column in zip(header, *rows)]
    kept: list[int] = []
    for k in order:
        trial = sorted([*kept, k])
        if sum(widths[i] for i in trial) + 2 * (len(trial) - 1) > width:
            break
        kept = trial
    if len(kept) >= 3:
        dropped = [header[i] for i in range(len(header)) if i not in kept]
        note = f"(not shown for the terminal's width: {', '.join(dropped)}; --table-format markdown shows all)"
        return [*_text_table([header[i] for i in kept], [[r[i] for i in kept] for r in rows]),
                *_wrap(note, width)]
    label = max(display_width(h) for h in header[1:])
    out = []
    for row in rows:
        out.append(str(row[0]))
        out += [f"  {_pad(h, label, True)}  {c}" for h, c in zip(header[1:], row[1:])]
    return out


def _markdown_table(header, rows):
    def cell(value):
        return str(value).replace("|", "\\|")  # a literal bar would end the cell
    header = [cell(h) for h in header]
    rows = [[cell(c) for c in r] for r in rows]
    rule = "|" + "|".join("---" if k == 0 else "---:" for k in range(len(header))) + "|"  # numbers right-aligned
    out = ["| " + " | ".join(header) + " |", rule]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out
