"""CSV trajectories in and results out: header matching, every bad-cell case, streaming across
chunks, the float64 round trip, and atomic output."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from conftest import assert_one_line_input_error

from rnecli.errors import InputError
from rnecli.io import open_result_writer, read_trajectory_chunks
from rnecli.io.atomic import AtomicOutput
from rnecli.io.csv import CsvResultWriter, read_csv_chunks, read_csv_trajectory
from rnecli.pipeline import TorqueOptions
from rnecli.provenance import metadata_sidecar_path
from rnecli.run import run_torques


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".partial"))


def test_bare_and_prefixed_headers_any_order_extra_columns_ignored(tmp_path):
    path = write(tmp_path, "t.csv", "note,b,time,position/a,velocity/a,velocity/b\n" "x,2,0,1,5,6\n")
    with pytest.raises(InputError, match="has velocity columns but none for joint 'note'"):
        read_csv_trajectory(path)  # without a joint list, a bare 'note' is a joint too
    assert next(read_csv_chunks(path, joint_names=("a", "b"))).joint_names == ("b", "a")
    path = write(tmp_path, "u.csv", "b,time,position/a,force/a/x,velocity/a,velocity/b,comment/x\n"
                                    "2,0,1,9,5,6,hi\n4,0.5,3,9,7,8,there\n")
    trajectory = read_csv_trajectory(path)
    assert trajectory.joint_names == ("b", "a")
    np.testing.assert_array_equal(trajectory.time, [0, 0.5])
    np.testing.assert_array_equal(trajectory.position, [[2, 1], [4, 3]])
    np.testing.assert_array_equal(trajectory.velocity, [[6, 5], [8, 7]])
    assert trajectory.acceleration is None and trajectory.effort is None


def test_columns_of_other_joints_are_not_read(tmp_path):
    """With the model's joints given, other columns may hold anything, text included."""
    path = write(tmp_path, "t.csv", "time,label,j1,velocity/other\n0,start,0.5,fast\n1,end,0.25,slow\n")
    chunks = list(read_trajectory_chunks(path, joint_names=("j1",)))
    assert chunks[0].joint_names == ("j1",)
    assert chunks[0].metadata["file_joints"] == ("label", "j1")
    np.testing.assert_array_equal(chunks[0].position[:, 0], [0.5, 0.25])


BAD_CSVS = {
    "nan": ("time,a\n0,1\n0.1,nan\n", "row 3, column 'a': expected a finite number, got an empty or NaN cell"),
    "nan text": ("time,a\n0,1\n0.1,NaN\n", "row 3, column 'a': expected a finite number"),
    "inf": ("time,position/a\n0,1\n0.1,-inf\n", "row 3, column 'position/a': expected a finite number, got -inf"),
    "empty cell": ("time,a,b\n0,1,2\n0.1,,2\n", "row 3, column 'a': expected a finite number, got an empty"),
    "text": ("time,a\n0,1\n0.1,one\n", "row 3, column 'a': expected a number, got 'one'"),
    "nan time": ("time,a\n0,1\nnan,2\n", "row 3, column 'time': expected a finite number"),
    "time repeats": ("time,a\n0,1\n0.1,2\n0.1,3\n",
                     "row 4, column 'time': expected strictly increasing time, got 0.1 after 0.1"),
    "time decreases": ("time,a\n0,1\n-0.1,2\n", "row 3, column 'time': expected strictly increasing time"),
    "short row": ("time,a,b\n0,1,2\n0.1,2\n", "row 3: expected 3 fields, found 2"),
    "no time": ("a,b\n0,1\n", "header: expected a 'time' column (seconds); found 'a', 'b'"),
    "semicolons": ("time;a\n0;1\n", "found 'time;a' (one column: the file must be comma-separated)"),
    "no positions": ("time,velocity/a\n0,1\n", "header: expected position columns"),
    "twice": ("time,a,position/a\n0,1,1\n",
              "header, column 'position/a': gives the position of joint 'a' a second time"),
    "same header": ("time,a,a\n0,1,1\n", "header, column 'a': appears twice"),
    "partial velocities": ("time,a,b,velocity/a\n0,1,1,1\n", "has velocity columns but none for joint 'b'"),
    "empty": ("", "empty file"),
}


@pytest.mark.parametrize("case", BAD_CSVS, ids=str)
def test_bad_csv_is_one_clear_input_error(tmp_path, case):
    text, expected = BAD_CSVS[case]
    path = write(tmp_path, "bad.csv", text)
    assert_one_line_input_error(lambda: list(read_csv_chunks(path)), path, expected)


def long_csv(tmp_path, rows, bad_row=None, bad_value="nan", time_step=0.001):
    t = np.arange(rows) * time_step
    q = np.sin(np.outer(t, [1.0, 2.0]))
    lines = ["time,position/joint1,position/joint2"]
    for k in range(rows):
        value = bad_value if k + 2 == bad_row else repr(float(q[k, 1]))
        lines.append(f"{float(t[k])!r},{float(q[k, 0])!r},{value}")
    path = tmp_path / "long.csv"
    path.write_text("\n".join(lines) + "\n")
    return path, t, q


