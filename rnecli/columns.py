"""Per-column operations on (T, n) series (T samples of n joints, any units: the caller's), bit for
bit those of numpy's broadcasting, in wide rows.

Why: ``values * coefficients`` with ``values`` (T, n) and ``coefficients`` (n,) makes numpy run
one inner loop of n elements per sample (the coefficients' stride is 0 down the rows, so the two
axes cannot be merged); for a 7-joint arm that is ~5× slower than a contiguous loop. Seen as
(T/k, k·n) rows against the coefficients repeated k times, the same products (each value times its
own column's coefficient) run in loops of k·n elements.
"""

from __future__ import annotations

import numpy as np

#: Samples per wide row (k): loops of k·n elements, and a repeated coefficient row of k·n values.
WIDE_ROW_SAMPLES = 256


def scale_columns(values: np.ndarray, coefficients: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``values * coefficients`` (``coefficients`` (n,) broadcast down the rows of ``values`` (T, n)),
    bit for bit, into ``out`` (a new (T, n) array when None; may be ``values`` itself)."""
    values = np.asarray(values, float)
    coefficients = np.asarray(coefficients, float)
    if out is None:
        out = np.empty(values.shape)
    T = values.shape[0] if values.ndim == 2 else 0
    k = WIDE_ROW_SAMPLES
    main = T - T % k
    if values.ndim != 2 or main == 0 or not (values.flags.c_contiguous and out.flags.c_contiguous):
        return np.multiply(values, coefficients, out=out)
    width = k * values.shape[1]
    np.multiply(values[:main].reshape(-1, width), np.tile(coefficients, k), out=out[:main].reshape(-1, width))
    np.multiply(values[main:], coefficients, out=out[main:])
    return out


_EINSUM_IN_ROW_ORDER: bool | None = None  # decided on first use (see column_sums)


def _einsum_sums_in_row_order() -> bool:
    """Whether ``np.einsum("ij->j", x)`` adds down the rows in row order, as ``x.sum(axis=0)`` does
    for two or more columns: checked once, on values whose sum depends on the order of addition
    (a pairwise or multi-accumulator sum gives other bits)."""
    global _EINSUM_IN_ROW_ORDER
    if _EINSUM_IN_ROW_ORDER is None:
        # Signs and magnitudes from 1e-15 to 1e15 spread over the rows (no numpy.random: its import
        # is ~20 ms of a small run).
        k = np.arange(1031 * 3, dtype=float).reshape(1031, 3)
        probe = np.sin(k * 0.618) * np.exp(np.cos(k * 1.7) * 35.0)
        probe[0] = 1.0
        probe[1:200, 1] = 1e-17  # lost one by one in row order, not when summed among themselves
        _EINSUM_IN_ROW_ORDER = bool(np.array_equal(np.einsum("ij->j", probe).view(np.int64),
                                                   probe.sum(axis=0).view(np.int64)))
    return _EINSUM_IN_ROW_ORDER


def column_sums(values: np.ndarray) -> np.ndarray:
    """``values.sum(axis=0)`` of a (T, n) array, bit for bit, 3-5× faster for few columns.

    Why: numpy sums two or more columns down the rows in row order (the figures of the report are
    defined by that order), with one inner loop of n elements per row; ``einsum("ij->j")`` adds in
    the same order with a lighter loop per row. One column is summed pairwise by ``sum`` (the row
    axis is then the inner loop) and is left to it; so is any numpy whose einsum adds in another
    order (checked once)."""
    if values.ndim == 2 and values.shape[1] >= 2 and values.dtype == np.float64 and _einsum_sums_in_row_order():
        return np.einsum("ij->j", values)
    return values.sum(axis=0)


#: Rows per block of :func:`to_columns` and :func:`from_columns`: a block of a (T, n) series
#: (4096 × n doubles, 229 kB for 7 joints) stays in the CPU's cache while each of its n columns is
#: copied, where a column at a time over the whole series reads (or writes) every cache line of it
#: n times. Measured on (65 536, 7): 0.39 against 0.84 ms to columns, 0.69 against 1.21 ms from them.
TRANSPOSE_BLOCK = 4096


def to_columns(values: np.ndarray) -> np.ndarray:
    """The columns of a (T, n) series as one C-contiguous (n, T) array: ``values.T.copy()``, the same
    values (a copy), made a block of rows at a time (see :data:`TRANSPOSE_BLOCK`)."""
    values = np.asarray(values, float)
    T = values.shape[0]
    if values.ndim != 2 or T <= TRANSPOSE_BLOCK:
        return values.T.copy()
    out = np.empty((values.shape[1], T))
    for start in range(0, T, TRANSPOSE_BLOCK):
        out[:, start:start + TRANSPOSE_BLOCK] = values[start:start + TRANSPOSE_BLOCK].T
    return out


def from_columns(columns, out: np.ndarray) -> np.ndarray:
    """Fill the (T, n) series ``out`` with ``columns`` (n arrays of T values), a block of rows at a
    time (see :data:`TRANSPOSE_BLOCK`); returns ``out``."""
    T = out.shape[0]
    for start in range(0, T, TRANSPOSE_BLOCK):
        stop = start + TRANSPOSE_BLOCK
        for k, column in enumerate(columns):
            out[start:stop, k] = column[start:stop]
    return out
