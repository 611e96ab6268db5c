"""Batch mode: many inputs, one output each, a combined report; local processes and Dask.

The oracle for every result is ``rnecli torques`` run on the same file with the same options:
batch outputs must be byte-identical to it (same CSV, same metadata sidecar).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli import batch
from rnecli.processes import start_method
from rnecli.cli import main
from rnecli.errors import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_LIMIT_EXCEEDED, EXIT_SOME_FAILED, InputError

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_data"
ROBOT = SAMPLES / "arm7.urdf"
TRAJECTORY = SAMPLES / "arm7_trajectory.csv"
FULL = SAMPLES / "arm7_trajectory_full.csv"

JOINT_STATE_MSGDEF = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def write_joint_state_mcap(path: Path, csv_path: Path, rows: int = 600, t0_ns: int = 1_700_000_000 * 10**9) -> None:
    """A ROS 2 sensor_msgs/JointState log of the first ``rows`` samples of a position CSV, stamped
    from ``t0_ns`` (ns since the epoch)."""
    from mcap_ros2.writer import Writer

    header = csv_path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(csv_path, delimiter=",", skiprows=1)[:rows]
    names = [h.split("/", 1)[1] for h in header[1:]]
    with open(path, "wb") as handle:
        writer = Writer(handle)
        schema = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE_MSGDEF)
        for row in data:
            ns = t0_ns + int(round(row[0] * 1e9))
            writer.write_message("/joint_states", schema, {
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": ""},
                "name": names, "position": [float(v) for v in row[1:]], "velocity": [], "effort": []},
                log_time=ns, publish_time=ns)
        writer.finish()


@pytest.fixture
def logs(tmp_path):
    """A folder with two good CSV logs, a broken one, and a file batch must not pick up."""
    folder = tmp_path / "logs"
    folder.mkdir()
    shutil.copy(TRAJECTORY, folder / "a_positions.csv")
    shutil.copy(FULL, folder / "b_full.csv")
    (folder / "c_broken.csv").write_text("time,position/arm7_joint1\n0.0,0.1\n0.1,oops\n0.2,0.3\n")
    (folder / "notes.txt").write_text("not a trajectory\n")
    return folder


def run_cli(args, **kwargs):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False, **kwargs)


def torques_reference(tmp_path: Path, trajectory: Path, *options) -> Path:
    out = tmp_path / "reference" / (trajectory.stem + ".csv")
    out.parent.mkdir(exist_ok=True)
    result = run_cli(["torques", ROBOT, trajectory, "-o", out, "-q", *options])
    assert result.exit_code == 0, result.output
    return out


def same_metadata(a: dict, b: dict, *, differ=("argv",)) -> bool:
    """Two metadata records are the same but for the command line that made each (issue 16 records
    it: a batch's differs from a torques run's) and any other field of ``differ``."""
    return {k: v for k, v in a.items() if k not in differ} == {k: v for k, v in b.items() if k not in differ}


def assert_same_as_torques(tmp_path, outdir: Path, inputs, *options):
    for trajectory in inputs:
        ref = torques_reference(tmp_path, trajectory, *options)
        got = outdir / ref.name
        assert got.read_bytes() == ref.read_bytes(), trajectory
        assert same_metadata(json.loads(Path(str(got) + ".meta.json").read_text()),
                             json.loads(Path(str(ref) + ".meta.json").read_text()))


def assert_same_mcap(a: Path, b: Path):
    """The same messages, in the same order, and the same metadata but for the command line."""
    from mcap.reader import make_reader

    def contents(path):
        with open(path, "rb") as handle:
            reader = make_reader(handle)
            messages = [(c.topic, m.log_time, m.publish_time, m.data) for _, c, m in reader.iter_messages()]
            metadata = {r.name: dict(r.metadata) for r in reader.iter_metadata()}
        return messages, metadata
    (ma, da), (mb, db) = contents(a), contents(b)
    assert ma == mb
    assert da.keys() == db.keys() and all(same_metadata(da[k], db[k]) for k in da)


def no_partials(folder: Path):
    return [p.name for p in folder.rglob("*.partial")]


# --- the folder of mixed inputs -------------------------------------------------------------

def test_folder_good_csv_good_mcap_and_broken_file(logs, tmp_path):
    mcap_path = logs / "d_log.mcap"
    write_joint_state_mcap(mcap_path, TRAJECTORY)
    (logs / "b_full.csv").unlink()
    out = tmp_path / "out"
    result = run_cli(["batch", ROBOT, logs, "-d", out, "-j", 2])
    assert result.exit_code == EXIT_SOME_FAILED, result.output
    assert sorted(p.name for p in out.iterdir() if not p.name.endswith(".meta.json")) == \
        ["a_positions.csv", "d_log.csv", "report.json"]
    report = json.loads((out / "report.json").read_text())
    assert [(Path(f["input"]).name, f["status"]) for f in report["files"]] == \
        [("a_positions.csv", "ok"), ("c_broken.csv", "failed"), ("d_log.mcap", "ok")]
    assert_same_as_torques(tmp_path, out, [logs / "a_positions.csv", mcap_path])


def test_mcap_reader_options_and_mcap_output(logs, tmp_path):
    """--topic reaches the MCAP inputs only; --output-format mcap writes what torques -o x.mcap does."""
    mcap_path = logs / "d_log.mcap"
    write_joint_state_mcap(mcap_path, TRAJECTORY)
    inputs = [logs / "a_positions.csv", mcap_path]
    out = tmp_path / "out"
    result = run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 1, "--topic", "/nope"])
    assert result.exit_code == EXIT_SOME_FAILED
    files = json.loads((out / "report.json").read_text())["files"]
    assert [f["status"] for f in files] == ["ok", "failed"]
    assert "/nope" in files[1]["error"] and "d_log.mcap" in files[1]["error"]
    out = tmp_path / "out_mcap"
    result = run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 2, "--output-format", "mcap",
                      "--topic", "/joint_states", "--output-topic", "/torques"])
    assert result.exit_code == 0, result.output
    for trajectory in inputs:
        ref = tmp_path / "ref.mcap"
        extra = ["--topic", "/joint_states"] if trajectory.suffix == ".mcap" else []
        reference = run_cli(["torques", ROBOT, trajectory, "-o", ref, "-q", "--output-topic", "/torques", *extra])
        assert reference.exit_code == 0
        assert_same_mcap(out / (trajectory.stem + ".mcap"), ref)
    # CSV results with absolute MCAP stamps.
    out = tmp_path / "out_abs"
    assert run_cli(["batch", ROBOT, mcap_path, "-d", out, "--absolute-time"]).exit_code == 0
    ref = tmp_path / "ref.csv"
    assert run_cli(["torques", ROBOT, mcap_path, "-o", ref, "-q", "--absolute-time"]).exit_code == 0
    assert (out / "d_log.csv").read_bytes() == ref.read_bytes()
    assert np.loadtxt(ref, delimiter=",", skiprows=1, max_rows=1)[0] == 1.7e9  # absolute indeed
    # Writer options for the other format are refused before anything runs.
    assert run_cli(["batch", ROBOT, mcap_path, "-d", out, "--output-topic", "/x"]).exit_code == 2
    assert run_cli(["batch", ROBOT, mcap_path, "-d", out, "--output-format", "mcap", "--absolute-time"]).exit_code == 2


def test_folder_with_a_broken_file(logs, tmp_path):
    out = tmp_path / "out"
    result = run_cli(["batch", ROBOT, logs, "-d", out, "-j", 2])
    assert result.exit_code == EXIT_SOME_FAILED, result.output
    names = sorted(p.name for p in out.iterdir())
    assert names == ["a_positions.csv", "a_positions.csv.meta.json", "b_full.csv", "b_full.csv.meta.json",
                     "report.json"]
    report = json.loads((out / "report.json").read_text())
    assert report["counts"] == {"total": 3, "ok": 2, "failed": 1, "skipped": 0, "not_run": 0}
    files = {Path(f["input"]).name: f for f in report["files"]}
    assert list(files) == ["a_positions.csv", "b_full.csv", "c_broken.csv"]  # input order
    broken = files["c_broken.csv"]
    assert broken["status"] == "failed" and broken["output"] is None and not broken["internal"]
    # The same one-line message `rnecli torques` prints for that file.
    single = run_cli(["torques", ROBOT, logs / "c_broken.csv", "-o", tmp_path / "x.csv"])
    assert single.exit_code == EXIT_BAD_INPUT
    assert broken["error"] == single.output.strip().removeprefix("rnecli: error: ")
    assert "c_broken.csv" in broken["error"] and "row" in broken["error"]
    # The table on stderr: one row per file, the error on the broken one's row.
    table = [line for line in result.output.splitlines() if line.startswith(("a_positions", "b_full", "c_broken"))]
    assert len(table) == 3 and "failed" in table[2] and broken["error"] in table[2]
    assert_same_as_torques(tmp_path, out, [logs / "a_positions.csv", logs / "b_full.csv"])
    assert not no_partials(tmp_path)


def test_peaks_and_limit_violations_match_the_outputs(logs, tmp_path):
    """Peaks in the report are the maxima of |effort| in each output; under 5 g joint 2 exceeds
    its 87 N·m limit, and exactly the joints whose peak exceeds the URDF's limit are listed."""
    from rnecli.io.csv import read_header
    from rnecli.loaders import load_robot

    out = tmp_path / "out"
    result = run_cli(["batch", ROBOT, logs / "a_positions.csv", logs / "b_full.csv", "-d", out, "-j", 1,
                      "--gravity", 0, 0, -49.05, "--no-friction"])
    assert result.exit_code == 0, result.output
    model = load_robot(ROBOT)
    limits = model.effort_limit[model.independent]
    report = json.loads((out / "report.json").read_text())
    for entry in report["files"]:
        path = Path(entry["output"])
        header = read_header(path)
        data = np.loadtxt(path, delimiter=",", skiprows=1)
        cols = [header.index(f"effort/{j}") for j in model.independent_names]
        effort = np.abs(data[:, cols])
        np.testing.assert_array_equal(entry["peak_abs_effort"], effort.max(axis=0))
        np.testing.assert_array_equal(entry["peak_time"], data[effort.argmax(axis=0), 0])
        expected = [j for j, p, lim in zip(model.independent_names, effort.max(axis=0), limits) if p > lim]
        assert [v["joint"] for v in entry["violations"] if v["quantity"] == "effort"] == expected
        for v in entry["violations"]:
            if v["quantity"] == "effort":
                k = model.independent_names.index(v["joint"])
                assert v["value"] == effort[:, k].max() and v["limit"] == limits[k]
        assert "arm7_joint2" in expected
        assert entry["effort_limit"] == list(limits)
    assert "arm7_joint2" in result.output  # the over-limit column of the table