def test_streaming_reads_in_chunks_and_checks_across_chunk_edges(tmp_path):
    path, t, q = long_csv(tmp_path, 5000)
    chunks = list(read_csv_chunks(path, chunk_rows=50))
    assert len(chunks) > 3
    np.testing.assert_array_equal(np.concatenate([c.time for c in chunks]), t)
    np.testing.assert_array_equal(np.concatenate([c.position for c in chunks]), q)
    # The first row of a later chunk repeating the previous chunk's last time is caught, with its row.
    lines = path.read_text().splitlines()
    first_of_second = 2 + chunks[0].n_samples
    fields = lines[first_of_second - 1].split(",")
    fields[0] = lines[first_of_second - 2].split(",")[0]
    lines[first_of_second - 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=rf"row {first_of_second}, column 'time': expected strictly increasing"):
        list(read_csv_chunks(path, chunk_rows=50))


def test_bad_value_deep_in_the_file_leaves_no_output(tmp_path, sample_data):
    """The writer is open when the bad row arrives: the partial file is removed, nothing remains."""
    path, _, _ = long_csv(tmp_path, 5000, bad_row=4000)
    output = tmp_path / "out.csv"
    with pytest.raises(InputError, match=r"row 4000, column 'position/joint2': expected a finite number"):
        run_torques(sample_data / "planar_2link.urdf", path, output, read_options={"chunk_rows": 50})
    assert not output.exists() and not metadata_sidecar_path(output).exists()
    assert leftovers(tmp_path) == []


def test_float64_round_trip_bit_for_bit(tmp_path):
    """Shortest round-trip doubles: reading the output back gives the same bits (subnormals, −0.0,
    the extremes of the exponent range included)."""
    rng = np.random.default_rng(0)
    T = 2000
    values = rng.normal(size=(T, 3)) * 10.0 ** rng.integers(-300, 300, size=(T, 3))
    values[0] = [5e-324, -0.0, 2.2250738585072014e-308]
    values[1] = [1.7976931348623157e308, -1.7976931348623157e308, 0.1]
    values[2] = [1 / 3, np.pi, np.nextafter(1.0, 2.0)]
    t = np.cumsum(rng.uniform(1e-4, 1e-2, T)) + 1e6 * np.pi
    path = tmp_path / "r.csv"
    with CsvResultWriter(path, ["a", "b", "c"], quantities=("position", "velocity", "acceleration", "effort")) as w:
        for start in range(0, T, 700):  # several write() calls
            part = slice(start, start + 700)
            w.write({"time": t[part], "position": values[part], "velocity": -values[part],
                     "acceleration": values[part][:, ::-1], "effort": values[part] * 0.5})
    back = read_csv_trajectory(path)
    bits = np.int64
    assert np.array_equal(back.time.view(bits), t.view(bits))
    for got, expected in ((back.position, values), (back.velocity, -values),
                          (back.acceleration, values[:, ::-1]), (back.effort, values * 0.5)):
        assert np.array_equal(got.view(bits), np.ascontiguousarray(expected).view(bits))
    with open(path, newline="") as handle:  # and by Python's own float(), the file's text itself
        rows = list(csv.reader(handle))
    assert rows[0][:4] == ["time", "position/a", "position/b", "position/c"]
    assert all(float(r[1]) == v for r, v in zip(rows[1:], values[:, 0]))


def test_result_columns_with_extras_and_wrenches(tmp_path):
    path = tmp_path / "r.csv"
    T = 4
    with open_result_writer(path, ["j1", "j2"], quantities=("position", "effort"), extra=("gravity",),
                            wrenches=True) as w:
        w.write({"time": np.arange(T) * 0.1, "position": np.zeros((T, 2)), "effort": np.ones((T, 2)),
                 "gravity": np.full((T, 2), 2.0), "force": np.arange(T * 6.0).reshape(T, 2, 3),
                 "moment": -np.arange(T * 6.0).reshape(T, 2, 3)})
    header = path.read_text().splitlines()[0].split(",")
    assert header == ["time", "position/j1", "position/j2", "effort/j1", "effort/j2", "gravity/j1",
                      "gravity/j2"] + [f"force/{j}/{a}" for j in ("j1", "j2") for a in "xyz"] + \
                     [f"moment/{j}/{a}" for j in ("j1", "j2") for a in "xyz"]
    row = path.read_text().splitlines()[2].split(",")
    assert row[7:13] == ["6.0", "7.0", "8.0", "9.0", "10.0", "11.0"]  # floats look like floats (issue 14 item 4)


