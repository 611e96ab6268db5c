"""CSV numbers other tools read as they are (issue 14 item 4): every float column looks like floating
point from any prefix of the file (``0.0``, ``2.0``, ``-0.0``), while the other numbers keep their
shortest round-trip text. Read back through polars and DuckDB with their defaults (type guessing
from the first rows), an output that starts with a long rest gives exactly the values written."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SAMPLE_DATA

from rnecli.io.csv import CsvResultWriter, read_csv_trajectory
from rnecli.pipeline import TorqueOptions
from rnecli.run import run_torques

REST = 30_000  # samples at rest: more than DuckDB (20 480 rows) or polars (100) look at to guess a type


def at_rest_then_moving(path, samples=REST + 2000):
    t = np.arange(samples) * 1e-3
    q = np.zeros((samples, 2))
    moving = t > t[REST]
    q[moving, 0] = 0.7539 * np.sin(t[moving] - t[REST])
    q[moving, 1] = -0.25 * (t[moving] - t[REST]) ** 2
    rows = zip(t.tolist(), q[:, 0].tolist(), q[:, 1].tolist())
    lines = ["time,position/joint1,position/joint2"] + [f"{a!r},{b!r},{c!r}" for a, b, c in rows]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def rest_output(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rest")
    source, output = folder / "rest.csv", folder / "out.csv"
    at_rest_then_moving(source)
    run_torques(SAMPLE_DATA / "planar_2link.urdf", source, output, TorqueOptions(gravity=(0.0, 0.0, 0.0)))
    return output


def columns_of(output):
    back = read_csv_trajectory(output)  # rnecli's own reader: float64 bit for bit (tested in test_csv)
    out = {"time": back.time}
    for quantity in ("position", "velocity", "acceleration", "effort"):
        values = getattr(back, quantity)
        for k, joint in enumerate(back.joint_names):
            out[f"{quantity}/{joint}"] = values[:, k]
    return out


def test_the_rest_is_written_as_floats(rest_output):
    rows = rest_output.read_text().splitlines()
    assert rows[1].split(",") == ["0.0"] * 9  # t = 0, q = q̇ = q̈ = 0, no gravity: τ = 0
    cells = [cell for row in rows[1:] for cell in row.split(",")]
    assert all(("." in c or "e" in c) for c in cells)


def test_polars_reads_the_values_written(rest_output):
    pl = pytest.importorskip("polars")
    frame = pl.read_csv(rest_output)  # defaults: types from the first 100 rows
    expected = columns_of(rest_output)
    assert list(frame.columns) == list(expected)
    for name, values in expected.items():
        assert frame[name].dtype == pl.Float64, name
        assert np.array_equal(frame[name].to_numpy().view(np.int64), values.view(np.int64)), name


def test_duckdb_reads_the_values_written(rest_output):
    duckdb = pytest.importorskip("duckdb")
    result = duckdb.sql(f"SELECT * FROM read_csv('{rest_output}')")  # defaults: types from a 20 480-row sample
    expected = columns_of(rest_output)
    assert result.columns == list(expected)
    assert all(str(t) == "DOUBLE" for t in result.types), result.types
    got = result.fetchnumpy()
    for name, values in expected.items():
        assert np.array_equal(np.asarray(got[name], dtype=np.float64).view(np.int64), values.view(np.int64)), name


def test_integral_values_get_a_decimal_point_and_nothing_else_changes(tmp_path):
    import pyarrow as pa
    import pyarrow.compute as pc

    values = np.array([0.0, -0.0, 2.0, -3.0, 1e15, 1e16, 123456789012345.0, 1e300, 0.5, 1e-7, 5e-324,
                       1.7976931348623157e308, 2.0 ** 53, 0.1, -1234567.0])
    path = tmp_path / "r.csv"
    with CsvResultWriter(path, ["a"], quantities=("position",)) as writer:
        writer.write({"time": np.arange(values.size, dtype=float), "position": values[:, None]})
    cells = [row.split(",")[1] for row in path.read_text().splitlines()[1:]]
    plain = pc.cast(pa.Array.from_buffers(pa.float64(), values.size, [None, pa.py_buffer(values)]),
                    pa.string()).to_pylist()  # pyarrow's own shortest round-trip text
    for cell, text, value in zip(cells, plain, values):
        assert cell == (text + ".0" if text.lstrip("-").isdigit() else text)
        assert float(cell) == value and np.signbit(float(cell)) == np.signbit(value)
    assert cells[:4] == ["0.0", "-0.0", "2.0", "-3.0"] and cells[5] == "1e+16"