def test_same_options_reach_every_file(logs, tmp_path):
    options = ["--derive", "savgol", "--window", 15, "--savgol-order", 4,
               "--wrench", "arm7_tcp", 1, 2, -30, 0.1, 0, 0.2, "--wrenches", "--no-friction"]
    out = tmp_path / "out"
    result = run_cli(["batch", ROBOT, logs / "a_positions.csv", logs / "b_full.csv", "-d", out, "-j", 2, *options])
    assert result.exit_code == 0, result.output
    assert_same_as_torques(tmp_path, out, [logs / "a_positions.csv", logs / "b_full.csv"], *options)


def test_analysis_options_reach_every_file(logs, tmp_path):
    """--components and the margins act as in `torques`: same output columns, and each file's
    report (joints, violations) is the one `torques --report` writes."""
    out = tmp_path / "out"
    inputs = [logs / "a_positions.csv", logs / "b_full.csv"]
    margins = ["--effort-margin", 0.5, "--velocity-margin", 0.6]
    result = run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 1, "--components", *margins])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "report.json").read_text())
    for trajectory, entry in zip(inputs, report["files"]):
        single = tmp_path / "single.json"
        ref = torques_reference(tmp_path, trajectory, "--components", *margins, "--report", single)
        assert (out / ref.name).read_bytes() == ref.read_bytes()
        expected = json.loads(single.read_text())
        assert entry["analysis"]["joints"] == expected["joints"]
        assert entry["analysis"]["violations"] == expected["violations"]
        assert entry["analysis"]["residuals"] == expected["residuals"]
        assert [v["joint"] for v in entry["violations"]] == [v["joint"] for v in expected["violations"]]
        assert expected["violations"]  # the margins do flag something
    assert report["files"][1]["analysis"]["residuals"]  # measured effort in b_full.csv
    # --fail-on-limit: status 4 when a file exceeds a limit and none failed.
    result = run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 1, "--fail-on-limit", *margins])
    assert result.exit_code == EXIT_LIMIT_EXCEEDED and "limits exceeded in 2 of 2 files" in result.output
    assert run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 1, "--fail-on-limit"]).exit_code == 0


