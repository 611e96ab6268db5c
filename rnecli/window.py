"""A time window and decimation of a trajectory, for a quick look at part of a long log
(``--start``, ``--end``, ``--every``).

The selection is made on the samples as read, before any derivative is estimated: the run is then
exactly the run of a file holding only the selected samples (velocities and accelerations derived
from them, one-sided at the window's edges). ``start``/``end`` are in seconds of the trajectory's
``time`` (a CSV's ``time`` column as written; an MCAP log's seconds from its first sample), both
inclusive; ``every`` keeps samples 0, N, 2N, … of the window. Streaming: chunks are filtered one at a
time, and reading stops at the first sample after ``end``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Iterator

import numpy as np

from .errors import InputError
from .trajectory import Trajectory


@dataclass(frozen=True)
class SampleWindow:
    """Samples with ``start ≤ time ≤ end`` (s; None: unbounded), then every ``every``-th of them."""

    start: float | None = None
    end: float | None = None
    every: int = 1

    def __post_init__(self):
        if int(self.every) < 1:
            raise ValueError(f"every must be ≥ 1, got {self.every}")
        for name in ("start", "end"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"{name} must be a finite time in s, got {value}")
        if self.start is not None and self.end is not None and self.end < self.start:
            raise ValueError(f"end ({self.end} s) is before start ({self.start} s)")

    @property
    def selects(self) -> bool:
        """Whether anything is left out at all."""
        return self.start is not None or self.end is not None or self.every != 1

    def record(self) -> dict:
        return {"start_s": self.start, "end_s": self.end, "every": int(self.every)}

    def apply(self, chunks: Iterable[Trajectory], source=None) -> Iterator[Trajectory]:
        """The selected samples of ``chunks``, as chunks (empty ones left out). No sample in the
        window is an :class:`InputError` naming ``source``."""
        kept_before = 0  # samples of the window seen so far: decimation counts across chunk edges
        yielded = False
        last_time = None
        for chunk in chunks:
            t = chunk.time
            if t.size == 0:
                continue
            last_time = float(t[-1])
            lo = 0 if self.start is None else int(np.searchsorted(t, self.start, side="left"))
            hi = t.size if self.end is None else int(np.searchsorted(t, self.end, side="right"))
            if hi > lo:
                index = np.arange(lo, hi)
                index = index[(kept_before + index - lo) % self.every == 0]
                kept_before += hi - lo
                if index.size:
                    yielded = True
                    yield _take(chunk, index)
            if self.end is not None and hi < t.size:
                break  # past the end: read no further
        if not yielded:
            span = "" if last_time is None else f" (the trajectory ends at {last_time:g} s)"
            raise InputError(None if source is None else str(source), "--start/--end",
                             f"no sample between {self.start if self.start is not None else '-∞'} and "
                             f"{self.end if self.end is not None else '+∞'} s{span}")


def _take(chunk: Trajectory, index: np.ndarray) -> Trajectory:
    if index.size == chunk.n_samples:
        return chunk

    def pick(a):
        return None if a is None else a[index]
    return chunk.replace(time=chunk.time[index], position=chunk.position[index], velocity=pick(chunk.velocity),
                         acceleration=pick(chunk.acceleration), effort=pick(chunk.effort),
                         time_ns=pick(chunk.time_ns))
