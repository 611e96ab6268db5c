"""Streaming equals whole-file: results computed chunk by chunk (CSV read in chunks of any size,
derivatives with a halo across chunk edges, dynamics per chunk, any thread count) are bit-identical
to the whole trajectory computed at once."""

from __future__ import annotations

import numpy as np
import pytest

from rnecli.io.csv import read_csv_chunks, read_csv_trajectory
from rnecli.loaders import load_robot
from rnecli.pipeline import TorqueOptions, compute_torques, torque_chunks
from rnecli.trajectory import concatenate

CASES = [("sample_data/arm7.urdf", "sample_data/arm7_trajectory.csv"),
         ("sample_data/torso_two_arms.urdf", "sample_data/torso_trajectory.csv"),
         ("sample_data/arm7.urdf", "sample_data/arm7_trajectory_full.csv")]  # q̇, q̈ given
DERIVATIVES = [TorqueOptions(derive="central"), TorqueOptions(derive="savgol", window=11, order=3),
               TorqueOptions(derive="savgol", window=5, order=2, threads=2, wrenches=True)]


def _streamed(model, path, options, chunk_rows):
    parts = list(torque_chunks(model, read_csv_chunks(path, chunk_rows=chunk_rows), options))
    trajectory = concatenate([p.trajectory for p in parts])
    tau = np.concatenate([p.result.tau for p in parts])
    force = None if parts[0].result.joint_force is None else np.concatenate([p.result.joint_force for p in parts])
    return trajectory, tau, force


def _head(path, rows, tmp_path):
    """The first ``rows`` samples of a CSV file, as a new file (tiny chunks on a short file stay fast)."""
    lines = open(path).read().splitlines(keepends=True)[:rows + 1]
    short = tmp_path / f"head_{rows}.csv"
    short.write_text("".join(lines))
    return str(short)


@pytest.mark.parametrize("robot,path", CASES)
@pytest.mark.parametrize("options", DERIVATIVES, ids=["central", "savgol11", "savgol5-threads-wrenches"])
@pytest.mark.parametrize("rows,chunk_sizes", [(60, (1, 2, 3, 4, 10, 11, 12, 23)), (None, (97, 1000, 1 << 20))],
                         ids=["tiny-chunks", "large-chunks"])
def test_chunked_equals_whole_file(robot, path, options, rows, chunk_sizes, tmp_path):
    model = load_robot(robot)
    if rows is not None:
        path = _head(path, rows, tmp_path)
    whole = compute_torques(model, read_csv_trajectory(path), options)
    for chunk_rows in chunk_sizes:
        trajectory, tau, force = _streamed(model, path, options, chunk_rows)
        assert np.array_equal(trajectory.time, whole.trajectory.time)
        assert np.array_equal(trajectory.velocity, whole.trajectory.velocity), chunk_rows
        assert np.array_equal(trajectory.acceleration, whole.trajectory.acceleration), chunk_rows
        assert np.array_equal(tau, whole.result.tau), chunk_rows
        if options.wrenches:
            assert np.array_equal(force, whole.result.joint_force)


def test_reader_chunks_have_the_requested_length():
    lengths = [c.n_samples for c in read_csv_chunks("sample_data/arm7_trajectory.csv", chunk_rows=300)]
    total = read_csv_trajectory("sample_data/arm7_trajectory.csv").n_samples
    assert sum(lengths) == total and set(lengths[:-1]) == {300} and 0 < lengths[-1] <= 300


def test_cli_output_file_independent_of_chunk_size_and_threads(tmp_path):
    from click.testing import CliRunner

    from rnecli.cli import main

    outputs = []
    for extra in ([], ["--chunk-size", "7"], ["--chunk-size", "500", "--threads", "2"]):
        out = tmp_path / f"out{len(outputs)}.csv"
        result = CliRunner().invoke(main, ["torques", "sample_data/arm7.urdf", "sample_data/arm7_trajectory.csv",
                                           "-o", str(out), "-q", "--derive", "savgol", *extra])
        assert result.exit_code == 0, result.output
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1] == outputs[2]