def test_bad_robot_or_option_stops_before_any_work(logs, tmp_path):
    out = tmp_path / "out"
    result = run_cli(["batch", SAMPLES / "nope.urdf", logs, "-d", out])
    assert result.exit_code == EXIT_BAD_INPUT
    result = run_cli(["batch", ROBOT, logs, "-d", out, "--wrench", "no_link", 0, 0, 0, 0, 0, 0])
    assert result.exit_code == EXIT_BAD_INPUT and "no_link" in result.output
    result = run_cli(["batch", ROBOT, logs, "-d", out, "--derive", "savgol", "--window", 4])
    assert result.exit_code == 2
    assert not out.exists()


def test_internal_error_in_one_file_is_listed_and_exit_status_1(logs, tmp_path, monkeypatch):
    import rnecli.run

    real = rnecli.run.run_torques

    def flaky(robot, trajectory, *args, **kwargs):
        if Path(trajectory).name == "b_full.csv":
            raise ZeroDivisionError("simulated bug")
        return real(robot, trajectory, *args, **kwargs)

    monkeypatch.setattr(rnecli.run, "run_torques", flaky)
    out = tmp_path / "out"
    result = run_cli(["batch", ROBOT, logs / "a_positions.csv", logs / "b_full.csv", "-d", out, "-j", 1])
    assert result.exit_code == EXIT_INTERNAL
    report = json.loads((out / "report.json").read_text())
    assert [f["status"] for f in report["files"]] == ["ok", "failed"]
    assert report["files"][1]["internal"] and "ZeroDivisionError: simulated bug" in report["files"][1]["error"]
    assert (out / "a_positions.csv").exists()


