"""The streaming statistics' fast paths are exact: the column maximum by halving, the peak that
takes argmax only where it improves, and the trapezoid summed in blocks with a carried running sum
give the same bits as the plain numpy expressions on the whole arrays."""

from __future__ import annotations

import numpy as np
import pytest

from rnecli.streaming import Peak, Trapezoid, column_max


@pytest.mark.parametrize("n", [1, 2, 7, 28])
def test_column_max_and_peak_are_exact(n):
    rng = np.random.default_rng(n)
    for rows in (1, 2, 15, 17, 33, 4097, 10_001):
        values = np.round(rng.normal(size=(rows, n)), 1)  # ties: the first occurrence must win
        values[rng.integers(0, rows)] = -0.0
        assert np.array_equal(column_max(values), values.max(axis=0))
        t = np.arange(rows) * 0.5
        peak = Peak(n)
        for a in range(0, rows, 1000):
            peak.update(values[a:a + 1000], t[a:a + 1000])
        k = np.argmax(values, axis=0)
        assert peak.value.tobytes() == values[k, np.arange(n)].tobytes()
        assert peak.time.tobytes() == t[k].tobytes()


@pytest.mark.parametrize("n", [1, 3, 28])
def test_trapezoid_in_blocks_is_the_whole_sum_bit_for_bit(n):
    rng = np.random.default_rng(10 + n)
    t = np.cumsum(rng.uniform(1e-3, 1e-2, 20_000))
    f = rng.normal(size=(t.size, n)) * 10.0 ** rng.integers(-5, 5, size=n)
    plain = Trapezoid(n)
    whole = (0.5 * np.diff(t)[:, None] * (f[:-1] + f[1:])).sum(axis=0)  # the definition, in one expression
    plain.update(t, f)
    assert plain.total.tobytes() == (np.zeros(n) + whole).tobytes()
    chunks = [(0, 7000), (7000, 7001), (7001, 20_000)]
    reference, blocked = Trapezoid(n), Trapezoid(n)
    for a, b in chunks:
        reference.update(t[a:b], f[a:b])
        blocked.start()
        for c in range(a, b, 1500):
            blocked.add(t[c:min(b, c + 1500)], f[c:min(b, c + 1500)])
        blocked.finish()
    assert blocked.total.tobytes() == reference.total.tobytes()
