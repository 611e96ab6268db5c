"""The big-run data path's fast paths give the same bits as the plain definitions (issue 17).

* The report accumulation (one reduction for several peaks, minima instead of negated copies,
  limit checks decided by the block's extrema, the outside-limits integral skipped on blocks with
  no sample outside) equals, bit for bit, the definitions evaluated with plain numpy on each chunk:
  argmax for peaks and first times, the trapezoid's terms summed down the rows.
* The streaming helpers on (B, T, n) blocks equal the same helpers on the (T, B·n) array.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from rnecli.analysis.accumulate import ReportAccumulator
from rnecli.loaders import load_robot
from rnecli.streaming import Peak, Trapezoid, column_max, column_min

DATA = Path(__file__).resolve().parents[1] / "sample_data"


def _chunks(model, T, sizes, seed):
    """Chunks of a motion that leaves its limits (position, velocity, effort) now and then, with
    ties and signed zeros, as (t, q, qd, tau) arrays split at ``sizes``."""
    rng = np.random.default_rng(seed)
    n = model.dof
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, T))
    ind = model.independent
    lower, upper = np.asarray(model.lower[ind], float), np.asarray(model.upper[ind], float)
    span = np.where(np.isfinite(upper - lower), upper - lower, 2.0)
    centre = np.where(np.isfinite(upper + lower), 0.5 * (upper + lower), 0.0)
    q = centre + 0.55 * span * np.sin(rng.uniform(0.5, 3.0, n) * t[:, None] * 6 + rng.uniform(0, 6, n))
    qd = np.round(rng.normal(0.0, 1.5, (T, n)), 2)  # rounded: ties between samples
    tau = np.round(rng.normal(0.0, 40.0, (T, n)), 1)
    qd[rng.integers(0, T, 50)] = -0.0
    tau[rng.integers(0, T, 50)] = 0.0
    q[: T // 3] = np.clip(q[: T // 3], lower, upper)  # a first third inside its limits
    edges = np.cumsum([0, *sizes])
    assert edges[-1] == T
    return [(t[a:b], q[a:b], qd[a:b], tau[a:b]) for a, b in zip(edges[:-1], edges[1:])]


def _as_chunk(t, q, qd, tau):
    return SimpleNamespace(trajectory=SimpleNamespace(time=t, position=q, velocity=qd, effort=None),
                           result=SimpleNamespace(tau=tau, base_force=None, base_moment=None))


def _reference(model, chunks, effort_margin=1.0, velocity_margin=1.0):
    """The report's per-joint figures from their definitions, chunk by chunk with plain numpy."""
    t = np.concatenate([c[0] for c in chunks])
    q, qd, tau = (np.concatenate([c[k] for c in chunks]) for k in (1, 2, 3))
    ind = model.independent
    effort_limit = np.where(np.isfinite(model.effort_limit[ind]) & (model.effort_limit[ind] > 0),
                            model.effort_limit[ind], np.inf)
    velocity_limit = np.where(np.isfinite(model.velocity_limit[ind]) & (model.velocity_limit[ind] > 0),
                              model.velocity_limit[ind], np.inf)
    lower, upper = np.asarray(model.lower[ind], float), np.asarray(model.upper[ind], float)
    power = tau * qd
    cols = np.arange(model.dof)

    def peak(values):
        k = np.argmax(values, axis=0)
        return values[k, cols], t[k]

    def first(mask):
        k = np.argmax(mask, axis=0)
        return np.where(mask.any(axis=0), t[k], np.nan)

    stacked = np.concatenate([tau * tau, power, np.maximum(power, 0.0),
                              ((q > upper) | (q < lower)).astype(float)], axis=1)
    total = np.zeros(stacked.shape[1])
    start = 0
    for c in chunks:  # the intervals of each chunk (the one from the previous chunk first), in row order
        stop = start + c[0].shape[0]
        a = max(start - 1, 0)
        terms = 0.5 * np.diff(t[a:stop])[:, None] * (stacked[a:stop - 1] + stacked[a + 1:stop])
        running = np.zeros(stacked.shape[1])
        for row in terms:
            running = running + row
        total += running
        start = stop
    return {"peak_effort": peak(np.abs(tau)), "peak_velocity": peak(np.abs(qd)), "max_power": peak(power),
            "min_power": peak(-power), "max_q": peak(q), "min_q": peak(-q),
            "first_effort": first(np.abs(tau) > effort_margin * effort_limit),
            "first_velocity": first(np.abs(qd) > velocity_margin * velocity_limit),
            "first_above": first(q > upper), "first_below": first(q < lower), "integrals": total}


