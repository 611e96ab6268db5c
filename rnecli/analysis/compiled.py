"""The report accumulation's per-sample statistics as C: one pass over a chunk's rows instead of a dozen
numpy passes (issue 17: the accumulation was 12 % of a CSV run, half the main thread of a Parquet one).

:class:`~rnecli.analysis.accumulate.ReportAccumulator` owns the definitions, the numpy path (the
reference) and the choice of path; this module holds the C text and its calling convention only. Built,
cached and checked by :class:`rnecli.native.Library`; the check (against the numpy path) is the
accumulator's. Units and frames as in :mod:`rnecli.analysis.accumulate`.

**The same bits as the numpy path**, operation by operation:

* ``|τ|``, ``|q̇|`` (``fabs``), ``P = τ·q̇``, ``τ·τ``: exact or correctly rounded, the same operands.
* Peaks per :data:`~rnecli.analysis.accumulate.SUB_BLOCK` rows, as the numpy path takes them: a column
  with a NaN in the sub-block takes no part in it (numpy's maximum propagates the NaN, which then never
  beats the running peak); otherwise the first row of the sub-block's maximum (strict ``>``: argmax's
  first occurrence, with that sample's own sign), kept when strictly above the running peak. Minima
  (of P and q) likewise, stored negated as the numpy path's ``update_negated`` does.
* First times: when some column without one yet has its sub-block extremum beyond its bound, every
  column without one takes the time of its first sample beyond it (``FirstTime.update``).
* The trapezoid: ``(f_{i−1} + f_i)·((t_i − t_{i−1})·0.5)`` added to the chunk's running sum row by row
  in row order (the numpy path's column sum). The running sum starts at +0 instead of the first term:
  the two differ only in the sign of an exact zero, and the chunk's sum is then added to a total that
  starts at +0, where ±0 give the same bits. ``max(P, 0)`` is +0 for P = −0 (numpy gives either sign,
  by the element's place in its SIMD loop): a zero term, with the same argument.
* The outside-the-limits indicator ``q < lower or q > upper`` as 1.0/0.0 at every sample: where the
  numpy path skips it (no extremum beyond a bound) every sample gives 0.0 anyway.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import native

#: Bump when the C text's calling convention changes.
FORMAT = 1

#: Layout of the state array (doubles, n = dof columns): offsets in units of n.
STATE = {"peak_value": (0, 3), "peak_time": (3, 3), "min_power_value": (6, 1), "min_power_time": (7, 1),
         "max_q_value": (8, 1), "max_q_time": (9, 1), "min_q_value": (10, 1), "min_q_time": (11, 1),
         "first_effort": (12, 1), "first_velocity": (13, 1), "first_above": (14, 1), "first_below": (15, 1),
         "carried_values": (16, 4), "running": (20, 4)}
#: The two doubles after them: 1.0 when a sample is carried from the previous rows (0.0 before the
#: first), and that sample's time.
STATE_WORDS = 24

TEXT = r"""
/* rnecli report accumulation: see rnecli/analysis/compiled.py. Built with -ffp-contract=off.
   Column by column within a sub-block: the running sums, the carried sample and the extrema then live in
   registers, and each row adds to four independent sums (a row-by-row loop over the columns kept them in
   memory: 3x slower). */
typedef long long i64;

