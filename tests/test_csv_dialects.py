"""Other tools' CSV exports (issue 14, item 8): PlotJuggler's header, a 'Time' column, a units row,
time in ms/µs/ns (--time-unit, and a warning when the step is implausible in seconds), joint-name
mapping (--map, a TOML file). Each dialect of the same motion must give the plain CSV's result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.errors import EXIT_BAD_INPUT, InputError
from rnecli.io import read_trajectory_chunks
from rnecli.io.csv_dialects import interpret_csv, parse_joint_map, time_step_warning
from rnecli.trajectory import concatenate

DATA = Path(__file__).resolve().parents[1] / "sample_data"
ROBOT = DATA / "planar_2link.urdf"
PLAIN = DATA / "planar_2link_trajectory.csv"
JOINTS = ("joint1", "joint2")


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def motion():
    table = pacsv.read_csv(PLAIN)
    return table.column("time").to_numpy(), np.column_stack([table.column(f"position/{j}").to_numpy()
                                                             for j in JOINTS])


def write(path, header, rows, units=None):
    with open(path, "w") as handle:
        handle.write(",".join(header) + "\n")
        if units is not None:
            handle.write(",".join(units) + "\n")
        for row in rows:
            handle.write(",".join(v if isinstance(v, str) else repr(float(v)) for v in row) + "\n")
    return path


def torques(tmp_path, trajectory, *options, name="out.csv"):
    out = tmp_path / name
    result = run("torques", ROBOT, trajectory, "-o", out, *options)
    assert result.exit_code == 0, result.output
    return out, result.output


@pytest.fixture()
def reference(tmp_path):
    out, _ = torques(tmp_path, PLAIN, "-q", name="reference.csv")
    return out.read_bytes()


def test_plotjuggler_export_gives_the_plain_result(tmp_path, reference):
    time, position = motion()
    header = ["__time", "/joint_states/header/stamp", "/joint_states/joint1/position",
              "/joint_states/joint2/position", "/joint_states/joint1/effort_missing", "/tf/base/x"]
    rows = [[t, t, *p, "", 0.0] for t, p in zip(time, position)]
    path = write(tmp_path / "pj.csv", header, rows)
    out, _ = torques(tmp_path, path, "-q")
    assert out.read_bytes() == reference


def test_time_header_and_units_row(tmp_path, reference):
    time, position = motion()
    path = write(tmp_path / "units.csv", ["Time", "joint1", "joint2"], [[t, *p] for t, p in zip(time, position)],
                 units=["s", "rad", "rad"])
    out, _ = torques(tmp_path, path, "-q")
    assert out.read_bytes() == reference
    dialect = interpret_csv(path, ["Time", "joint1", "joint2"])
    assert dialect.skip_lines == 1 and dialect.columns == ("time", "joint1", "joint2")


@pytest.mark.parametrize("unit, scale", [("ms", 1e3), ("us", 1e6), ("ns", 1e9)])
def test_time_unit_converts(tmp_path, unit, scale):
    time, position = motion()
    path = write(tmp_path / f"{unit}.csv", ["time", "joint1", "joint2"],
                 [[t * scale, *p] for t, p in zip(time, position)])
    chunk = concatenate(list(read_trajectory_chunks(path, joint_names=JOINTS, time_unit=unit)))
    np.testing.assert_allclose(chunk.time, time, rtol=1e-12, atol=1e-15)
    # Without the unit: a warning that names it.
    out, output = torques(tmp_path, path)
    assert f"give --time-unit {unit}" in output
    out, output = torques(tmp_path, path, "--time-unit", unit, name="given.csv")
    assert "--time-unit" not in output


def test_time_unit_from_the_header(tmp_path):
    time, position = motion()
    path = write(tmp_path / "ms_header.csv", ["time [ms]", "joint1", "joint2"],
                 [[t * 1e3, *p] for t, p in zip(time, position)])
    chunk = concatenate(list(read_trajectory_chunks(path, joint_names=JOINTS)))
    np.testing.assert_allclose(chunk.time, time, rtol=1e-12, atol=1e-15)
    units = write(tmp_path / "ns_units.csv", ["time", "joint1", "joint2"],
                  [[t * 1e9, *p] for t, p in zip(time, position)], units=["ns", "rad", "rad"])
    chunk = concatenate(list(read_trajectory_chunks(units, joint_names=JOINTS)))
    np.testing.assert_allclose(chunk.time, time, rtol=1e-12, atol=1e-15)


def test_time_step_warning_bounds():
    assert time_step_warning(0.001, None) is None
    assert "--time-unit ms" in time_step_warning(2.0, None)
    assert "--time-unit ns" in time_step_warning(1e6, None)
    assert "--time-unit us" in time_step_warning(1e3, None)
    assert "implausibly short" in time_step_warning(1e-9, None)


def test_joint_map_renames_any_format(tmp_path, reference):
    time, position = motion()
    path = write(tmp_path / "other_names.csv", ["time", "shoulder", "elbow"], [[t, *p] for t, p in zip(time, position)])
    out, _ = torques(tmp_path, path, "-q", "--map", "shoulder=joint1", "--map", "elbow=joint2")
    assert out.read_bytes() == reference
    mapping = tmp_path / "names.toml"
    mapping.write_text('shoulder = "joint1"\n[map]\nelbow = "joint2"\n')
    # a [map] table wins over top-level keys: only elbow is mapped, so joint1 is missing
    result = run("torques", ROBOT, path, "-o", tmp_path / "x.csv", "--map", mapping)
    assert result.exit_code == EXIT_BAD_INPUT and "joint 'joint1'" in result.output
    mapping.write_text('shoulder = "joint1"\nelbow = "joint2"\n')
    out, _ = torques(tmp_path, path, "-q", "--map", mapping, name="toml.csv")
    assert out.read_bytes() == reference


def test_refused_dialects_say_what_to_do(tmp_path):
    with pytest.raises(InputError, match=r"expected FILE_NAME=MODEL_NAME or a \.toml file"):
        parse_joint_map(["shoulder"])
    with pytest.raises(InputError, match="maps onto 'joint1' as 'a' does"):
        parse_joint_map(["a=joint1", "b=joint1"])
    time, position = motion()
    path = write(tmp_path / "bad_unit.csv", ["time [fortnights]", "joint1", "joint2"],
                 [[t, *p] for t, p in zip(time, position)])
    result = run("torques", ROBOT, path, "-o", tmp_path / "x.csv")
    assert result.exit_code == EXIT_BAD_INPUT and "unknown time unit 'fortnights'" in result.output
    result = run("torques", ROBOT, PLAIN, "-o", tmp_path / "x.mcap", "--time-unit", "ms")
    assert result.exit_code == 0  # a CSV: applies
    mcap = tmp_path / "x.mcap"
    result = run("torques", ROBOT, mcap, "-o", tmp_path / "y.csv", "--time-unit", "ms")
    assert result.exit_code == 2 and "only applies to CSV trajectories" in result.output
    # A units row: a bad cell further down is named by the file's own line and column.
    bad = write(tmp_path / "bad_cell.csv", ["Time", "joint1", "joint2"],
                [[t, *p] for t, p in zip(time[:5], position[:5])] + [["0.5", "x", "0.1"]], units=["s", "rad", "rad"])
    result = run("torques", ROBOT, bad, "-o", tmp_path / "z.csv")
    assert result.exit_code == EXIT_BAD_INPUT and "row 8, column 'joint1'" in result.output


def test_nanosecond_epoch_stamps_are_exact(tmp_path):
    """Integer ns stamps (epoch) keep every nanosecond: float64 seconds would round them to 256 ns."""
    time, position = motion()
    base = 1_700_000_000_123_456_789
    stamps = base + np.round(time * 1e9).astype(np.int64) + np.arange(len(time)) % 7  # odd ns offsets
    path = tmp_path / "ns.csv"
    with open(path, "w") as handle:
        handle.write("timestamp_ns,joint1,joint2\n")
        for ns, p in zip(stamps, position):
            handle.write(f"{ns},{float(p[0])!r},{float(p[1])!r}\n")
    chunk = concatenate(list(read_trajectory_chunks(path, joint_names=JOINTS, chunk_rows=100)))
    assert np.array_equal(chunk.time_ns, stamps)
    assert np.array_equal(chunk.time, (stamps - stamps[0]) / 1e9)


def test_batch_takes_map_and_time_unit(tmp_path, reference):
    time, position = motion()
    path = write(tmp_path / "renamed_ms.csv", ["time", "shoulder", "elbow"],
                 [[t * 1e3, *p] for t, p in zip(time, position)])
    out = tmp_path / "results"
    result = run("batch", ROBOT, path, "-d", out, "-j", "1", "-q", "--map", "shoulder=joint1", "--map",
                 "elbow=joint2", "--time-unit", "ms")
    assert result.exit_code == 0, result.output
    expected = concatenate(list(read_trajectory_chunks(PLAIN, joint_names=JOINTS)))
    table = pacsv.read_csv(out / "renamed_ms.csv")
    np.testing.assert_allclose(table.column("time").to_numpy(), expected.time, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(table.column("position/joint1").to_numpy(), expected.position[:, 0])
