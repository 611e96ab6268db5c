"""Statistics of a stream of chunks, exact across chunk edges: what a run accumulates without keeping it.

Each takes per-chunk arrays, (T, n) per column, with the chunk's sample times (T,) s, and keeps O(n)
state, so a report over a log of any length needs no more memory than one chunk.
"""

from __future__ import annotations

import numpy as np


class Peak:
    """Running maximum per column, with the time of its first occurrence."""

    def __init__(self, n, *, value=-np.inf, time=np.nan):
        self.value = np.full(n, value, dtype=float)
        self.time = np.full(n, time, dtype=float)

    def update(self, values, time):
        # The chunk's maxima first (a fast reduction down the rows); the first occurrence (argmax,
        # which copies the columns) only for the columns that beat their running peak, which after
        # the first chunks is few or none. Same result as argmax everywhere: a column with a NaN
        # has a NaN maximum and never counts as better, as argmax's NaN never did.
        better = column_max(values) > self.value  # strictly: an equal later value keeps the earlier time
        if not better.any():
            return
        columns = np.flatnonzero(better)
        k = np.argmax(values[:, columns], axis=0)  # first occurrence within the chunk
        self.value = self.value.copy()
        self.time = self.time.copy()
        self.value[columns] = values[k, columns]  # argmax's own sample (of ±0, the first one's sign)
        self.time[columns] = time[k]


def column_max(values: np.ndarray) -> np.ndarray:
    """``values.max(axis=0)`` of a (T, n) array, exactly, several times faster for few columns: the
    reduction down the rows runs an inner loop of n elements per row, whereas halving the rows with
    element-wise maxima runs over long contiguous blocks. (The maximum does not depend on the order
    of comparison; a NaN propagates either way.)"""
    m = values
    while m.shape[0] > 16:
        half = m.shape[0] // 2
        top = np.maximum(m[:half], m[half:2 * half])
        if m.shape[0] % 2:
            np.maximum(top[0], m[-1], out=top[0])
        m = top
    return m.max(axis=0)


class FirstTime:
    """Time of the first sample where a per-column condition holds."""

    def __init__(self, n):
        self.time = np.full(n, np.nan)

    def update(self, mask, time):
        unset = np.isnan(self.time)
        if not unset.any():
            return  # every column's first time is known
        hit = mask.any(axis=0) & unset
        if hit.any():
            k = np.argmax(mask, axis=0)
            self.time = np.where(hit, time[k], self.time)


class Trapezoid:
    """∫ f dt by the trapezoidal rule over a stream of chunks, carrying the last sample across edges."""

    def __init__(self, n):
        self.total = np.zeros(n)
        self._t = None
        self._f = None
        self._sums: np.ndarray | None = None
        self._running: np.ndarray | None = None
        self._rows: list[np.ndarray] = []
        self._dt: np.ndarray | None = None

    def update(self, time, values):
        """Add one chunk: ``total += Σ ½·dt_i·(f_i + f_{i+1})`` over its intervals, the one from the
        previous chunk's last sample first."""
        self.start()
        self.add(time, values)
        self.finish()

    def start(self) -> None:
        """Begin a chunk given in several consecutive blocks of rows (:meth:`add` each, then :meth:`finish`)."""
        self._running = None
        self._rows = []

    def add(self, time, values) -> None:
        # The same operations in the same order as one update() on the concatenated rows: the
        # products commute exactly, the column sums run down the rows, and the running sum of the
        # blocks before is added to this block's first row before its sum, as the row sum would.
        edge = self._t is not None
        intervals = time.shape[0] - 1 + edge
        if intervals > 0:
            sums, dt = self._buffers(intervals, values.shape[1])
            if edge:
                np.add(self._f, values[0], out=sums[0])
                dt[0] = time[0] - self._t
            np.add(values[:-1], values[1:], out=sums[edge:])
            np.subtract(time[1:], time[:-1], out=dt[edge:])
            dt *= 0.5
            sums *= dt[:, None]
            if values.shape[1] == 1:  # numpy sums one column pairwise, not down the rows: keep the rows
                self._rows.append(sums.copy())
            else:
                if self._running is not None:
                    np.add(self._running, sums[0], out=sums[0])
                self._running = sums.sum(axis=0)
        self._t, self._f = time[-1], values[-1].copy()

    def finish(self) -> None:
        if self._rows:
            self._running = np.concatenate(self._rows).sum(axis=0)
            self._rows = []
        if self._running is not None:
            self.total += self._running
        self._running = None

    def _buffers(self, rows: int, columns: int):
        """Scratch arrays kept from chunk to chunk: a fresh one per chunk costs its page faults."""
        if self._sums is None or self._dt is None or self._sums.shape[0] < rows or self._sums.shape[1] != columns:
            self._sums, self._dt = np.empty((rows, columns)), np.empty(rows)
        return self._sums[:rows], self._dt[:rows]


class Moments:
    """Streaming means and co-moments of paired columns x, y (Chan et al.'s pairwise update, which
    does not lose precision to cancellation like raw sums of squares)."""

    def __init__(self, n):
        self.n = 0
        self.mx = np.zeros(n)
        self.my = np.zeros(n)
        self.sxx = np.zeros(n)
        self.syy = np.zeros(n)
        self.sxy = np.zeros(n)

    def update(self, x, y):
        nb = x.shape[0]
        mxb, myb = x.mean(axis=0), y.mean(axis=0)
        dx, dy = x - mxb, y - myb
        sxx, syy, sxy = (dx * dx).sum(0), (dy * dy).sum(0), (dx * dy).sum(0)
        na = self.n
        n = na + nb
        ddx, ddy = mxb - self.mx, myb - self.my
        w = na * nb / n
        self.sxx += sxx + ddx * ddx * w
        self.syy += syy + ddy * ddy * w
        self.sxy += sxy + ddx * ddy * w
        self.mx += ddx * nb / n
        self.my += ddy * nb / n
        self.n = n

    def correlation(self):
        denom = np.sqrt(self.sxx * self.syy)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = self.sxy / denom
        return np.where(denom > 0, np.clip(r, -1.0, 1.0), np.nan)


class DtHistogram:
    """Exact counts of sample intervals at 1 ns resolution (for the median and the gap count)."""

    def __init__(self):
        self.values = np.zeros(0, dtype=np.int64)
        self.counts = np.zeros(0, dtype=np.int64)

    def update(self, dt):
        ns = np.rint(dt * 1e9).astype(np.int64)
        values, inverse = np.unique(np.concatenate([self.values, ns]), return_inverse=True)
        weights = np.concatenate([self.counts, np.ones(ns.shape[0], dtype=np.int64)])
        self.values, self.counts = values, np.bincount(inverse, weights=weights).astype(np.int64)

    def median_ns(self):
        total = int(self.counts.sum())
        if total == 0:
            return None
        cumulative = np.cumsum(self.counts)
        lo = self.values[np.searchsorted(cumulative, (total - 1) // 2 + 1)]
        hi = self.values[np.searchsorted(cumulative, total // 2 + 1)]
        return 0.5 * (lo + hi)

    def count_above(self, threshold_ns):
        return int(self.counts[self.values > threshold_ns].sum())