def test_atomic_output(tmp_path):
    target = tmp_path / "x.csv"
    with pytest.raises(RuntimeError):
        with AtomicOutput(target) as handle:
            handle.write(b"half")
            assert not target.exists() and len(leftovers(tmp_path)) == 1  # a .partial beside the target
            raise RuntimeError("boom")
    assert not target.exists() and leftovers(tmp_path) == []
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with AtomicOutput(target) as handle:
            handle.write(b"new")
            raise RuntimeError("boom")
    assert target.read_text() == "old"  # a failed run never damages an earlier result
    with AtomicOutput(target) as handle:
        handle.write(b"new")
    assert target.read_text() == "new" and leftovers(tmp_path) == []
    with pytest.raises(InputError, match="folder .* does not exist"):
        with AtomicOutput(tmp_path / "missing" / "x.csv"):
            pass


def test_an_interrupt_just_after_the_temporary_is_made_leaves_nothing(tmp_path, monkeypatch):
    """A signal (SIGTERM, Ctrl-C) that lands the moment the temporary file exists, before any with block
    holds it: the run's transaction still removes it (its name was registered before it was made)."""
    import os

    from rnecli.errors import Terminated
    from rnecli.io import atomic

    real_open = os.open

    def open_then_interrupted(path, flags, mode=0o777):
        fd = real_open(path, flags, mode)
        if str(path).endswith(".partial"):
            os.close(fd)
            raise Terminated(15)
        return fd
    monkeypatch.setattr(atomic.os, "open", open_then_interrupted)
    with pytest.raises(Terminated):
        with atomic.OutputTransaction():
            with AtomicOutput(tmp_path / "out.csv") as handle:
                handle.write(b"never\n")
    assert list(tmp_path.iterdir()) == []


def test_atomic_output_writes_large_buffers_in_pieces_intact(tmp_path, monkeypatch):
    """A large write reaches the file whole, in calls of at most ``_WRITE_PIECE`` bytes (large calls
    are slow and erratic on Linux with large page-cache folios, see io.atomic), from any buffer."""
    from rnecli.io import atomic

    class Recorder(io.BytesIO):
        calls: list[int] = []

        def write(self, data):
            self.calls.append(memoryview(data).nbytes)
            return super().write(data)

    monkeypatch.setattr(atomic, "_WRITE_PIECE", 1000)
    data = np.random.default_rng(3).integers(0, 256, 4321, dtype=np.uint8).tobytes()
    words = np.arange(700, dtype=np.float64)  # a buffer of 8-byte items: pieces counted in bytes
    recorder = Recorder()
    handle = atomic._GuardedFile(recorder, "x")
    assert handle.write(data) == 4321 and handle.write(memoryview(words)) == words.nbytes
    assert handle.write(b"tail") == 4
    assert recorder.getvalue() == data + words.tobytes() + b"tail"
    assert Recorder.calls == [1000] * 4 + [321] + [1000] * 5 + [600] + [4]
    target = tmp_path / "big.bin"  # and through a real file
    with AtomicOutput(target) as file:
        file.write(data)
    assert target.read_bytes() == data


def test_run_writes_results_and_metadata_sidecar(tmp_path, sample_data):
    output = tmp_path / "out.csv"
    summary = run_torques(sample_data / "planar_2link.urdf", sample_data / "planar_2link_trajectory.csv", output,
                          TorqueOptions(friction=False))
    result = read_csv_trajectory(output)
    assert result.joint_names == ("joint1", "joint2") and result.n_samples == summary.samples == 1501
    meta = json.loads(metadata_sidecar_path(output).read_text())
    assert meta["robot"] == "planar_2link.urdf" and meta["trajectory"] == "planar_2link_trajectory.csv"
    assert meta["friction"] is False and meta["derivatives"] == "central" and meta["gravity"] == [0, 0, -9.81]
    import hashlib
    assert meta["robot_sha256"] == hashlib.sha256((sample_data / "planar_2link.urdf").read_bytes()).hexdigest()
    assert np.all(summary.peak_abs_effort == np.abs(result.effort).max(axis=0))
    assert leftovers(tmp_path) == []


def test_header_with_a_byte_order_mark(tmp_path):
    """Spreadsheets write a UTF-8 BOM before the header: it is not part of the 'time' column name."""
    path = tmp_path / "bom.csv"
    path.write_bytes("\ufefftime,a\n0,1\n0.5,2\n".encode("utf-8"))
    trajectory = read_csv_trajectory(path)
    np.testing.assert_array_equal(trajectory.time, [0, 0.5])
    np.testing.assert_array_equal(trajectory.position[:, 0], [1, 2])


def test_a_file_without_any_wanted_joint_gives_the_missing_joint_error(tmp_path, sample_data):
    path = write(tmp_path, "t.csv", "time,position/no_such_joint\n0,0\n0.1,0\n0.2,0\n")
    with pytest.raises(InputError, match=r"t\.csv: joint 'joint1': the model's joint is not in the trajectory "
                                         r"\(found joints: no_such_joint;"):
        run_torques(sample_data / "planar_2link.urdf", path, tmp_path / "out.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]
