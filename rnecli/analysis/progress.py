"""Progress on standard error for long runs: one line rewritten in place, with the samples done,
the rate (samples/s) and, when the total can be estimated, the percentage and the time left.

Totals are estimates, made cheaply before the run: a CSV file's from its size and the length of its
first lines (:func:`estimate_rows`), an MCAP file's from the message counts in its summary section
(:func:`estimate_mcap_samples`); without one (standard input, an unindexed MCAP) the line shows the
samples and the rate only. The line is registered with :mod:`rnecli.console`, so that a warning
printed during the run clears it and goes on a line of its own. Times in s.
"""

from __future__ import annotations

import time as _time
from pathlib import Path

from .. import console

#: seconds between two redraws of the line (a redraw per chunk would flood a slow terminal)
REDRAW_INTERVAL = 0.1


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


def estimate_mcap_samples(path, topics=()) -> int | None:
    """Rough number of samples of an MCAP JointState log: the message count of its JointState
    topics (``topics``, or every topic whose schema is a JointState) in the summary's statistics,
    divided by the number of topics (joints split over topics are merged by stamp). None when the
    file has no summary statistics (a cut-off or unindexed file)."""
    try:
        from mcap.reader import SeekingReader

        with open(str(path), "rb") as handle:
            summary = SeekingReader(handle).get_summary()
    except Exception:  # a damaged file: the reader says so with its own error; no estimate here
        return None
    if summary is None or summary.statistics is None:
        return None
    counts = summary.statistics.channel_message_counts
    chosen = []
    for channel_id, channel in summary.channels.items():
        schema = summary.schemas.get(channel.schema_id)
        name = schema.name if schema is not None else ""
        if (channel.topic in topics) if topics else ("JointState" in name):
            chosen.append(channel_id)
    if not chosen:
        return None
    messages = sum(counts.get(c, 0) for c in chosen)
    per_sample = max(1, len({summary.channels[c].topic for c in chosen}))
    return max(1, messages // per_sample) if messages else None


def estimate_samples(path, topics=()) -> int | None:
    """The sample count of a trajectory file, estimated by its format (None when unknown)."""
    suffix = Path(str(path)).suffix.lower()
    if suffix == ".csv":
        return estimate_rows(path)
    if suffix == ".mcap" and Path(str(path)).is_file():
        return estimate_mcap_samples(path, topics)
    return None


def _count(n: float) -> str:
    """12345 → '12.3 k', 1.2e6 → '1.2 M' (three significant digits)."""
    for scale, unit in ((1e9, " G"), (1e6, " M"), (1e3, " k")):
        if abs(n) >= scale:
            return f"{n / scale:.3g}{unit}"
    return f"{n:.0f}"


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    return f"{hours}:{rest // 60:02d}:{rest % 60:02d}" if hours else f"{rest // 60}:{rest % 60:02d}"


class ProgressObserver:
    """A progress line on standard error advanced by the samples of every chunk:
    ``label  45.1 k/100 k samples  45%  1.2 M samples/s  0:03 left``. ``total_samples``: an
    estimate, or None (the line then shows samples and rate only)."""

    def __init__(self, total_samples: int | None, *, label: str = "rnecli torques", file=None,
                 clock=_time.monotonic):
        import sys

        self._file = file or sys.stderr
        self._label = label
        self._total = int(total_samples) if total_samples else None
        self._done = 0
        self._clock = clock
        self._started = clock()
        self._last_draw = -1.0
        self._width = 0
        self._closed = False
        console.attach_progress(self)
        self.redraw()

    def text(self) -> str:
        """The line as it is now."""
        elapsed = max(self._clock() - self._started, 1e-9)
        rate = self._done / elapsed
        parts = [self._label]
        if self._total:
            done = min(self._done, self._total)
            parts.append(f"{_count(done)}/{_count(self._total)} samples")
            parts.append(f"{100 * done / self._total:3.0f}%")
        else:
            parts.append(f"{_count(self._done)} samples")
        if self._done:
            parts.append(f"{_count(rate)} samples/s")
            if self._total and rate > 0:
                parts.append(f"{_clock(max(0, self._total - self._done) / rate)} left")
        return "  ".join(parts)

    def on_chunk(self, chunk) -> None:
        self.advance(chunk.trajectory.n_samples)

    def advance(self, samples: int) -> None:
        self._done += int(samples)
        if self._total is not None and self._done > self._total:
            self._total = self._done  # the total was an estimate: never past 100 %
        now = self._clock()
        if now - self._last_draw >= REDRAW_INTERVAL:
            self.redraw()

    def redraw(self) -> None:
        if self._closed:
            return
        text = self.text()
        pad = max(0, self._width - len(text))
        self._file.write("\r" + text + " " * pad)
        self._file.flush()
        self._width = len(text)
        self._last_draw = self._clock()

    def clear(self) -> None:
        """Blank the line (spaces, no escape codes) and return to its start."""
        if self._width:
            self._file.write("\r" + " " * self._width + "\r")
            self._file.flush()
            self._width = 0

    def finish(self, summary=None) -> None:
        """The run is complete: the total is what was done (it was an estimate); draw it and close."""
        if not self._closed:
            self._total = self._done
            self.redraw()
        self.close()

    def close(self) -> None:
        """Close the line where it stands (also after a failed run)."""
        if not self._closed:
            self._closed = True
            console.detach_progress(self)
            if self._width:
                self._file.write("\n")
                self._file.flush()