@pytest.mark.parametrize("robot, sizes", [("arm7.urdf", [5000, 1, 9000, 4097]),
                                          ("planar_2link.urdf", [12_000, 3, 3000]),
                                          ("gantry_prismatic.urdf", [7, 8192, 8000])])
def test_report_accumulation_is_the_definitions_bit_for_bit(robot, sizes):
    model = load_robot(DATA / robot)
    chunks = _chunks(model, sum(sizes), sizes, seed=len(sizes))
    accumulator = ReportAccumulator(model)
    for c in chunks:
        accumulator.on_chunk(_as_chunk(*c))
    expected = _reference(model, chunks)
    got = {name: getattr(accumulator, name) for name in expected if name != "integrals"}
    for name, (value, time) in ((k, v) for k, v in expected.items() if k.startswith(("peak", "max", "min"))):
        assert got[name].value.tobytes() == value.tobytes(), name
        assert got[name].time.tobytes() == time.tobytes(), name
    for name in ("first_effort", "first_velocity", "first_above", "first_below"):
        assert got[name].time.tobytes() == expected[name].tobytes(), name
    assert np.isfinite(expected["first_above"]).any() or np.isfinite(expected["first_below"]).any()
    n = model.dof
    integral = np.concatenate([accumulator.integrals.total, accumulator.outside.total])
    # the accumulator keeps P, τ², max(P, 0) then the indicator: the reference's order is τ², P, …
    order = np.concatenate([np.arange(n, 2 * n), np.arange(n), np.arange(2 * n, 4 * n)])
    assert integral.tobytes() == expected["integrals"][order].tobytes()


@pytest.mark.parametrize("n", [1, 3, 7])
def test_block_helpers_equal_the_side_by_side_array(n):
    rng = np.random.default_rng(n)
    blocks = np.round(rng.normal(size=(3, 5000, n)), 1)
    blocks[:, rng.integers(0, 5000, 20)] = -0.0
    wide = np.concatenate(list(blocks), axis=1)  # (T, 3n)
    t = np.cumsum(rng.uniform(1e-3, 2e-3, 5000))
    assert column_max(blocks).reshape(-1).tobytes() == column_max(wide).tobytes()
    assert column_min(wide).tobytes() == wide.min(axis=0).tobytes()
    a, b, c = Peak(3 * n), Peak(3 * n), Peak(3 * n)
    d = Peak(3 * n)
    for s in range(0, 5000, 1200):
        a.update_blocks(blocks[:, s:s + 1200], t[s:s + 1200])
        b.update(wide[s:s + 1200], t[s:s + 1200])
        c.update_negated(wide[s:s + 1200], t[s:s + 1200])
        d.update(-wide[s:s + 1200], t[s:s + 1200])
    assert (a.value.tobytes(), a.time.tobytes()) == (b.value.tobytes(), b.time.tobytes())
    assert (c.value.tobytes(), c.time.tobytes()) == (d.value.tobytes(), d.time.tobytes())
    x, y = Trapezoid(3 * n), Trapezoid(3 * n)
    single, zeros = Trapezoid(n, in_row_order=True), Trapezoid(n, in_row_order=True)
    indicator = np.zeros((5000, n))
    indicator[3000:3500] = 1.0
    for s in range(0, 5000, 700):
        for trapezoid, values in ((x, blocks[:, s:s + 700]), (y, wide[s:s + 700])):
            trapezoid.start()
            trapezoid.add(t[s:s + 700], values)
            trapezoid.finish()
        for trapezoid in (single, zeros):
            trapezoid.start()
            part = indicator[s:s + 700]
            if trapezoid is zeros and not part.any():
                trapezoid.add_zeros(t[s:s + 700])
            else:
                trapezoid.add(t[s:s + 700], part)
            trapezoid.finish()
    assert x.total.tobytes() == y.total.tobytes()
    assert single.total.tobytes() == zeros.total.tobytes() and single.total[0] > 0


