"""Joint friction added to the rigid-body torques, as C: ``τ + (b·q̇ + c·sign(q̇))`` in one pass, in place
(issue 14: five numpy passes over chunk-sized arrays, each into fresh memory, cost a tenth of a Parquet
run's main thread).

:mod:`rnecli.dynamics.inverse` owns the friction model (3.26), the numpy path (the reference) and the
choice of path; this module holds the C text and its calling convention only. Built, cached and checked
by :class:`rnecli.native.Library`. Units: τ in N·m or N, q̇ in rad/s or m/s, b in N·m·s/rad (N·s/m), c in
N·m (N). Only the sign form: the smooth tanh(q̇/V) form stays in numpy (``tanh`` is not correctly
rounded, so C could not promise numpy's bits).

**The same bits as the numpy path**: the products b·q̇ and c·s, their sum, then τ plus it, each correctly
rounded, in that order; s = sign(q̇) as numpy's ``sign`` gives it (1, −1, 0 for ±0, NaN for NaN; the
self-check compares it with the installed numpy's on ±0 and NaN).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import native

#: Bump when the C text's calling convention changes.
FORMAT = 1

TEXT = r"""
/* rnecli friction: see rnecli/dynamics/compiled_friction.py. Built with -ffp-contract=off. */
typedef long long i64;

void rnecli_friction(i64 T, i64 n, double *restrict tau, i64 tr, i64 tc, const double *restrict qd, i64 vr,
                     i64 vc, const double *restrict b, const double *restrict c)
{
    for (i64 i = 0; i < T; i++) {
        double *x = tau + i * tr;
        const double *v = qd + i * vr;
        for (i64 j = 0; j < n; j++) {
            const double w = v[j * vc];
            const double s = w > 0.0 ? 1.0 : (w < 0.0 ? -1.0 : (w == 0.0 ? 0.0 : w));
            x[j * tc] = x[j * tc] + (w * b[j] + s * c[j]);
        }
    }
}
"""


class Friction:
    """The loaded ``rnecli_friction``: :meth:`__call__` adds the friction to ``tau`` in place."""

    def __init__(self, function):
        self.function = function

    def __call__(self, tau: np.ndarray, qd: np.ndarray, damping: np.ndarray, friction: np.ndarray) -> bool:
        """``tau`` (T, n) += b·q̇ + c·sign(q̇) for ``qd`` (T, n), ``damping`` b and ``friction`` c (n,).
        False (nothing done) when an array cannot be used in place."""
        if tau.ndim != 2 or qd.shape != tau.shape or not tau.flags.writeable:
            return False
        b, c = (np.ascontiguousarray(x, dtype=float) for x in (damping, friction))
        if b.shape != (tau.shape[1],) or c.shape != b.shape:
            return False
        strides = [native.doubles_strides(a) for a in (tau, qd)]
        if any(s is None for s in strides):
            return False
        (tr, tc), (vr, vc) = strides  # type: ignore[misc]
        self.function(tau.shape[0], tau.shape[1], tau.ctypes.data, tr, tc, qd.ctypes.data, vr, vc, b.ctypes.data,
                      c.ctypes.data)
        return True


def load(path: Path) -> Friction:
    """The library at ``path`` (raises OSError or AttributeError when it cannot be used)."""
    return Friction(native.c_function(path, "rnecli_friction", "iipiipiipp"))
