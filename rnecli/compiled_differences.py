"""The interior of :func:`rnecli.trajectory.central_differences` as C: f′ and f″ of every sample but the
first and last, in one pass, on any strides (issue 14: the numpy passes were a quarter of a Parquet run's
main thread).

:mod:`rnecli.trajectory` owns the formulas, the numpy path (the reference), the ends and the correction
for uneven steps; this module holds the C text and its calling convention only. Built, cached and checked
by :class:`rnecli.native.Library`. Units: ``t`` in s, ``f`` in rad or m.

**The same bits as the numpy path**: with h1 = t_i − t_{i−1}, h2 = t_{i+1} − t_i, d = (h1·h2)·(h1 + h2),
Δ₁₀ = f_i − f_{i−1}, Δ₂₁ = f_{i+1} − f_i, the same correctly rounded operations in the same order:
f′_i = ((h2·h2)·Δ₁₀ + (h1·h1)·Δ₂₁) / d and f″_i = (2·(h1·Δ₂₁ − h2·Δ₁₀)) / d.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import native

#: Bump when the C text's calling convention changes.
FORMAT = 1

TEXT = r"""
/* rnecli central differences: see rnecli/compiled_differences.py. Built with -ffp-contract=off. */
typedef long long i64;

void rnecli_central(i64 T, i64 n, const double *restrict t, i64 ts, const double *restrict f, i64 fr, i64 fc,
                    double *restrict d1, i64 ar, i64 ac, double *restrict d2, i64 br, i64 bc)
{
    for (i64 i = 1; i < T - 1; i++) {
        const double h1 = t[i * ts] - t[(i - 1) * ts], h2 = t[(i + 1) * ts] - t[i * ts];
        const double d = h1 * h2 * (h1 + h2), g1 = h1 * h1, g2 = h2 * h2;
        const double *p = f + (i - 1) * fr, *c = f + i * fr, *x = f + (i + 1) * fr;
        double *a = d1 + i * ar, *b = d2 + i * br;
        for (i64 j = 0; j < n; j++) {
            const double x10 = c[j * fc] - p[j * fc], x21 = x[j * fc] - c[j * fc];
            a[j * ac] = (g2 * x10 + g1 * x21) / d;
            b[j * bc] = (2.0 * (h1 * x21 - h2 * x10)) / d;
        }
    }
}
"""


class Central:
    """The loaded ``rnecli_central``: :meth:`__call__` fills the interior rows of ``first``, ``second``."""

    def __init__(self, function):
        self.function = function

    def __call__(self, t: np.ndarray, f: np.ndarray, first: np.ndarray, second: np.ndarray) -> bool:
        """Rows 1 … T−2 of ``first`` and ``second`` (T, n) from ``t`` (T,) and ``f`` (T, n). False
        (nothing done) when an array cannot be used in place."""
        if f.ndim != 2 or first.shape != f.shape or second.shape != f.shape or t.shape != f.shape[:1]:
            return False
        strides = [native.doubles_strides(a) for a in (t, f, first, second)]
        if any(s is None for s in strides):
            return False
        (ts,), (fr, fc), (ar, ac), (br, bc) = strides  # type: ignore[misc]
        T, n = f.shape
        self.function(T, n, t.ctypes.data, ts, f.ctypes.data, fr, fc, first.ctypes.data, ar, ac,
                      second.ctypes.data, br, bc)
        return True


def load(path: Path) -> Central:
    """The library at ``path`` (raises OSError or AttributeError when it cannot be used)."""
    return Central(native.c_function(path, "rnecli_central", "iipipiipiipii"))
