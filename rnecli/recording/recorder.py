"""The run observer that records a torque run for Rerun: result chunks in, columns of the recording out.

:class:`RerunRecorder` is a run observer (see :class:`rnecli.run.ChunkObserver`): ``run_torques``
hands it every result chunk as it is computed (``on_chunk``), then the run summary (``finish``), so
a recording streams in bounded memory like the rest of the pipeline. Everything is on one ``time``
timeline (s, relative to the trajectory's own clock).

Per-joint scalar series, named like the CSV output's columns: ``/position/<joint>``,
``/velocity/<joint>``, ``/acceleration/<joint>``, ``/effort/<joint>`` (computed), and when the input
had measured efforts ``/measured_effort/<joint>`` and ``/residual/<joint>`` (measured − computed);
``/friction/<joint>`` (the friction part of the effort) when friction is on;
``/effort_limit/<joint>/upper`` and ``/lower`` (±limit, a constant series) when the joint has a finite
limit, and ``/effort_percent/<joint>`` (100·τ/limit) for those joints. Every ``decimate``-th sample
is logged (1 = all). The robot (:mod:`.scene`) is drawn at most
``max_rate`` times per second of trajectory time; the layout is :mod:`.layout`'s, the ``/summary``
document :mod:`.summary`'s.

The file is written atomically (:class:`rnecli.io.atomic.AtomicPath`): rerun writes a temporary file
beside the target, moved into place by ``finish``; ``abort`` (or leaving a ``with`` block by an
exception) removes it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from ..defaults import RERUN_DECIMATE, RERUN_MAX_RATE
from ..dynamics import joint_friction
from ..io.atomic import AtomicPath
from ..model import RobotModel
from ..pipeline import TorqueChunk, TorqueOptions
from ..provenance import run_info
from ..streaming import Peak
from .layout import blueprint, effort_range, limit_shown
from .scene import RobotScene
from .sdk import first_line, time_index
from .summary import RecordingContents, summary_markdown
from .viewer import ViewerUnavailableError, spawn_viewer, viewer_problem

LARGE_FILE_BYTES = 1_000_000_000  # above this, the report suggests --rerun-decimate
#: Legend names are the joint's name, qualified where one plot shows several series of a joint.
SERIES_QUALIFIER = {"effort": " computed", "measured_effort": " measured", "residual": " residual",
                    "friction": " friction", "effort_percent": " % of limit"}


def _warn_stderr(message: str) -> None:
    from .. import console

    console.warn(message)  # the one channel: not under --quiet, never on the progress line


def time_buckets(time: np.ndarray, t0: float, rate: float) -> np.ndarray:
    """Index of the 1/rate-long time slot of each sample, counted from ``t0`` (int64)."""
    return np.floor((np.asarray(time) - t0) * rate + 1e-9).astype(np.int64)


class RerunRecorder:
    """A Rerun recording of a torque run (see :mod:`rnecli.recording` for what it holds).

    ``model``: the robot as computed; ``robot_path``: its file (a ``.urdf`` is drawn from its visual
    geometry). ``path``: the ``.rrd`` file to write (or ``None``); ``spawn``: also stream to a newly
    started viewer (raises :class:`ViewerUnavailableError` when none can start). ``options``: the
    run's torque options (gravity, friction, external wrenches are needed for the friction series
    and the reaction wrenches). ``max_rate`` (Hz of trajectory time): geometry frames at most this
    often; ``decimate``: log every N-th sample of the scalar series. ``warn`` receives warnings.

    Use as a context manager around the run so that a failed run leaves no partial file::

        with RerunRecorder(model, "arm.urdf", path="arm.rrd") as recorder:
            run_torques("arm.urdf", "motion.csv", "out.csv", options, model=model, observers=[recorder])
    """

    def __init__(self, model: RobotModel, robot_path, *, path=None, spawn: bool = False,
                 options: TorqueOptions = TorqueOptions(), wrenches: bool = False,
                 max_rate: float = RERUN_MAX_RATE, decimate: int = RERUN_DECIMATE,
                 warn: Callable[[str], None] = _warn_stderr, application_id: str = "rnecli"):
        if path is None and not spawn:
            raise ValueError("RerunRecorder: give a path, spawn=True, or both")
        if not (max_rate > 0 and math.isfinite(max_rate)):
            raise ValueError(f"RerunRecorder: max_rate must be a positive number of Hz, got {max_rate}")
        if int(decimate) < 1:
            raise ValueError(f"RerunRecorder: decimate must be ≥ 1, got {decimate}")
        if spawn:
            problem = viewer_problem()
            if problem:
                raise ViewerUnavailableError(f"cannot start the Rerun viewer: {problem}; "
                                             "write a file with --rerun FILE.rrd and open it where a "
                                             "display is available (rerun FILE.rrd)")
        from ..resources import RERUN_NEED, require_room

        require_room(RERUN_NEED, "the Rerun SDK", path if path is not None else "the Rerun viewer")
        from .. import console

        console.before_rerun_import()
        import rerun as rr  # heavy: only when a recording is asked for

        self._rr = rr
        self.model = model
        self.robot_path = Path(str(robot_path))
        self.path = None if path is None else Path(str(path))
        self.options = options
        self.wrenches = wrenches
        self.max_rate = float(max_rate)
        self.decimate = int(decimate)
        self.warn = warn
        self.geometry_frames = 0
        self.series_samples = 0
        self._samples_seen = 0
        self._t0: float | None = None
        self._last_bucket = -1
        self._measured = False
        self._closed = False
        self._independent_names = model.independent_names
        self._independent_entities = [rr.escape_entity_path_part(n) for n in model.independent_names]
        self._series_named: set[str] = set()
        self._spawn = spawn
        # Per joint, the smallest and largest effort-plot value logged (computed, measured, friction):
        # the layout sent at the end sets each plot's y-range from them.
        self._low = np.full(model.dof, np.inf)
        self._high = np.full(model.dof, -np.inf)
        self._peak = np.zeros(model.dof)

        self.rec = rr.RecordingStream(application_id)
        self.scene = RobotScene(rr, self.rec, model, self.robot_path, options, wrenches=wrenches, warn=warn)
        self._output: AtomicPath | None = None
        sinks: list = []
        if self.path is not None:
            self._output = AtomicPath(self.path)
            sinks.append(rr.FileSink(str(self._output.path)))
        try:
            if spawn:
                sinks.append(spawn_viewer(rr, self.rec))
            self.rec.set_sinks(*sinks)
            self.scene.log_static()
        except BaseException:
            self.abort()
            raise

    @property
    def geometry(self) -> str:
        """How the robot is drawn: ``"urdf"`` (its visuals) or ``"generated"`` (link lines)."""
        return self.scene.geometry

    # ----- context manager: no partial file on error -----------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None or not self._closed:
            self.abort()
        return False

    def abort(self) -> None:
        """Stop recording and remove the temporary file (nothing is left at ``path``)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.rec.disconnect()
        finally:
            if self._output is not None:
                self._output.discard()

    # ----- streaming ----------------------------------------------------------------------------
    def on_chunk(self, chunk: TorqueChunk) -> None:
        trajectory = chunk.trajectory
        time = np.asarray(trajectory.time, dtype=np.float64)
        T = time.shape[0]
        if T == 0:
            return
        if self._t0 is None:
            self._t0 = float(time[0])
            self._measured = trajectory.effort is not None
            if self._spawn:  # a live viewer gets a layout now; the final one (data ranges) at the end
                self.rec.send_blueprint(blueprint(self._independent_entities, measured=self._measured,
                                                  friction=self.options.friction),
                                        make_active=True, make_default=True)
        # Scalar series: every decimate-th sample of the whole run.
        index = self._samples_seen + np.arange(T)
        keep = np.flatnonzero(index % self.decimate == 0)
        self._samples_seen += T
        if keep.size:
            self._log_series(chunk, keep)
            self.series_samples += int(keep.size)
        # Geometry: the first sample of each 1/max_rate slot of trajectory time.
        buckets = time_buckets(time, self._t0, self.max_rate)
        fresh = np.flatnonzero((buckets > self._last_bucket)
                               & np.concatenate([[True], buckets[1:] != buckets[:-1]]))
        if fresh.size:
            self._last_bucket = int(buckets[fresh[-1]])
            self.scene.log_poses(chunk, fresh)
            self.geometry_frames += int(fresh.size)

    def _send_scalars(self, entity: str, label: str, t: np.ndarray, values: np.ndarray) -> None:
        rr = self._rr
        if entity not in self._series_named:  # the legend name, once per series
            self._series_named.add(entity)
            self.rec.log(entity, rr.SeriesLines(names=label), static=True)
        self.rec.send_columns(entity, indexes=time_index(rr, t),
                              columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=np.float64)))

    def _log_series(self, chunk: TorqueChunk, keep: np.ndarray) -> None:
        model = self.model
        trajectory = chunk.trajectory
        t = trajectory.time[keep]
        series = {"position": trajectory.position, "velocity": trajectory.velocity,
                  "acceleration": trajectory.acceleration, "effort": chunk.result.tau}
        if trajectory.effort is not None:
            self._measured = True
            series["measured_effort"] = trajectory.effort
            series["residual"] = trajectory.effort - chunk.result.tau
        if self.options.friction and trajectory.velocity is not None:
            series["friction"] = joint_friction(model, trajectory.velocity[keep],
                                                self.options.coulomb_velocity)
        limits = model.effort_limit[model.independent]
        if np.isfinite(limits).any():  # effort as a share of its limit: every joint on one scale
            with np.errstate(divide="ignore", invalid="ignore"):
                series["effort_percent"] = np.where(np.isfinite(limits), 100.0 * chunk.result.tau / limits, np.nan)
        for quantity, values in series.items():
            if values is None:
                continue
            if quantity != "friction":
                values = values[keep]
            if quantity in ("effort", "measured_effort", "friction"):
                with np.errstate(invalid="ignore"):
                    self._low = np.fmin(self._low, np.nanmin(values, axis=0, initial=np.inf))
                    self._high = np.fmax(self._high, np.nanmax(values, axis=0, initial=-np.inf))
                if quantity == "effort":
                    self._peak = np.maximum(self._peak, np.abs(values).max(axis=0))
            qualifier = SERIES_QUALIFIER.get(quantity, "")
            for k, (name, joint) in enumerate(zip(self._independent_names, self._independent_entities)):
                if quantity == "effort_percent" and not math.isfinite(limits[k]):
                    continue
                self._send_scalars(f"/{quantity}/{joint}", name + qualifier, t, values[:, k])
        # Effort limits as constant series: a point at each end of every chunk's logged span.
        ends = t[[0, -1]] if t.size > 1 else t
        for k, (name, joint) in enumerate(zip(self._independent_names, self._independent_entities)):
            if math.isfinite(limits[k]):
                for side, sign in (("upper", 1.0), ("lower", -1.0)):
                    self._send_scalars(f"/effort_limit/{joint}/{side}", f"{name} {side} limit", ends,
                                       np.full(ends.shape, sign * limits[k]))

    # ----- the end --------------------------------------------------------------------------------
    def contents(self) -> RecordingContents:
        """What the recording holds so far (for its summary)."""
        return RecordingContents(
            geometry=self.scene.geometry, poses=self.geometry_frames, max_rate=self.max_rate,
            series_samples=self.series_samples, decimate=self.decimate, measured=self._measured,
            wrench_scales=(self.scene.force_scale, self.scene.moment_scale) if self.wrenches else None)

    def layout(self):
        """The default layout from what was logged: per joint the y-range of the data, and the
        ±limit only when the data come near it (:mod:`.layout`)."""
        model = self.model
        limits = model.effort_limit[model.independent]
        shown = [limit_shown(float(p), float(lim)) for p, lim in zip(self._peak, limits)]
        ranges = [effort_range(float(lo), float(hi), float(lim) if show else None)
                  if np.isfinite(lo) and np.isfinite(hi) else None
                  for lo, hi, lim, show in zip(self._low, self._high, limits, shown)]
        return blueprint(self._independent_entities, measured=self._measured, friction=self.options.friction,
                         ranges=ranges, limits=shown, percent=bool(np.isfinite(limits).any()))

    def finish(self, summary) -> None:
        """Write the summary document, close the recording and move the file into place."""
        rr = self._rr
        self.rec.send_blueprint(self.layout(), make_active=True, make_default=True)
        text = summary_markdown(self.model, self.robot_path, summary, self.contents())
        self.rec.log("/summary", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
        try:
            self.rec.flush()
        except RuntimeError as error:  # the viewer went away (a file sink alone does not fail here)
            self.abort()
            raise ViewerUnavailableError(f"the Rerun viewer did not take the recording: {first_line(error)}"
                                         ) from None
        self.rec.disconnect()
        self._closed = True
        if self._output is not None:
            self._output.commit()

    def record(self, chunk: TorqueChunk, *, trajectory_name: str, derivatives: str = "given in the input",
               elapsed: float = 0.0) -> None:
        """Record one in-memory result (e.g. a retimed trajectory and its torques) and finish:
        for commands that do not stream through ``run_torques``."""
        from ..run import RunSummary  # run imports the readers and writers: only for this

        self.on_chunk(chunk)
        model, options = self.model, self.options
        time = chunk.trajectory.time
        peak = Peak(model.dof)
        peak.update(np.abs(chunk.result.tau), time)
        info = run_info(self.robot_path, str(trajectory_name), options, derivatives)
        self.finish(RunSummary(output=str(self.path), samples=int(time.size), duration=float(time[-1] - time[0]),
                               joint_names=model.independent_names, peak_abs_effort=peak.value,
                               peak_time=peak.time, info=info, elapsed=elapsed))

    def description(self) -> str:
        """One line for the command's report on stderr."""
        size = self.path.stat().st_size if self.path is not None and self.path.is_file() else None
        where = (f"wrote {self.path} ({size / 1e6:.3g} MB)" if size is not None else
                 f"wrote {self.path}" if self.path is not None else "streamed to the viewer")
        hint = ("; a smaller file: --rerun-decimate N" if size is not None and size > LARGE_FILE_BYTES
                and self.decimate == 1 else "")
        return (f"rerun: {where}: {self.geometry_frames} robot poses, {self.series_samples} samples per series"
                + (f"; open it with: rerun {self.path}" if self.path is not None else "") + hint)