void rnecli_accumulate(i64 rows, i64 n, i64 sub, const double *restrict t, i64 ts,
                       const double *restrict tau, i64 tr, i64 tc, const double *restrict q, i64 qr, i64 qc,
                       const double *restrict qd, i64 vr, i64 vc, const double *restrict lim, double *restrict s)
{
    const double inf = __builtin_inf();
    const double *thr_e = lim, *thr_v = lim + n, *lower = lim + 2 * n, *upper = lim + 3 * n;
    double *pv = s, *pt = s + 3 * n;                 /* peaks of |tau|, |qd|, P */
    double *mpv = s + 6 * n, *mpt = s + 7 * n;       /* peak of -P */
    double *xqv = s + 8 * n, *xqt = s + 9 * n;       /* peak of q */
    double *nqv = s + 10 * n, *nqt = s + 11 * n;     /* peak of -q */
    double *fe = s + 12 * n, *fv = s + 13 * n, *fa = s + 14 * n, *fb = s + 15 * n;
    double *cf = s + 16 * n, *run = s + 20 * n, *carry = s + 24 * n;
    double hi_a[n], hi_v[n], hi_q[n], lo_q[n];  /* this sub-block's extrema, for the first times */
    char nan_a[n], nan_v[n], nan_q[n];
    for (i64 a = 0; a < rows; a += sub) {
        const i64 b = a + sub < rows ? a + sub : rows;
        for (i64 j = 0; j < n; j++) {
            const double *x_ = tau + j * tc, *v_ = qd + j * vc, *y_ = q + j * qc;
            const double lo = lower[j], up = upper[j];
            double ha = -inf, hv = -inf, hp = -inf, lp = inf, hq = -inf, lq = inf;
            i64 ka = -1, kv = -1, khp = -1, klp = -1, khq = -1, klq = -1;
            int na = 0, nv = 0, np_ = 0, nq = 0;
            double r0 = run[j], r1 = run[n + j], r2 = run[2 * n + j], r3 = run[3 * n + j];
            double c0 = cf[j], c1 = cf[n + j], c2 = cf[2 * n + j], c3 = cf[3 * n + j];
            int edge = carry[0] != 0.0;
            double tp = carry[1];
            for (i64 i = a; i < b; i++) {
                const double ti = t[i * ts], x = x_[i * tr], v = v_[i * vr], y = y_[i * qr];
                const double ax = __builtin_fabs(x), av = __builtin_fabs(v), p = x * v;
                if (ax != ax) na = 1; else if (ax > ha) { ha = ax; ka = i; }
                if (av != av) nv = 1; else if (av > hv) { hv = av; kv = i; }
                if (p != p) np_ = 1;
                else {
                    if (p > hp) { hp = p; khp = i; }
                    if (p < lp) { lp = p; klp = i; }
                }
                if (y != y) nq = 1;
                else {
                    if (y > hq) { hq = y; khq = i; }
                    if (y < lq) { lq = y; klq = i; }
                }
                const double f1 = x * x;
                double f2 = p > 0.0 ? p : 0.0;
                f2 = p != p ? p : f2;
                const double f3 = (y < lo) | (y > up) ? 1.0 : 0.0;
                if (edge) {
                    const double h = (ti - tp) * 0.5;
                    r0 += (c0 + p) * h;
                    r1 += (c1 + f1) * h;
                    r2 += (c2 + f2) * h;
                    r3 += (c3 + f3) * h;
                }
                edge = 1;
                tp = ti;
                c0 = p; c1 = f1; c2 = f2; c3 = f3;
            }
            run[j] = r0; run[n + j] = r1; run[2 * n + j] = r2; run[3 * n + j] = r3;
            cf[j] = c0; cf[n + j] = c1; cf[2 * n + j] = c2; cf[3 * n + j] = c3;
            if (!na && ka >= 0 && ha > pv[j]) { pv[j] = ha; pt[j] = t[ka * ts]; }
            if (!nv && kv >= 0 && hv > pv[n + j]) { pv[n + j] = hv; pt[n + j] = t[kv * ts]; }
            if (!np_ && khp >= 0 && hp > pv[2 * n + j]) { pv[2 * n + j] = hp; pt[2 * n + j] = t[khp * ts]; }
            if (!np_ && klp >= 0 && -lp > mpv[j]) { mpv[j] = -lp; mpt[j] = t[klp * ts]; }
            if (!nq && khq >= 0 && hq > xqv[j]) { xqv[j] = hq; xqt[j] = t[khq * ts]; }
            if (!nq && klq >= 0 && -lq > nqv[j]) { nqv[j] = -lq; nqt[j] = t[klq * ts]; }
            hi_a[j] = ha; hi_v[j] = hv; hi_q[j] = hq; lo_q[j] = lq;
            nan_a[j] = (char)na; nan_v[j] = (char)nv; nan_q[j] = (char)nq;
        }
        carry[0] = 1.0;
        carry[1] = t[(b - 1) * ts];
        /* First times: only when some column without one has its extremum beyond its bound. */
        int new_e = 0, new_v = 0, new_a = 0, new_b = 0;
        for (i64 j = 0; j < n; j++) {
            new_e |= !nan_a[j] && hi_a[j] > thr_e[j] && fe[j] != fe[j];
            new_v |= !nan_v[j] && hi_v[j] > thr_v[j] && fv[j] != fv[j];
            new_a |= !nan_q[j] && hi_q[j] > upper[j] && fa[j] != fa[j];
            new_b |= !nan_q[j] && lo_q[j] < lower[j] && fb[j] != fb[j];
        }
        for (i64 j = 0; j < n; j++) {
            if (new_e && fe[j] != fe[j])
                for (i64 i = a; i < b; i++)
                    if (__builtin_fabs(tau[i * tr + j * tc]) > thr_e[j]) { fe[j] = t[i * ts]; break; }
            if (new_v && fv[j] != fv[j])
                for (i64 i = a; i < b; i++)
                    if (__builtin_fabs(qd[i * vr + j * vc]) > thr_v[j]) { fv[j] = t[i * ts]; break; }
            if (new_a && fa[j] != fa[j])
                for (i64 i = a; i < b; i++) if (q[i * qr + j * qc] > upper[j]) { fa[j] = t[i * ts]; break; }
            if (new_b && fb[j] != fb[j])
                for (i64 i = a; i < b; i++) if (q[i * qr + j * qc] < lower[j]) { fb[j] = t[i * ts]; break; }
        }
    }
}
"""


class Accumulate:
    """The loaded ``rnecli_accumulate``: :meth:`__call__` runs it on one chunk."""

    def __init__(self, function):
        self.function = function

    def __call__(self, t: np.ndarray, tau: np.ndarray, q: np.ndarray, qd: np.ndarray, limits: np.ndarray,
                 state: np.ndarray, sub_block: int) -> bool:
        """Update ``state`` (see :data:`STATE`) with the rows of ``t`` (T,), ``tau``, ``q``, ``qd`` (T, n),
        ``sub_block`` rows at a time; ``limits`` (4n,): effort and velocity thresholds, lower and upper
        position limits. False (nothing done) when an array cannot be read in place."""
        if not (limits.flags.c_contiguous and state.flags.c_contiguous):
            return False
        strides = [native.doubles_strides(a) for a in (t, tau, q, qd, limits, state)]
        if (any(s is None for s in strides) or t.ndim != 1 or tau.ndim != 2 or q.shape != tau.shape
                or qd.shape != tau.shape or t.shape[0] != tau.shape[0]):
            return False
        rows, n = tau.shape
        (ts,), (tr, tc), (qr, qc), (vr, vc) = strides[:4]  # type: ignore[misc]
        self.function(rows, n, sub_block, t.ctypes.data, ts, tau.ctypes.data, tr, tc, q.ctypes.data, qr, qc,
                      qd.ctypes.data, vr, vc, limits.ctypes.data, state.ctypes.data)
        return True


def load(path: Path) -> Accumulate:
    """The library at ``path`` (raises OSError or AttributeError when it cannot be used)."""
    return Accumulate(native.c_function(path, "rnecli_accumulate", "iiipipiipiipiipp"))