@pytest.mark.parametrize("T, n", [(3, 1), (5, 2), (4097, 7), (10_000, 3)])
def test_central_differences_in_blocks_are_the_formulas_bit_for_bit(T, n):
    from rnecli.trajectory import central_differences

    rng = np.random.default_rng(T)
    t = np.cumsum(np.round(rng.uniform(0.9e-3, 1.1e-3, T), 6))
    f = rng.normal(size=(T, n))
    f[T // 2:, 0] = f[T // 2, 0]  # a joint that holds still: exactly 0
    first, second = central_differences(t, f)
    h1, h2 = (t[1:-1] - t[:-2])[:, None], (t[2:] - t[1:-1])[:, None]
    denom = h1 * h2 * (h1 + h2)
    f0, f1, f2 = f[:-2], f[1:-1], f[2:]
    assert first[1:-1].tobytes() == (((h2 * h2) * (f1 - f0) + (h1 * h1) * (f2 - f1)) / denom).tobytes()
    plain = 2.0 * (h2 * (f0 - f1) + h1 * (f2 - f1)) / denom
    if T < 4:  # (longer: the uneven-step correction follows; on a uniform grid, below, it does not)
        assert second[1:-1].tobytes() == plain.tobytes()
    assert (first[T // 2 + 1:-1, 0] == 0).all()
    t = np.arange(T) * 1e-3  # uniform: the plain 3-point f'' everywhere inside
    _, second = central_differences(t, f)
    h1, h2 = (t[1:-1] - t[:-2])[:, None], (t[2:] - t[1:-1])[:, None]
    denom = h1 * h2 * (h1 + h2)
    assert second[1:-1].tobytes() == (2.0 * (h2 * (f0 - f1) + h1 * (f2 - f1)) / denom).tobytes()


def test_prefetched_keeps_order_errors_and_stops_with_its_consumer():
    import threading
    import time

    from rnecli.io.table import prefetched

    assert list(prefetched(iter(range(100)), depth=2)) == list(range(100))

    def failing():
        yield 1
        yield 2
        raise ValueError("item 3")
    got = []
    with pytest.raises(ValueError, match="item 3"):
        for item in prefetched(failing()):
            got.append(item)
    assert got == [1, 2]  # the error comes where it would without the thread

    produced = []

    def endless():
        k = 0
        while True:
            produced.append(k)
            yield k
            k += 1
    stream = prefetched(endless())
    assert next(stream) == 0
    stream.close()
    time.sleep(0.3)
    count = len(produced)
    time.sleep(0.2)
    assert len(produced) == count <= 4  # stopped within a couple of items of the consumer
    assert not any(t.name == "rnecli-reader" and t.is_alive() for t in threading.enumerate())


def test_interval_histogram_counts_every_interval():
    from rnecli.streaming import DtHistogram

    rng = np.random.default_rng(3)
    parts = [np.full(1000, 1e-3), np.round(rng.uniform(0.9e-3, 1.1e-3, 5000), 6), np.zeros(0), np.full(3, 2e-3)]
    histogram = DtHistogram()
    for part in parts:
        histogram.update(part)
    ns = np.rint(np.concatenate(parts) * 1e9).astype(np.int64)
    values, counts = np.unique(ns, return_counts=True)
    assert histogram.values.tolist() == values.tolist() and histogram.counts.tolist() == counts.tolist()
    assert histogram.counts.dtype == np.int64
