"""The CSV writer's two formatters (issue 17): polars' writer for large chunks gives the same bytes
as the pyarrow reference (shortest round-trip doubles, issue 14's ``.0`` rule) for every double,
any chunk length and any number of formatting threads; small runs do not import polars."""

from __future__ import annotations

import numpy as np
import pytest

import rnecli.io.csv as csvio
from rnecli.io.csv import CsvResultWriter, reference_text

pl = pytest.importorskip("polars")
from rnecli.io.csv_text import polars_formatter, suspect_cells  # noqa: E402 - after the skip


def reference_bytes(arrays) -> bytes:
    """Rows of the reference text, joined here in Python (independent of both writers' row code)."""
    columns = [reference_text(np.ascontiguousarray(a, dtype=np.float64)).to_pylist() for a in arrays]
    return "".join(",".join(row) + "\n" for row in zip(*columns)).encode()


def hostile_doubles(rng, size: int) -> np.ndarray:
    """Every kind of double: random bit patterns (NaN, ±inf, subnormals included), each decimal
    exponent with 1–17 digits and their neighbours, integral values, the band edges."""
    bits = rng.integers(0, 2**64, size=size, dtype=np.uint64).view(np.float64)
    exponents = rng.integers(-324, 309, size=size)
    digits = rng.integers(1, 18, size=size)
    mantissas = rng.integers(1, 10**17, size=size, dtype=np.int64) // 10 ** (17 - digits)
    with np.errstate(over="ignore"):
        decimal = mantissas * 10.0 ** (exponents - digits + 1).astype(float)
        edges = np.array([10.0 ** e for e in range(-8, 18)] + [9.999999999999999e-7, 9.9999999999999995e-6,
                                                               9.999999999999998e9, 9.999999999999998e15])
        edges = np.concatenate([edges, np.nextafter(edges, 0), np.nextafter(edges, np.inf)])
    integral = rng.integers(-(2**53), 2**53, size=size).astype(float)
    values = np.concatenate([bits, decimal, -decimal, integral, edges, -edges, [0.0, -0.0, np.nan, np.inf, -np.inf]])
    rng.shuffle(values)
    return values


def test_polars_text_is_the_reference_text_for_every_kind_of_double():
    text = polars_formatter(reference_text)
    assert text is not None, "this polars disagrees with the reference on the probe: the writer would not use it"
    rng = np.random.default_rng(17)
    values = hostile_doubles(rng, 40_000)
    arrays = [values[k::5] for k in range(5)]
    n = min(a.size for a in arrays)
    arrays = [a[:n] for a in arrays] + [np.sin(np.arange(n) * 1e-3), np.arange(n) * 1e-3, np.zeros(n)]
    assert b"".join(text(arrays)) == reference_bytes(arrays)


@pytest.mark.parametrize("share", [0.0, 1e-4, 3e-3, 0.2, 1.0])
def test_sparse_and_dense_suspect_cells_give_the_reference_text(share):
    """A typical log has a few suspect cells in most columns (the NaN-marking path), a column of tiny
    values makes every cell suspect (column by column): either way the reference bytes."""
    from rnecli.io import csv_text

    text = polars_formatter(reference_text)
    assert text is not None
    rng = np.random.default_rng(int(share * 1e4))
    n = 70_000  # several of polars' write pieces: a marker near a piece edge is found (or gone around)
    arrays = [np.sin(np.arange(n) * 1e-3 + k) * 10.0 ** (k - 2) for k in range(6)]
    tricky = hostile_doubles(rng, 2000)
    tricky = tricky[suspect_cells(tricky)]  # NaN, ±inf and both bands, only
    for values in arrays:
        cells = rng.random(n) < share
        values[cells] = rng.choice(tricky, int(cells.sum()))
    dense = sum(int(suspect_cells(a).sum()) for a in arrays) > csv_text.DENSE_SHARE * n * len(arrays)
    assert dense == (share >= 0.2)
    assert b"".join(text(arrays)) == reference_bytes(arrays)


