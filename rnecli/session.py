"""What a torque run observes besides its result file, as a library: the analysis report, the
friction fit, the progress bar, and the hint that a trajectory in degrees was read as radians.

``rnecli torques`` and ``rnecli batch`` attach these to :func:`rnecli.run.run_torques` the same
way, so that a batch computes exactly what ``torques`` would, file by file; a library user gets
the same report with the same few calls::

    analysis = TorqueAnalysis(model, options, AnalysisOptions(components=True), trajectory="log.csv")
    summary = run_torques("arm.urdf", "log.csv", "out.csv", options, model=model,
                          extra_series=analysis.extra_series, observers=analysis.observers)
    report = analysis.report()  # rnecli.analysis.Report: peaks, limits, residuals

Units are the run's: SI and radians (the degrees hint looks at positions after any ``--degrees``
conversion, i.e. in radians).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from . import defaults
from .analysis import (FrictionFit, ProgressObserver, ReportAccumulator, component_series, estimate_samples,
                       residual_series)
from .analysis.noise import DerivativeNoise
from .io.atomic import AtomicOutput
from .provenance import base_name
from .streaming import column_max, column_min


@dataclass(frozen=True)
class AnalysisOptions:
    """What the analysis of a run computes: the torque components as extra output series
    (``gravity/``, ``inertial/``, ``coriolis/``, ``friction/``, ``external/``), and the fraction of each
    effort and velocity limit that counts as exceeded (0.9: |τ| > 90 % of the limit)."""

    components: bool = False
    effort_margin: float = defaults.EFFORT_MARGIN
    velocity_margin: float = defaults.VELOCITY_MARGIN


def analysis_hooks(model, settings: AnalysisOptions = AnalysisOptions()):
    """``(extra_series, report_accumulator)`` for ``run_torques``: the residual series (written when
    the input has measured effort), the components if asked, and the report's accumulator."""
    extra = [*(component_series() if settings.components else []), residual_series()]
    report = ReportAccumulator(model, effort_margin=settings.effort_margin, velocity_margin=settings.velocity_margin)
    return extra, report


class TorqueAnalysis:
    """The analysis of one torque run: report, friction fit (``fit_friction``), progress bar
    (``progress``, on standard error; sized by an estimate of the trajectory's samples, from a CSV
    file's size or an MCAP file's message counts (``topics``: the MCAP topics read), or ``total``
    when the caller knows it; without either it shows samples and rate only).

    Pass :attr:`extra_series` and :attr:`observers` to ``run_torques``; afterwards :meth:`report` is
    the run's report and :meth:`write` writes it and the fit. :meth:`close` ends the progress bar
    (also after a failed run)."""

    def __init__(self, model, options, settings: AnalysisOptions = AnalysisOptions(), *, trajectory,
                 fit_friction: bool = False, progress: bool = False, topics=(), total: int | None = None):
        self.extra_series, self.accumulator = analysis_hooks(model, settings)
        self.fit = FrictionFit(model, options, source=trajectory) if fit_friction else None
        # Noise of q̈ derived from positions: a warning in the summary when it matters (analysis.noise).
        self.noise = DerivativeNoise(model, options, source=trajectory)
        self.progress = None
        if progress:
            # total 0: the caller knows no estimate holds (e.g. a time window of the file)
            self.progress = ProgressObserver(total if total is not None else
                                             estimate_samples(trajectory, tuple(topics)))
        self.observers = [o for o in (self.accumulator, self.fit, self.progress, self.noise) if o is not None]

    def close(self) -> None:
        if self.progress is not None:
            self.progress.close()

    def report(self):
        """The run's :class:`~rnecli.analysis.Report` (with the friction fit, when one was made)."""
        report = self.accumulator.report
        if self.fit is not None:
            report.friction_fit = self.fit.results
        return report

    def write(self, *, report_path=None, fit_path=None, robot=None, trajectory=None) -> None:
        """Write the fit as a ``--params`` TOML file to ``fit_path`` and the report as JSON to
        ``report_path`` (atomically; ``-``: standard output). ``robot``/``trajectory`` name the
        files in the fit's header."""
        if self.fit is not None and fit_path:
            write_text(fit_path, self.fit.to_toml(robot=base_name(robot), trajectory=base_name(trajectory)))
        if report_path:
            write_text(report_path, self.report().to_json() + "\n")


def write_text(path, text: str) -> None:
    """``text`` to the file ``path``, atomically (nothing is left on failure); ``-``: standard output."""
    if str(path) == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    with AtomicOutput(path) as handle:
        handle.write(text.encode())


class DegreesHint:
    """Run observer: the largest |q| of each revolute (not continuous) joint, to catch a file in
    degrees read as radians — a full turn or more is not a revolute joint's range."""

    def __init__(self, model, report=None):
        """``report``: the run's :class:`~rnecli.analysis.accumulate.ReportAccumulator`, if it has one,
        whose position peaks are read at the end instead of a second pass over every chunk's q."""
        kinds = [model.joint_kinds[i] for i in model.independent]
        self.names = model.independent_names
        self.revolute = np.array([k == "revolute" for k in kinds], dtype=bool)
        self._peak = np.zeros(len(kinds))
        self._report = report

    @property
    def peak(self) -> np.ndarray:
        """The largest |q| of each joint so far (0 before any sample), rad."""
        if self._report is None:
            return self._peak
        # The report's peaks of q and of −q: max |q| = max(max q, −min q), as on_chunk computes it.
        return np.maximum(self._peak, np.maximum(self._report.max_q.value, self._report.min_q.value))

    def on_chunk(self, chunk) -> None:
        if self._report is None and self.revolute.any():
            # max |q| as max(max q, −min q): the same value, without an |q| copy of the chunk.
            q = chunk.trajectory.position
            self._peak = np.maximum(self._peak, np.maximum(column_max(q), -column_min(q)))

    def finish(self, summary) -> None:
        pass

    def message(self) -> str | None:
        """One line naming the joints beyond a full turn, or None."""
        over = [f"'{n}' {p:.4g} rad" for n, p, r in zip(self.names, self.peak, self.revolute)
                if r and p > 2 * math.pi]
        if over:
            return (f"revolute joints beyond a full turn (|q| > 2π rad): {', '.join(over)}; "
                    "if the file is in degrees, use --degrees")
        return None