def test_streaming_memory_does_not_grow_with_length(tmp_path):
    """Peak Python/numpy memory (tracemalloc) of a file-to-file run is set by the chunk size, not by
    the file's length: 4× the samples may not cost more than a few chunks' worth more."""
    import tracemalloc

    import pyarrow as pa
    import pyarrow.csv as pacsv

    from rnecli.run import run_torques

    model = load_robot("sample_data/arm7.urdf")
    sources = {}
    for T in (5_000, 20_000):
        t = np.arange(T) * 1e-3
        columns = {"time": t} | {f"position/{j}": np.sin(t * (k + 1)) for k, j in enumerate(model.independent_names)}
        sources[T] = tmp_path / f"in_{T}.csv"
        pacsv.write_csv(pa.table(columns), str(sources[T]))
    run_torques("sample_data/arm7.urdf", sources[5_000], tmp_path / "warm.csv", model=model)  # one-off set-up
    peaks = {}
    for T, source in sources.items():
        tracemalloc.start()
        run_torques("sample_data/arm7.urdf", source, tmp_path / f"out_{T}.csv", model=model,
                    read_options={"chunk_rows": 500})
        peaks[T] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    chunk_bytes = 500 * model.dof * 8
    assert peaks[20_000] < peaks[5_000] + 20 * chunk_bytes, peaks


def test_bad_row_late_in_a_streamed_file_leaves_nothing(tmp_path):
    """Chunks already formatted by the background CSV writers are dropped when a later row is bad:
    exit status 3, one-line message naming the row, and no output or temporary file left."""
    from click.testing import CliRunner

    from rnecli.cli import main

    lines = open("sample_data/arm7_trajectory.csv").read().splitlines()
    lines[2000] = lines[2000].replace(",", ",oops", 1)
    source = tmp_path / "bad.csv"
    source.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out.csv"
    result = CliRunner().invoke(main, ["torques", "sample_data/arm7.urdf", str(source), "-o", str(out),
                                       "--chunk-size", "100", "--threads", "2"])
    assert result.exit_code == 3
    assert "row 2001" in result.output and "expected a number" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def _long_csv(tmp_path, T=20_000):
    """An arm7 trajectory long enough for several kernel blocks per chunk (so threads=2 reaches the
    worker processes; the sample files are shorter than one block)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    model = load_robot("sample_data/arm7.urdf")
    t = np.arange(T) * 1e-3
    columns = {"time": t} | {f"position/{j}": np.sin(t * (k + 1)) + 0.1 * np.cos(7.0 * t * (k + 2))
                             for k, j in enumerate(model.independent_names)}
    path = tmp_path / "long.csv"
    pacsv.write_csv(pa.table(columns), str(path))
    return model, str(path)


def test_worker_processes_streamed_equal_one_thread_whole(tmp_path):
    model, path = _long_csv(tmp_path)
    whole = compute_torques(model, read_csv_trajectory(path), TorqueOptions(derive="savgol", wrenches=True))
    options = TorqueOptions(derive="savgol", wrenches=True, threads=2)
    for chunk_rows in (9000, 1 << 20):
        trajectory, tau, force = _streamed(model, path, options, chunk_rows)
        assert np.array_equal(trajectory.acceleration, whole.trajectory.acceleration)
        assert np.array_equal(tau, whole.result.tau), chunk_rows
        assert np.array_equal(force, whole.result.joint_force), chunk_rows
    from rnecli.dynamics import pool

    assert pool.status(2) is not None  # the worker processes did take part


def test_cli_output_file_identical_with_worker_processes(tmp_path):
    from click.testing import CliRunner

    from rnecli.cli import main

    _, path = _long_csv(tmp_path)
    outputs = []
    for extra in ([], ["--threads", "2"], ["--threads", "2", "--chunk-size", "12000"]):
        out = tmp_path / f"out{len(outputs)}.csv"
        result = CliRunner().invoke(main, ["torques", "sample_data/arm7.urdf", path, "-o", str(out), "-q", *extra])
        assert result.exit_code == 0, result.output
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1] == outputs[2]