# --- inputs and output names -----------------------------------------------------------------

def test_expand_inputs_files_folders_globs_dedup(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "deep").mkdir()
    for rel in ["x/b.csv", "x/a.CSV", "x/c.mcap", "x/.hidden.csv", "x/readme.md", "x/deep/d.csv", "top.csv"]:
        (tmp_path / rel).write_text("")
    x = str(tmp_path / "x")
    got = batch.expand_inputs([str(tmp_path / "top.csv"), x, str(tmp_path / "x" / "b.csv"),
                               str(tmp_path / "**" / "*.csv")])
    rel = [os.path.relpath(p, tmp_path) for p in got]
    assert rel == ["top.csv", "x/a.CSV", "x/b.csv", "x/c.mcap", "x/deep/d.csv"]
    with pytest.raises(InputError, match="no such file or folder"):
        batch.expand_inputs([str(tmp_path / "missing.csv")])
    with pytest.raises(InputError, match="pattern matches no .csv, .mcap, .parquet, .feather, .arrow, .db3 or .bag file"):
        batch.expand_inputs([str(tmp_path / "*.nothing")])
    # A pattern takes trajectories only; an explicit file is taken as named.
    got = batch.expand_inputs([str(tmp_path / "x" / "*"), str(tmp_path / "x" / "readme.md")])
    assert [os.path.relpath(p, tmp_path) for p in got] == ["x/a.CSV", "x/b.csv", "x/c.mcap", "x/deep/d.csv",
                                                           "x/readme.md"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no .csv, .mcap, .parquet, .feather, .arrow, .db3 or .bag files"):
        batch.expand_inputs([str(tmp_path / "empty")])


def test_same_base_name_in_two_folders_is_refused(tmp_path):
    for folder in ("day1", "day2"):
        (tmp_path / folder).mkdir()
        shutil.copy(TRAJECTORY, tmp_path / folder / "run.csv")
    out = tmp_path / "out"
    result = run_cli(["batch", ROBOT, tmp_path / "day1", tmp_path / "day2", "-d", out])
    assert result.exit_code == EXIT_BAD_INPUT
    assert "day2/run.csv" in result.output and "same output" in result.output
    assert not out.exists()
    # An output folder that holds the inputs would overwrite them.
    result = run_cli(["batch", ROBOT, tmp_path / "day1", "-d", tmp_path / "day1"])
    assert result.exit_code == EXIT_BAD_INPUT and "also the output" in result.output
    assert (tmp_path / "day1" / "run.csv").read_bytes() == TRAJECTORY.read_bytes()


# --- resuming --------------------------------------------------------------------------------

def test_skip_existing(logs, tmp_path):
    out = tmp_path / "out"
    inputs = [logs / "a_positions.csv", logs / "b_full.csv"]
    assert run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 1]).exit_code == 0
    produced = {p: os.stat(out / p.name).st_mtime_ns for p in inputs}

    def statuses():
        return [f["status"] for f in json.loads((out / "report.json").read_text())["files"]]

    result = run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 1, "--skip-existing"])
    assert result.exit_code == 0 and statuses() == ["skipped", "skipped"]
    assert {p: os.stat(out / p.name).st_mtime_ns for p in inputs} == produced
    # Without --skip-existing everything is recomputed.
    assert run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 1]).exit_code == 0
    assert statuses() == ["ok", "ok"]
    # An input newer than its output is redone; the other is still skipped.
    later = time.time() + 5
    os.utime(inputs[1], (later, later))
    assert run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 1, "--skip-existing"]).exit_code == 0
    assert statuses() == ["skipped", "ok"]
    # A robot file newer than the outputs: everything is redone.
    robot = tmp_path / "arm7.urdf"
    shutil.copy(ROBOT, robot)
    later = time.time() + 10
    os.utime(robot, (later, later))
    assert run_cli(["batch", robot, *inputs, "-d", out, "-j", 1, "--skip-existing"]).exit_code == 0
    assert statuses() == ["ok", "ok"]
    # An output whose metadata sidecar is missing (interrupted between the two) is not complete.
    (out / "a_positions.csv.meta.json").unlink()
    past = time.time() - 100
    for source in (robot, *inputs):
        os.utime(source, (past, past))
    assert run_cli(["batch", robot, *inputs, "-d", out, "-j", 1, "--skip-existing"]).exit_code == 0
    assert statuses() == ["ok", "skipped"]


