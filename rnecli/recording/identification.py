"""A Rerun recording of an identification (``rnecli identify --rerun FILE.rrd``): per joint, over time,
the measured effort, the torques of the robot file's model ("before") and of the identified one
("after"), and both residuals (measured − model), N·m or N.

Series: ``/measured_effort/<joint>``, ``/effort_before/<joint>``, ``/effort_after/<joint>``,
``/residual_before/<joint>``, ``/residual_after/<joint>``, on the ``time`` timeline of torque
recordings (:mod:`.sdk`), s; several logs follow one another on it (each starts where the previous
ended), ``/summary`` names them. Every ``decimate``-th sample is logged. The file is written
atomically (:class:`rnecli.io.atomic.AtomicPath`): nothing is left at the target if the run fails.
"""

from __future__ import annotations

import numpy as np

from .. import console
from ..io.atomic import AtomicPath
from ..model import RobotModel
from .sdk import time_index

#: legend qualifiers of the series, per joint
SERIES = {"measured_effort": "measured", "effort_before": "model before", "effort_after": "model after",
          "residual_before": "residual before", "residual_after": "residual after"}


class IdentificationRecording:
    """Streams (time, measured, before, after) blocks of one or more logs to ``path`` (an ``.rrd``)."""

    def __init__(self, model: RobotModel, path, *, decimate: int = 1, application_id: str = "rnecli"):
        from ..resources import RERUN_NEED, require_room

        require_room(RERUN_NEED, "the Rerun SDK", path)
        console.before_rerun_import()
        import rerun as rr  # heavy: only when a recording is asked for

        self._rr = rr
        self.names = model.independent_names
        self._entities = [rr.escape_entity_path_part(n) for n in self.names]
        self.decimate = max(1, int(decimate))
        self._output = AtomicPath(path)
        self.rec = rr.RecordingStream(application_id)
        self.rec.set_sinks(rr.FileSink(str(self._output.path)))
        for series, qualifier in SERIES.items():
            for name, entity in zip(self.names, self._entities):
                self.rec.log(f"/{series}/{entity}", rr.SeriesLines(names=f"{name} {qualifier}"), static=True)
        self._offset = 0.0  # where the current log starts on the timeline
        self._log_start: float | None = None
        self._log_end = 0.0
        self._seen = 0
        self.logs: list[tuple[str, float]] = []
        self.samples = 0
        self._closed = False

    def start_log(self, name: str) -> None:
        """The following blocks are those of log ``name`` (it starts where the previous one ended)."""
        if self._log_start is not None:
            self._offset = self._log_end
        self._log_start = None
        self._seen = 0
        self.logs.append((name, self._offset))

    def add(self, time: np.ndarray, measured: np.ndarray, before: np.ndarray, after: np.ndarray) -> None:
        """One block of samples: ``time`` (T,) s of the log's clock, the others (T, dof)."""
        if time.size == 0:
            return
        if self._log_start is None:
            self._log_start = float(time[0])
        keep = np.flatnonzero((self._seen + np.arange(time.size)) % self.decimate == 0)
        self._seen += time.size
        t = time - self._log_start + self._offset
        self._log_end = float(t[-1]) + (float(t[-1] - t[-2]) if t.size > 1 else 0.0)
        if keep.size == 0:
            return
        rr = self._rr
        values = {"measured_effort": measured, "effort_before": before, "effort_after": after,
                  "residual_before": measured - before, "residual_after": measured - after}
        index = time_index(rr, t[keep])
        for series, data in values.items():
            for k, entity in enumerate(self._entities):
                self.rec.send_columns(f"/{series}/{entity}", indexes=index,
                                      columns=rr.Scalars.columns(scalars=np.ascontiguousarray(data[keep, k])))
        self.samples += int(keep.size)

    def finish(self, summary: str) -> None:
        """Write the ``/summary`` document (Markdown), close the file and move it into place."""
        rr = self._rr
        lines = [summary, "", "Logs on the time line (each starts where the previous ended):", ""]
        lines += [f"- `{name}` from {start:.6g} s" for name, start in self.logs]
        self.rec.log("/summary", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN), static=True)
        self.rec.flush()
        self.rec.disconnect()
        self._closed = True
        self._output.commit()

    def abort(self) -> None:
        """Stop and remove the temporary file (nothing is left at the target)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.rec.disconnect()
        finally:
            self._output.discard()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None or not self._closed:
            self.abort()
        return False
