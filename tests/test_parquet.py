"""Parquet and Arrow IPC/Feather in and out (issue 14, item 5): the CSV's columns, bit for bit,
streamed, with the run's metadata inside the file."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.feather as feather
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from conftest import SAMPLE_DATA, assert_one_line_input_error
from rnecli.cli import main
from rnecli.io import read_trajectory_chunks
from rnecli.io.parquet import read_metadata
from rnecli.trajectory import concatenate

ARM = SAMPLE_DATA / "arm7.urdf"
MOTION = SAMPLE_DATA / "arm7_trajectory.csv"


def run(*args):
    result = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result


def table_of(path):
    path = str(path)
    if path.endswith(".csv"):
        names = pacsv.read_csv(path).schema.names
        return pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(column_types={n: pa.float64() for n in names}))
    return pq.read_table(path) if path.endswith(".parquet") else feather.read_table(path)


def same_bits(a: pa.Table, b: pa.Table):
    assert a.schema.names == b.schema.names
    for name in a.schema.names:
        x, y = (np.asarray(t.column(name).to_numpy(), np.float64) for t in (a, b))
        assert np.array_equal(x.view(np.int64), y.view(np.int64)), name


@pytest.mark.parametrize("suffix", [".parquet", ".feather", ".arrow"])
def test_results_equal_the_csv_bit_for_bit_with_metadata_inside(tmp_path, suffix):
    run("torques", ARM, MOTION, "-o", tmp_path / "out.csv", "--wrenches", "--components", "-q")
    out = tmp_path / f"out{suffix}"
    run("torques", ARM, MOTION, "-o", out, "--wrenches", "--components", "-q", "--chunk-size", "300")
    same_bits(table_of(tmp_path / "out.csv"), table_of(out))
    sidecar = json.loads((tmp_path / "out.csv.meta.json").read_text())
    inside = read_metadata(out)
    assert inside.pop("argv")[:4] == sidecar.pop("argv")[:4]  # the same command on the same files
    assert inside == sidecar
    assert not (tmp_path / f"out{suffix}.meta.json").exists()  # the metadata is in the file
    if suffix == ".parquet":  # one row group per chunk: written as it streams
        metadata = pq.ParquetFile(out).metadata
        assert metadata.num_row_groups == -(-2501 // 300)
        # Each row group's time range is in its statistics (what a reader's time filter skips by).
        time = table_of(out).column("time").to_numpy()
        first = 0
        for k in range(metadata.num_row_groups):
            group = metadata.row_group(k)
            stats = group.column(0).statistics
            assert group.column(0).path_in_schema == "time" and stats.has_min_max
            assert (stats.min, stats.max) == (time[first], time[first + group.num_rows - 1])
            first += group.num_rows
        assert first == len(time)


@pytest.mark.parametrize("suffix", [".parquet", ".feather"])
def test_trajectory_round_trips_bit_for_bit_and_gives_the_csv_results(tmp_path, suffix):
    rng = np.random.default_rng(7)
    T = 1000
    names = [f"arm7_joint{i}" for i in range(1, 8)]
    q = rng.normal(size=(T, 7)) * 0.5
    q[:10] = 0.0
    q[10:20] = -0.0
    q[20, 0] = 5e-324  # subnormal
    q[21, 0] = np.nextafter(0.3, 1)
    time = np.cumsum(rng.uniform(0.001, 0.002, T))
    columns = {"time": time, **{f"position/{n}": q[:, k] for k, n in enumerate(names)}, "note": ["x"] * T}
    table = pa.table(columns)
    path = tmp_path / f"in{suffix}"
    if suffix == ".parquet":
        pq.write_table(table, path, row_group_size=128)
    else:
        feather.write_feather(table, path, chunksize=128)
    chunks = list(read_trajectory_chunks(path, chunk_rows=300, joint_names=names))
    assert [c.n_samples for c in chunks] == [300, 300, 300, 100]
    whole = concatenate(chunks)
    assert np.array_equal(whole.time.view(np.int64), time.view(np.int64))
    assert np.array_equal(whole.position.view(np.int64), q.view(np.int64))
    # The same trajectory as CSV: the same results, bit for bit.
    csv_path = tmp_path / "in.csv"
    pacsv.write_csv(table.drop(["note"]), csv_path)
    run("torques", ARM, csv_path, "-o", tmp_path / "a.csv", "-q")
    run("torques", ARM, path, "-o", tmp_path / "b.csv", "-q")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_integer_columns_and_arrow_streams_are_read(tmp_path):
    T = 50
    table = pa.table({"time": pa.array(np.arange(T), pa.int64()),
                      **{f"arm7_joint{i}": pa.array(np.zeros(T), pa.float32()) for i in range(1, 8)}})
    path = tmp_path / "in.arrow"
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table, max_chunksize=16)
    whole = concatenate(list(read_trajectory_chunks(path)))
    assert np.array_equal(whole.time, np.arange(T)) and whole.position.shape == (T, 7)


def test_bad_columnar_input_is_one_line(tmp_path):
    names = [f"position/arm7_joint{i}" for i in range(1, 8)]
    good = {"time": np.arange(5) * 0.1, **{n: np.zeros(5) for n in names}}
    cases = [
        ({**good, names[2]: pa.array([0.0, None, 0.0, 0.0, 0.0])}, f"row 2, column '{names[2]}': expected a finite"),
        ({**good, names[0]: ["a"] * 5}, f"column '{names[0]}': expected numbers (float or integer), found type string"),
        ({k: v for k, v in good.items() if k != "time"}, "expected a 'time' column"),
        ({**good, "time": np.array([0, 0.1, 0.1, 0.2, 0.3])}, "strictly increasing"),
        ({**good, names[1]: np.array([0, np.nan, 0, 0, 0])}, names[1]),
    ]
    for k, (columns, expected) in enumerate(cases):
        path = tmp_path / f"bad{k}.parquet"
        pq.write_table(pa.table(columns), path)
        assert_one_line_input_error(lambda path=path: list(read_trajectory_chunks(path)), str(path), expected)
    junk = tmp_path / "junk.feather"
    junk.write_bytes(b"not arrow at all")
    assert_one_line_input_error(lambda: list(read_trajectory_chunks(junk)), str(junk), "not a readable Arrow IPC")


def test_retime_and_batch_write_parquet(tmp_path):
    run("retime", ARM, SAMPLE_DATA / "arm7_path.csv", "-o", tmp_path / "r.parquet", "--acceleration-limit", "10",
        "-q")
    table = pq.read_table(tmp_path / "r.parquet")
    assert table.schema.names[0] == "time" and read_metadata(tmp_path / "r.parquet")["command"] == "retime"
    folder = tmp_path / "logs"
    folder.mkdir()
    pq.write_table(table_of(MOTION), folder / "one.parquet")
    feather.write_feather(table_of(MOTION), folder / "two.feather")
    run("batch", ARM, folder, "-d", tmp_path / "results", "--output-format", "parquet", "-j", "1", "-q")
    a, b = table_of(tmp_path / "results" / "one.parquet"), table_of(tmp_path / "results" / "two.parquet")
    same_bits(a, b)
    run("torques", ARM, MOTION, "-o", tmp_path / "direct.parquet", "-q")
    same_bits(a, table_of(tmp_path / "direct.parquet"))
