"""Pictures of a run without the Rerun viewer: ``--plot FILE.png|.svg|.html``.

Per independent joint, one row of two plots over time (s):

* torque: computed τ (N·m, N for a sliding joint), measured effort and the residual (measured −
  computed) when the input has them, the ±effort limit and the ±margin × limit (``--effort-margin``)
  — drawn only when they are within reach of the data, else named in the title with the peak's
  share of them, so that the data set the y-range, not a limit 10× above it;
* velocity: q̇ (rad/s or m/s) with its ±limit (the same rule).

Samples beyond margin × limit are marked (red triangles, SVG group ids ``violations-…``).
The HTML form is one self-contained file (the picture as a base64 PNG, the summary table inline,
no external reference): fit for a CI artifact.

Bounded memory on any log length: :class:`Envelope` keeps at most ``2 × bins`` (min, max) pairs
per series — the envelope per pixel column that a plot of a million samples shows anyway. Short
runs (≤ ``bins`` samples) keep every sample and draw plain lines.

matplotlib is imported only in :meth:`RunPlot.write` (through its object API, ``Figure``: no
pyplot, no global backend switch, so a library user's interactive backend is left alone).
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..streaming import Peak

PLOT_FORMATS = (".png", ".svg", ".html")
#: Envelope bins per series (about the plot's width in pixels at the default size).
BINS = 1000
#: At most about this many violation marks per plot.
MAX_MARKS = 150

# Colours: one per role, told apart by hue, lightness and line style (computed solid and dark,
# measured dashed orange, residual thin purple; limits grey, margins dotted red).
COMPUTED = "#1f4e9c"
MEASURED = "#e07b00"
RESIDUAL = "#7b3fa0"
LIMIT = "#555555"
MARGIN = "#c62828"
VELOCITY = "#2a7f62"


def plot_format(path) -> str:
    """The picture's format from ``path``'s extension (``.png``, ``.svg`` or ``.html``); anything
    else is :class:`InputError` naming the option."""
    suffix = Path(str(path)).suffix.lower()
    if suffix not in PLOT_FORMATS:
        raise InputError(None, "--plot", f"expected a file name ending in {', '.join(PLOT_FORMATS)}, got '{path}'")
    return suffix


class Envelope:
    """The (min, max) of a (T, n) series per time bin, over a stream of chunks, in O(bins · n) memory.

    The first ``bins`` samples are kept as they are. Past that, samples fall into bins of equal
    width starting at the first sample's time; when a sample falls beyond the last bin, pairs of
    bins are merged (the width doubles), so there are always between ``bins/2`` and ``bins`` bins
    over the time seen. NaN values (a joint without measured effort) are ignored.
    """

    def __init__(self, n: int, bins: int = BINS):
        self.n, self.bins = n, int(bins)
        self._raw_t: list[np.ndarray] = []
        self._raw_v: list[np.ndarray] = []
        self._raw_count = 0
        self.t0: float | None = None
        self.width = 0.0
        self.lo: np.ndarray | None = None  # (2·bins, n) once binned
        self.hi: np.ndarray | None = None
        self.used = 0  # bins in use

    @property
    def binned(self) -> bool:
        return self.lo is not None

    def update(self, time: np.ndarray, values: np.ndarray) -> None:
        time = np.asarray(time, float)
        values = np.asarray(values, float).reshape(time.shape[0], self.n)
        if time.shape[0] == 0:
            return
        if self.t0 is None:
            self.t0 = float(time[0])
        if not self.binned:
            self._raw_t.append(time)
            self._raw_v.append(values)
            self._raw_count += time.shape[0]
            if self._raw_count <= self.bins:
                return
            # Too many to keep: from now on, bins. Start at a width that fills half of them.
            time, values = np.concatenate(self._raw_t), np.concatenate(self._raw_v)
            self._raw_t, self._raw_v = [], []
            span = max(float(time[-1]) - self.t0, np.finfo(float).tiny)
            self.width = 2.0 * span / self.bins
            self.lo = np.full((2 * self.bins, self.n), np.inf)
            self.hi = np.full((2 * self.bins, self.n), -np.inf)
        self._add(time, values)

    def _add(self, time: np.ndarray, values: np.ndarray) -> None:
        assert self.lo is not None and self.hi is not None and self.t0 is not None
        k = np.floor((time - self.t0) / self.width).astype(np.int64)
        while k[-1] >= self.bins:  # times are increasing: the last sample is the furthest
            self._merge()
            k = np.floor((time - self.t0) / self.width).astype(np.int64)
        k = np.clip(k, 0, self.bins - 1)
        # Times are sorted, so each bin's samples are one run: reduce each run, then fold it in.
        starts = np.concatenate([[0], np.flatnonzero(np.diff(k)) + 1])
        bins = k[starts]
        # fmin/fmax ignore NaN (a joint without measured effort); an all-NaN run stays ±inf = empty.
        lo = np.fmin.reduceat(values, starts, axis=0)
        hi = np.fmax.reduceat(values, starts, axis=0)
        self.lo[bins] = np.fmin(self.lo[bins], lo)
        self.hi[bins] = np.fmax(self.hi[bins], hi)
        self.used = max(self.used, int(bins[-1]) + 1)

    def _merge(self) -> None:
        assert self.lo is not None and self.hi is not None
        half = self.bins // 2
        lo, hi = self.lo[: 2 * half], self.hi[: 2 * half]
        self.lo[:half] = np.minimum(lo[0::2], lo[1::2])
        self.hi[:half] = np.maximum(hi[0::2], hi[1::2])
        self.lo[half:] = np.inf
        self.hi[half:] = -np.inf
        self.width *= 2.0
        self.used = (self.used + 1) // 2

    def series(self):
        """``(time, lo, hi)``: bin centres (s) and each bin's min and max (T', n); raw samples
        (lo = hi) while the stream was short. Empty bins (a gap in the log) are NaN."""
        if not self.binned:
            if not self._raw_t:
                return np.zeros(0), np.zeros((0, self.n)), np.zeros((0, self.n))
            t, v = np.concatenate(self._raw_t), np.concatenate(self._raw_v)
            return t, v, v
        assert self.lo is not None and self.hi is not None and self.t0 is not None
        used = slice(0, self.used)
        lo, hi = self.lo[used].copy(), self.hi[used].copy()
        lo[~np.isfinite(lo)] = np.nan
        hi[~np.isfinite(hi)] = np.nan
        return self.t0 + (np.arange(self.used) + 0.5) * self.width, lo, hi


class RunPlot:
    """A run observer (``on_chunk``/``finish``, as :func:`rnecli.run.run_torques` calls them) that
    collects what the picture shows; :meth:`write` draws it to a file.

    ``model``: the robot (limits, joint names and kinds); ``effort_margin``/``velocity_margin``:
    the fraction of each limit that counts as exceeded, as in the report."""

    def __init__(self, model, *, effort_margin: float = 1.0, velocity_margin: float = 1.0, title: str = "",
                 bins: int = BINS):
        independent = model.independent
        self.names: tuple[str, ...] = tuple(model.independent_names)
        n = len(self.names)
        self.prismatic = np.asarray(model.is_prismatic)[independent]
        self.effort_limit = np.asarray(model.effort_limit, float)[independent]
        self.velocity_limit = np.asarray(model.velocity_limit, float)[independent]
        self.effort_margin, self.velocity_margin = float(effort_margin), float(velocity_margin)
        self.title = title
        self.effort = Envelope(n, bins)
        self.velocity = Envelope(n, bins)
        self.measured: Envelope | None = None
        self.residual: Envelope | None = None
        self.peak_effort = Peak(n, value=0.0, time=0.0)
        self.peak_velocity = Peak(n, value=0.0, time=0.0)
        self.samples = 0
        self.time_span = (math.nan, math.nan)

    # ----- the observer ------------------------------------------------------------------------
    def on_chunk(self, chunk) -> None:
        t = chunk.trajectory.time
        tau = chunk.result.tau
        self.effort.update(t, tau)
        self.velocity.update(t, chunk.trajectory.velocity)
        self.peak_effort.update(np.abs(tau), t)
        self.peak_velocity.update(np.abs(chunk.trajectory.velocity), t)
        measured = chunk.trajectory.effort
        if measured is not None:
            if self.measured is None:
                self.measured, self.residual = Envelope(len(self.names), self.effort.bins), Envelope(
                    len(self.names), self.effort.bins)
            assert self.residual is not None
            self.measured.update(t, measured)
            self.residual.update(t, measured - tau)
        start = self.time_span[0] if self.samples else float(t[0])
        self.samples += t.shape[0]
        self.time_span = (start, float(t[-1]))

    def finish(self, summary) -> None:
        pass

    # ----- figures ------------------------------------------------------------------------------
    def units(self, j: int) -> tuple[str, str]:
        return ("N", "m/s") if self.prismatic[j] else ("N·m", "rad/s")

    def table(self):
        """``(header, rows)``: per joint the peak |τ| and its time, the effort limit and the peak's
        share of it, the same for |q̇|, and whether margin × limit was exceeded."""
        header = ["joint", "peak |τ|", "at s", "effort limit", "% of limit", "peak |q̇|", "at s",
                  "velocity limit", "% of limit", "exceeded"]
        rows = []
        for j, name in enumerate(self.names):
            tu, vu = self.units(j)
            e_lim, v_lim = self.effort_limit[j], self.velocity_limit[j]
            e_peak, v_peak = self.peak_effort.value[j], self.peak_velocity.value[j]
            over = []
            if math.isfinite(e_lim) and e_peak > self.effort_margin * e_lim:
                over.append("effort")
            if math.isfinite(v_lim) and v_peak > self.velocity_margin * v_lim:
                over.append("velocity")
            rows.append([name, f"{e_peak:.4g} {tu}", f"{self.peak_effort.time[j]:.4g}",
                         f"{e_lim:.4g} {tu}" if math.isfinite(e_lim) else "-",
                         f"{100 * e_peak / e_lim:.1f}" if math.isfinite(e_lim) and e_lim > 0 else "-",
                         f"{v_peak:.4g} {vu}", f"{self.peak_velocity.time[j]:.4g}",
                         f"{v_lim:.4g} {vu}" if math.isfinite(v_lim) else "-",
                         f"{100 * v_peak / v_lim:.1f}" if math.isfinite(v_lim) and v_lim > 0 else "-",
                         ", ".join(over) or "no"])
        return header, rows

    def figure(self):
        """The matplotlib ``Figure`` (object API, no pyplot)."""
        from matplotlib.figure import Figure

        n = len(self.names)
        figure = Figure(figsize=(12.0, 1.0 + 2.3 * n), dpi=100, layout="constrained")
        axes = figure.subplots(n, 2, squeeze=False, sharex=True, gridspec_kw={"width_ratios": [3, 2]})
        if self.title:
            figure.suptitle(self.title, fontsize=11)
        t_tau, lo_tau, hi_tau = self.effort.series()
        t_vel, lo_vel, hi_vel = self.velocity.series()
        for j, name in enumerate(self.names):
            tu, vu = self.units(j)
            ax = axes[j, 0]
            # Computed on top, measured under it, the residual lowest: overlapping curves stay readable.
            _band(ax, t_tau, lo_tau[:, j], hi_tau[:, j], COMPUTED, "computed τ", linewidth=1.4, zorder=3.0)
            if self.measured is not None and self.residual is not None:
                t_m, lo_m, hi_m = self.measured.series()
                _band(ax, t_m, lo_m[:, j], hi_m[:, j], MEASURED, "measured", linewidth=1.1, linestyle="--")
                t_r, lo_r, hi_r = self.residual.series()
                _band(ax, t_r, lo_r[:, j], hi_r[:, j], RESIDUAL, "residual (measured − computed)",
                      linewidth=0.8, zorder=1.0)
            note = _limits(ax, self.effort_limit[j], self.effort_margin, self.peak_effort.value[j], tu, "effort")
            _violations(ax, t_tau, lo_tau[:, j], hi_tau[:, j], self.effort_margin * self.effort_limit[j],
                        f"violations-effort-{name}")
            ax.set_title(f"{name}: torque{note}", fontsize=9, loc="left")
            ax.set_ylabel(tu)
            ax.grid(True, alpha=0.3)
            ax = axes[j, 1]
            _band(ax, t_vel, lo_vel[:, j], hi_vel[:, j], VELOCITY, "q̇", linewidth=1.2)
            note = _limits(ax, self.velocity_limit[j], self.velocity_margin, self.peak_velocity.value[j], vu,
                           "velocity")
            _violations(ax, t_vel, lo_vel[:, j], hi_vel[:, j], self.velocity_margin * self.velocity_limit[j],
                        f"violations-velocity-{name}")
            ax.set_title(f"velocity{note}", fontsize=9, loc="left")
            ax.set_ylabel(vu)
            ax.grid(True, alpha=0.3)
        # One legend for the whole figure, above the plots: it never covers a curve.
        handles: dict = {}
        for ax in axes.flat:
            for handle, label in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(label, handle)
        if handles:
            figure.legend(list(handles.values()), list(handles), loc="outside lower center",
                          ncols=min(len(handles), 6), fontsize=8, frameon=False)
        axes[-1, 0].set_xlabel("time (s)")
        axes[-1, 1].set_xlabel("time (s)")
        return figure

    def write(self, path, *, report=None, heading: str | None = None) -> None:
        """Draw to ``path`` (format from its extension, :data:`PLOT_FORMATS`), atomically.
        ``report``: a :class:`~rnecli.analysis.Report` whose violations the HTML lists (optional)."""
        from ..io.atomic import AtomicOutput

        kind = plot_format(path)
        figure = self.figure()
        buffer = io.BytesIO()
        if kind == ".svg":
            figure.savefig(buffer, format="svg", metadata={"Date": None})
        else:
            figure.savefig(buffer, format="png", metadata={"Software": None})
        data = buffer.getvalue()
        if kind == ".html":
            data = self.html(data, report=report, heading=heading).encode()
        with AtomicOutput(path) as handle:
            handle.write(data)

    def html(self, png: bytes, *, report=None, heading: str | None = None) -> str:
        """One self-contained page: the summary table, any violations, the picture (base64 PNG)."""
        header, rows = self.table()
        title = html.escape(heading or self.title or "rnecli run")
        cells = "".join(f"<th>{html.escape(h)}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows)
        violations = ""
        if report is not None and report.violations:
            from ..analysis import violation_line

            items = "".join(f"<li>{html.escape(violation_line(v).strip())}</li>" for v in report.violations)
            violations = f'<h2 class="fail">Limits exceeded: {len(report.violations)}</h2><ul>{items}</ul>'
        elif report is not None:
            violations = '<p class="pass">No limit exceeded.</p>'
        span = "" if not self.samples else (f"{self.samples} samples, t = {self.time_span[0]:.6g} … "
                                            f"{self.time_span[1]:.6g} s; effort margin {self.effort_margin:g}, "
                                            f"velocity margin {self.velocity_margin:g}")
        image = base64.b64encode(png).decode("ascii")
        return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; font-size: 0.9em; }}
th, td {{ border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }}
th:first-child, td:first-child {{ text-align: left; }}
.fail {{ color: #c62828; }} .pass {{ color: #2a7f62; }}
img {{ max-width: 100%; }}
</style></head>
<body>
<h1>{title}</h1>
<p>{html.escape(span)}</p>
<table><thead><tr>{cells}</tr></thead><tbody>{body}</tbody></table>
{violations}
<p><img alt="per-joint torque and velocity over time" src="data:image/png;base64,{image}"></p>
</body></html>
"""