# The CLI in a subprocess, reading in chunks of 20 rows: each file then takes many writes, so
# that a SIGINT lands while result files are half-written (their temporaries exist).
SMALL_CHUNKS_CLI = """
import functools, sys
import rnecli.io.csv
rnecli.io.csv.read_csv_chunks = functools.partial(rnecli.io.csv.read_csv_chunks, chunk_rows=20)
from rnecli.cli import main
main(sys.argv[1:], prog_name="rnecli")
"""


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_run_leaves_no_partial_files(tmp_path, signum):
    """SIGINT (Ctrl-C) or SIGTERM (a CI timeout) to a running `rnecli batch -j 2` while outputs
    are being written: the workers stop, their temp files go, exit status 130; every result
    left is complete, and --skip-existing then does just the rest."""
    folder = tmp_path / "many"
    folder.mkdir()
    for i in range(30):
        shutil.copy(FULL, folder / f"log{i:02d}.csv")
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    command = [sys.executable, "-c", SMALL_CHUNKS_CLI, "batch", str(ROBOT), str(folder), "-d", str(out), "-j", "2"]
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not any(out.glob("log*.csv.meta.json")):  # a first file done
            time.sleep(0.002)
        time.sleep(0.15)  # its result reaches the parent (a file takes ~50 ms here)
        half_written: list = []
        while time.monotonic() < deadline and not half_written:  # and another one half-written
            half_written = no_partials(out)  # looked at once: a second look may come after its rename
            if not half_written:
                time.sleep(0.001)
        assert process.poll() is None, process.communicate()
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert half_written, "the interruption should have caught a file being written"
    assert process.returncode == (143 if signum == signal.SIGTERM else 130), stderr.decode()
    assert "interrupted" in stderr.decode() and "Traceback" not in stderr.decode()
    assert not no_partials(tmp_path)
    report = json.loads((out / "report.json").read_text())
    assert report["interrupted"] and report["counts"]["not_run"] > 0
    done = sorted(p.name for p in out.glob("log*.csv"))
    assert 0 < len(done) < 30
    # What is there is exactly what the report lists as done (a result renamed into place whose
    # metadata had not followed when the workers were stopped is removed too).
    assert done == sorted(Path(f["output"]).name for f in report["files"] if f["status"] == "ok")
    assert sorted(p.name for p in out.glob("log*.csv.meta.json")) == [name + ".meta.json" for name in done]
    reference = torques_reference(tmp_path, FULL)
    for name in done:
        assert (out / name).read_bytes() == reference.read_bytes(), name
    # Resume: only the missing ones are computed.
    result = run_cli(["batch", ROBOT, folder, "-d", out, "-j", 2, "--skip-existing"])
    assert result.exit_code == 0
    counts = json.loads((out / "report.json").read_text())["counts"]
    assert counts["skipped"] >= len(done) and counts["ok"] + counts["skipped"] == 30


