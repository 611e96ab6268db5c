"""Statistics of a stream of chunks, exact across chunk edges: what a run accumulates without keeping it.

Each takes per-chunk arrays, (T, n) per column, with the chunk's sample times (T,) s, and keeps O(n)
state, so a report over a log of any length needs no more memory than one chunk.
"""

from __future__ import annotations

import numpy as np

from .columns import column_sums


class Peak:
    """Running maximum per column, with the time of its first occurrence."""

    def __init__(self, n, *, value=-np.inf, time=np.nan):
        self.value = np.full(n, value, dtype=float)
        self.time = np.full(n, time, dtype=float)

    def update(self, values, time, maxima=None):
        # The chunk's maxima first (a fast reduction down the rows); the first occurrence (argmax,
        # which copies the columns) only for the columns that beat their running peak, which after
        # the first chunks is few or none. Same result as argmax everywhere: a column with a NaN
        # has a NaN maximum and never counts as better, as argmax's NaN never did.
        # ``maxima``: ``column_max(values)`` when the caller has it already (it uses them too).
        if maxima is None:
            maxima = column_max(values)
        better = maxima > self.value  # strictly: an equal later value keeps the earlier time
        if not better.any():
            return
        columns = np.flatnonzero(better)
        k = np.argmax(values[:, columns], axis=0)  # first occurrence within the chunk
        self.value = self.value.copy()
        self.time = self.time.copy()
        self.value[columns] = values[k, columns]  # argmax's own sample (of ±0, the first one's sign)
        self.time[columns] = time[k]

    def update_negated(self, values, time, minima=None):
        """:meth:`update` with ``-values``, without negating them: the peak of −x is −(the minimum
        of x), first reached where x first reaches its minimum (argmin), so the value and time are
        those of ``update(-values, time)`` bit for bit. ``minima``: ``column_min(values)``."""
        if minima is None:
            minima = column_min(values)
        better = -minima > self.value
        if not better.any():
            return
        columns = np.flatnonzero(better)
        k = np.argmin(values[:, columns], axis=0)
        self.value = self.value.copy()
        self.time = self.time.copy()
        self.value[columns] = -values[k, columns]
        self.time[columns] = time[k]

    def update_blocks(self, blocks, time, maxima=None):
        """:meth:`update` with the columns given as B blocks (B, T, n) of n columns each (this peak
        has B·n columns, block after block): the same result as ``update`` on the (T, B·n) array of
        the blocks side by side, without building it. ``maxima``: ``column_max(blocks)`` (B, n)."""
        n = blocks.shape[-1]
        if maxima is None:
            maxima = column_max(blocks)
        better = maxima.reshape(-1) > self.value
        if not better.any():
            return
        columns = np.flatnonzero(better)
        series = blocks[columns // n, :, columns % n]  # (columns, T): the improving columns only
        k = np.argmax(series, axis=1)  # first occurrence within the chunk
        self.value = self.value.copy()
        self.time = self.time.copy()
        self.value[columns] = series[np.arange(columns.shape[0]), k]
        self.time[columns] = time[k]


def column_min(values: np.ndarray) -> np.ndarray:
    """``values.min(axis=-2)``, exactly, as :func:`column_max` computes the maximum."""
    m = values
    while m.shape[-2] > 16:
        half = m.shape[-2] // 2
        top = np.minimum(m[..., :half, :], m[..., half:2 * half, :])
        if m.shape[-2] % 2:
            np.minimum(top[..., 0, :], m[..., -1, :], out=top[..., 0, :])
        m = top
    return m.min(axis=-2)


def column_max(values: np.ndarray) -> np.ndarray:
    """``values.max(axis=-2)`` of a (T, n) array (or (B, T, n): each block's), exactly, several times
    faster for few columns: the reduction down the rows runs an inner loop of n elements per row,
    whereas halving the rows with element-wise maxima runs over long contiguous blocks. (The
    maximum does not depend on the order of comparison; a NaN propagates either way.)"""
    m = values
    while m.shape[-2] > 16:
        half = m.shape[-2] // 2
        top = np.maximum(m[..., :half, :], m[..., half:2 * half, :])
        if m.shape[-2] % 2:
            np.maximum(top[..., 0, :], m[..., -1, :], out=top[..., 0, :])
        m = top
    return m.max(axis=-2)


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

    def __init__(self, n, *, in_row_order: bool = False):
        # in_row_order: a single column is summed down the rows too (as a column of a wider
        # integral is), not pairwise over the chunk; :meth:`add_zeros` needs it.
        self.in_row_order = in_row_order
        self.total = np.zeros(n)
        self._t: float | None = None
        self._f: np.ndarray | None = None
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
        """Add consecutive rows: ``values`` (T, n), or (B, T, n) for B blocks of n columns each
        (this integral then has B·n columns, block after block; the same bits as the (T, B·n)
        array of the blocks side by side)."""
        # The same operations in the same order as one update() on the concatenated rows: the
        # products commute exactly, the column sums run down the rows, and the running sum of the
        # blocks before is added to this block's first row before its sum, as the row sum would.
        edge = self._t is not None
        intervals = time.shape[0] - 1 + edge
        if intervals > 0:
            sums, dt = self._buffers(intervals, values.shape[:-2], values.shape[-1])
            if edge:
                assert self._f is not None  # set with self._t
                np.add(self._f, values[..., 0, :], out=sums[..., 0, :])
                dt[0] = time[0] - self._t
            np.add(values[..., :-1, :], values[..., 1:, :], out=sums[..., edge:, :])
            np.subtract(time[1:], time[:-1], out=dt[edge:])
            dt *= 0.5
            if dt[0] == dt[-1] and dt.min() == dt.max():
                # Uniform steps (most logs): one scalar for every row, the same products bit for
                # bit, in one contiguous loop instead of a loop of one row's width per row.
                sums *= dt[0]
            else:
                sums *= dt[:, None]
            if values.shape[-1] * (values.shape[0] if values.ndim == 3 else 1) == 1 and not self.in_row_order:
                # numpy sums one column pairwise, not down the rows: keep the rows
                self._rows.append(sums.reshape(-1, 1).copy())
            else:
                if self._running is not None:
                    np.add(self._running, sums[..., 0, :], out=sums[..., 0, :])
                if values.shape[-1] == 1:
                    # (B, T, 1) or (T, 1) in row order: numpy would sum one column pairwise; the running
                    # sum (cumsum) adds down the rows, as the sum of a wider array's column does.
                    self._running = np.cumsum(sums, axis=-2)[..., -1, :]
                elif sums.ndim == 2:
                    self._running = column_sums(sums)  # the same row-order sum, a lighter loop per row
                else:
                    self._running = sums.sum(axis=-2)
        self._t, self._f = time[-1], values[..., -1, :].copy()

    def add_zeros(self, time) -> None:
        """:meth:`add` of rows whose values are all exactly 0, cheaply: when the carried last sample
        is 0 too, every term is +0 and the total does not change by a bit; only the edge moves.
        (Summed in row order only: a pairwise sum's grouping would change without the zeros.)"""
        if (self._f is not None and self._f.any()) or (self.total.shape[0] == 1 and not self.in_row_order):
            self.add(time, np.zeros((time.shape[0], self.total.shape[0])))
            return
        self._t, self._f = time[-1], np.zeros(self.total.shape[0])

    @property
    def carried(self) -> tuple[float | None, np.ndarray | None]:
        """The last sample added (its time, its values), carried to the next rows' first interval; (None,
        None) before the first."""
        return self._t, self._f

    def carry(self, time: float, values: np.ndarray) -> None:
        """Set the carried last sample: what :meth:`add` leaves when another code path (the compiled
        report accumulation) has added the rows itself."""
        self._t, self._f = time, values

    def add_sum(self, running: np.ndarray) -> None:
        """Add one chunk's running sum of terms, computed elsewhere in row order, to the total (what
        :meth:`finish` adds)."""
        self.total += running

    def finish(self) -> None:
        if self._rows:
            self._running = np.concatenate(self._rows).sum(axis=0)
            self._rows = []
        if self._running is not None:
            self.total += self._running.reshape(-1)
        self._running = None

    def _buffers(self, rows: int, lead: tuple, columns: int):
        """Scratch arrays kept from chunk to chunk: a fresh one per chunk costs its page faults."""
        shape = (*lead, rows, columns)
        if self._sums is None or self._dt is None or self._sums.shape[-2] < rows or \
                self._sums.shape[:-2] != lead or self._sums.shape[-1] != columns:
            self._sums, self._dt = np.empty(shape), np.empty(rows)
        return self._sums[..., :rows, :], self._dt[:rows]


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
        # The means as numpy's mean computes them (the row-order sum over the count), and every
        # sum by column_sums: the same bits as x.mean(axis=0) and (dx * dx).sum(0), faster.
        mxb, myb = column_sums(x) / nb, column_sums(y) / nb
        dx, dy = x - mxb, y - myb
        sxx, syy, sxy = column_sums(dx * dx), column_sums(dy * dy), column_sums(dx * dy)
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
        if ns.shape[0] == 0:
            return
        # The chunk's own distinct intervals first (one value, with no sort, for a uniform log), then
        # merged with the few kept so far: the same counts as counting every interval one by one.
        low, high = ns.min(), ns.max()
        if low == high:
            new_values, new_counts = ns[:1], np.array([ns.shape[0]], dtype=np.int64)
        else:
            new_values, new_counts = np.unique(ns, return_counts=True)
        values, inverse = np.unique(np.concatenate([self.values, new_values]), return_inverse=True)
        weights = np.concatenate([self.counts, new_counts])
        self.values = values
        self.counts = np.bincount(inverse, weights=weights, minlength=values.shape[0]).astype(np.int64)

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