def test_suspect_cells_are_the_exponent_bands_for_every_top_16_bits():
    """The suspect test on a double's top 16 bits (compared with the bands) is the exponent table's
    answer for each of the 65 536 patterns, either sign, with every low bit pattern, also strided."""
    from rnecli.io import csv_text

    top = np.arange(1 << 16, dtype=np.uint64) << np.uint64(48)
    low = np.uint64(0x0000_FFFF_FFFF_FFFF)
    for values in (top, top | low, top | np.uint64(1)):
        doubles = values.view(np.float64)
        expected = csv_text._SUSPECT_EXPONENTS[(values >> np.uint64(52)) & np.uint64(0x7FF)]
        assert np.array_equal(suspect_cells(doubles), expected)
        assert np.array_equal(suspect_cells(doubles[::3]), expected[::3])  # a strided column
    assert int(suspect_cells(top.view(np.float64)).sum()) == 2 * 16 * (6 + 22 + 1)


def test_suspect_cells_cover_every_difference():
    """Outside the suspect cells polars' own text of a double is the reference text (the claim the
    formatter rests on), on doubles polars formats differently nearby."""
    rng = np.random.default_rng(4)
    values = hostile_doubles(rng, 50_000)
    plain = values[~suspect_cells(values)]
    assert plain.size > 100_000
    own = pl.Series("v", plain).cast(pl.String).to_list()
    assert own == reference_text(plain).to_pylist()


def write_with(path, chunks, *, threads: int, polars_from_cells: int, monkeypatch) -> bytes:
    monkeypatch.setattr(csvio, "POLARS_WRITE_FROM_CELLS", polars_from_cells)
    with CsvResultWriter(path, ["a", "b"], quantities=("position", "effort"), threads=threads) as writer:
        for chunk in chunks:
            writer.write(chunk)
    return path.read_bytes()


@pytest.mark.parametrize("chunk_rows", [1, 7, 1000, 4096])
def test_same_file_with_either_formatter_any_chunk_length_and_threads(tmp_path, monkeypatch, chunk_rows):
    rng = np.random.default_rng(chunk_rows)
    samples = min(6000, 150 * chunk_rows)  # chunks of one row: each is a whole write, a few hundred do
    values = hostile_doubles(rng, samples).reshape(-1)[: samples * 4].reshape(samples, 4)
    time = np.arange(samples) * 1e-3
    chunks = [{"time": time[k:k + chunk_rows], "position": values[k:k + chunk_rows, :2],
               "effort": values[k:k + chunk_rows, 2:]} for k in range(0, samples, chunk_rows)]
    reference = write_with(tmp_path / "ref.csv", chunks, threads=1, polars_from_cells=1 << 62, monkeypatch=monkeypatch)
    assert reference.splitlines()[0] == b"time,position/a,position/b,effort/a,effort/b"
    rows = [time] + [values[:, k] for k in range(4)]
    assert reference.split(b"\n", 1)[1] == reference_bytes(rows)
    for threads in (1, 3):
        assert write_with(tmp_path / f"pl{threads}.csv", chunks, threads=threads, polars_from_cells=0,
                          monkeypatch=monkeypatch) == reference


def test_small_chunks_stay_with_pyarrow(monkeypatch):
    """The threshold: small chunks (a small run's) are not formatted by polars, so it is not imported
    for them (tests/test_startup.py checks a whole small run's imports)."""
    import sys

    monkeypatch.delitem(sys.modules, "polars", raising=False)
    assert csvio._polars_writer(1000) is None  # noqa: SLF001 - the rule itself
    assert "polars" not in sys.modules


def test_a_child_forked_from_a_process_with_polars_uses_pyarrow_alone(tmp_path):
    """polars' native thread pool is not fork-safe (a child may hang at its first polars call), and a
    parent with only native threads looks single-threaded to the batch runner, which then forks:
    such a child reads and writes CSV with pyarrow (the same bytes)."""
    import os

    big = tmp_path / "big.csv"
    big.write_bytes(b"time,a\n" + b"0.5,1.5\n" * (3 << 20))  # above POLARS_FROM_BYTES
    assert csvio._polars_writer(1 << 30) is not None and csvio._use_polars(big)  # noqa: SLF001
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: no polars call at all, only the choice
        try:
            ok = csvio._polars_writer(1 << 30) is None and not csvio._use_polars(big)  # noqa: SLF001
            os.write(write, b"1" if ok else b"0")
        finally:
            os._exit(0)
    os.waitpid(pid, 0)
    assert os.read(read, 1) == b"1"
    os.close(read)
    os.close(write)