def test_workers_from_a_multithreaded_parent(logs, tmp_path):
    """With another thread running, workers are not forked from this process (forkserver
    instead); the results are the same."""
    import threading

    stop = threading.Event()
    thread = threading.Thread(target=stop.wait, daemon=True)
    thread.start()
    try:
        assert start_method() == "forkserver"
        job = batch.BatchJob(robot=str(ROBOT), output_dir=str(tmp_path / "out"))
        inputs = [str(logs / "a_positions.csv"), str(logs / "b_full.csv")]
        outcome = batch.run_batch(job, inputs, workers=2)
    finally:
        stop.set()
        thread.join()
    assert [r.status for r in outcome.results] == ["ok", "ok"]
    assert {r.worker for r in outcome.results}.isdisjoint({batch.worker_name()})
    assert_same_as_torques(tmp_path, tmp_path / "out", [logs / "a_positions.csv", logs / "b_full.csv"])


def test_remove_partials_only_touches_our_temporaries(tmp_path):
    out = tmp_path / "a.csv"
    ours = [tmp_path / ".a.csv.k2j3.partial", tmp_path / ".a.csv.meta.json.x9.partial"]
    theirs = [tmp_path / ".b.csv.k2j3.partial", tmp_path / "a.csv.partial", tmp_path / ".a.csv"]
    for p in ours + theirs:
        p.write_text("")
    removed = batch.remove_partials([str(out)])
    assert sorted(removed) == sorted(map(str, ours))
    assert all(p.exists() for p in theirs)


# --- progress --------------------------------------------------------------------------------

def test_progress_only_on_a_terminal():
    import io

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty, pipe = Tty(), io.StringIO()
    for stream in (tty, pipe):
        progress = batch.Progress(4, stream=stream)
        for status in ("skipped", "ok", "failed", "ok"):
            progress.update(batch.FileResult(input="x.csv", output=None, status=status))
        progress.close()
    assert pipe.getvalue() == ""
    text = tty.getvalue()
    assert "\rrnecli batch: 1/4 files, 1 skipped, 0 files/s   " in text
    assert "\rrnecli batch: 2/4 files, 1 skipped" in text and "s left" in text
    assert "4/4 files, 1 failed, 1 skipped" in text and "files/s" in text
    assert text.endswith("\n")


# --- URLs (fsspec) ---------------------------------------------------------------------------