# ----- drawing helpers -------------------------------------------------------------------------


def _band(ax, t, lo, hi, colour, label, *, linewidth=1.0, linestyle="-", zorder=2.0):
    """A series as a line (raw samples) or, once binned, its min–max envelope filled with the
    midline drawn (a band as wide as the spread within each pixel column)."""
    if t.size == 0 or not np.isfinite(lo).any():
        return
    if np.array_equal(lo, hi, equal_nan=True):
        ax.plot(t, lo, color=colour, linewidth=linewidth, linestyle=linestyle, label=label, zorder=zorder)
        return
    ax.fill_between(t, lo, hi, color=colour, alpha=0.35, linewidth=0, zorder=zorder)
    ax.plot(t, 0.5 * (lo + hi), color=colour, linewidth=linewidth * 0.6, linestyle=linestyle, label=label,
            zorder=zorder)


def _limits(ax, limit, margin, peak, unit, what) -> str:
    """Draw ±limit (and ±margin·limit when the margin is not 1) if the data come within reach of
    it (peak ≥ 40 % of the limit); otherwise leave the y-range to the data and return a title note
    naming the limit and the peak's share of it."""
    if not math.isfinite(limit) or limit <= 0:
        return f" (no {what} limit)"
    share = f"peak {100 * peak / limit:.1f} % of the ±{limit:.4g} {unit} limit"
    near_margin = margin != 1.0 and peak >= 0.4 * margin * limit
    if near_margin:
        for sign in (1, -1):
            ax.axhline(sign * margin * limit, color=MARGIN, linewidth=0.9, linestyle=":",
                       label=f"margin ×{margin:g}" if sign > 0 else None)
    if peak < 0.4 * limit:
        return f" — {share} (limit off scale)"
    for sign in (1, -1):
        ax.axhline(sign * limit, color=LIMIT, linewidth=1.0, linestyle="-", label="limit" if sign > 0 else None)
    return f" — {share}"


def _violations(ax, t, lo, hi, threshold, gid) -> None:
    """Red triangles where a sample (or a bin's extreme) is beyond ±threshold."""
    if not math.isfinite(threshold) or t.size == 0:
        return
    with np.errstate(invalid="ignore"):
        above, below = hi > threshold, lo < -threshold
    if not (above.any() or below.any()):
        return
    times, values = np.concatenate([t[above], t[below]]), np.concatenate([hi[above], lo[below]])
    step = max(1, times.size // MAX_MARKS)  # enough marks to see where, not one per sample
    (marks,) = ax.plot(times[::step], values[::step],
                       linestyle="none", marker="v", markersize=4, color=MARGIN, label="beyond margin × limit")
    marks.set_gid(gid)