def test_fsspec_urls_in_and_out(logs, tmp_path):
    """Robot, inputs and outputs on an fsspec filesystem (memory://, in this process): staged
    through local temporary files, results identical to local paths. (fsspec comes with the test
    extra's dask[distributed]: a missing one is a broken environment, not a skip.)"""
    import fsspec

    fs = fsspec.filesystem("memory")
    fs.put_file(str(ROBOT), "/robots/arm7.urdf")
    for name in ("a_positions.csv", "c_broken.csv"):
        fs.put_file(str(logs / name), f"/logs/{name}")
    out = tmp_path / "local"
    try:
        result = run_cli(["batch", "memory://robots/arm7.urdf", "memory://logs/", "-d", "memory://results", "-j", 1])
        assert result.exit_code == EXIT_SOME_FAILED, result.output
        report = json.loads(fs.cat_file("/results/report.json"))
        assert [f["status"] for f in report["files"]] == ["ok", "failed"]
        broken = report["files"][1]
        assert broken["input"].startswith("memory://") and broken["input"].endswith("/logs/c_broken.csv")
        assert broken["error"].startswith(broken["input"] + ": row 3")  # named as given, not the temp copy
        assert report["files"][0]["output"] == "memory://results/a_positions.csv"
        assert run_cli(["batch", ROBOT, logs / "a_positions.csv", "-d", out, "-j", 1]).exit_code == 0
        assert fs.cat_file("/results/a_positions.csv") == (out / "a_positions.csv").read_bytes()
        # the same but for where the inputs were (URLs there, local paths here) and the command line
        assert same_metadata(json.loads(fs.cat_file("/results/a_positions.csv.meta.json")),
                             json.loads((out / "a_positions.csv.meta.json").read_text()),
                             differ=("argv", "robot_path", "trajectory_path"))
        remote = json.loads(fs.cat_file("/results/a_positions.csv.meta.json"))
        assert remote["robot_path"] == "memory://robots/arm7.urdf"
        assert remote["trajectory_path"].startswith("memory://") and remote["trajectory_path"].endswith("a_positions.csv")
        result = run_cli(["batch", "memory://robots/arm7.urdf", "memory://logs/a_positions.csv",
                          "-d", "memory://results", "--skip-existing"])
        assert result.exit_code == 0
        assert [f["status"] for f in json.loads(fs.cat_file("/results/report.json"))["files"]] == ["skipped"]
    finally:
        for folder in ("/robots", "/logs", "/results"):
            if fs.exists(folder):
                fs.rm(folder, recursive=True)


# --- Dask ------------------------------------------------------------------------------------

def test_dask_local_cluster_gives_the_same_results(logs, tmp_path, monkeypatch):
    import distributed  # in the test extra

    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster:
        # Relative paths from a working folder the workers do not share.
        monkeypatch.chdir(tmp_path)
        robot = Path(os.path.relpath(ROBOT, tmp_path))
        result = run_cli(["batch", robot, "logs", "-d", "out", "--scheduler", cluster.scheduler_address])
        assert result.exit_code == EXIT_SOME_FAILED, result.output
        worker_pids = {w.pid for w in cluster.workers.values() if hasattr(w, "pid")}
    report = json.loads((out / "report.json").read_text())
    assert [(f["input"], f["status"]) for f in report["files"]] == \
        [("logs/a_positions.csv", "ok"), ("logs/b_full.csv", "ok"), ("logs/c_broken.csv", "failed")]
    # The work ran on the cluster's worker processes, not here.
    pids = {int(f["worker"].rsplit(":", 1)[1]) for f in report["files"]}
    assert os.getpid() not in pids
    if worker_pids:
        assert pids <= worker_pids
    assert "row" in report["files"][2]["error"]
    assert_same_as_torques(tmp_path, out, [logs / "a_positions.csv", logs / "b_full.csv"])
    assert not no_partials(tmp_path)


def test_mcap_reader_option_with_its_default_value_on_csv_inputs(logs, tmp_path):
    """--time-source auto on a batch of CSV files changes nothing: accepted (as it always was);
    --time-source log there would be ignored: a usage error."""
    inputs = [logs / "a_positions.csv"]
    out = tmp_path / "out"
    assert run_cli(["batch", ROBOT, *inputs, "-d", out, "-j", 1, "-q", "--time-source", "auto"]).exit_code == 0
    assert_same_as_torques(tmp_path, out, inputs)
    result = run_cli(["batch", ROBOT, *inputs, "-d", tmp_path / "other", "-j", 1, "--time-source", "log"])
    assert result.exit_code == 2 and "apply to .mcap inputs, and there are none" in result.output
