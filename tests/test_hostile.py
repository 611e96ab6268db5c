"""Hostile conditions (issue 15): nothing half-written, no NaN passed off as a result, every failure
one clear line and a documented status. Each numbered case of the issue is reproduced here (signals
and exit order: tests/test_signals.py).

Full disks and read-only folders are simulated without root: ``/dev/full``, monkeypatched
``os.fdopen``/``tempfile.mkstemp`` in :mod:`rnecli.io.atomic`, ``RLIMIT_FSIZE`` in a subprocess.
"""

from __future__ import annotations

import errno
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import ROOT, SAMPLE_DATA
from rnecli.cli import main
from rnecli.errors import (EXIT_BAD_INPUT, EXIT_CLUSTER, EXIT_OUTPUT, EXIT_USAGE, InputError, OutputError)
from rnecli.io import atomic
from rnecli.io.atomic import AtomicOutput, OutputTransaction, check_writable, remove_stale_temporaries

ARM = SAMPLE_DATA / "planar_2link.urdf"
ARM_TRAJECTORY = SAMPLE_DATA / "planar_2link_trajectory.csv"
ARM7 = SAMPLE_DATA / "arm7.urdf"
ARM7_TRAJECTORY = SAMPLE_DATA / "arm7_trajectory.csv"
RNECLI = [sys.executable, "-m", "rnecli.cli"]


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def run_process(*args, **kwargs):
    return subprocess.run([*RNECLI, *map(str, args)], capture_output=True, cwd=ROOT, **kwargs)


def files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def no_partials(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.endswith(".partial")]


class FailingClose:
    """A file whose writes go through but whose close fails as on a full disk (the data never
    reached the device): what made a truncated file replace the output."""

    def __init__(self, raw):
        self.raw = raw

    def write(self, data):
        return self.raw.write(data)

    def flush(self):
        self.raw.flush()

    def fileno(self):
        return self.raw.fileno()

    def close(self):
        self.raw.close()
        raise OSError(errno.ENOSPC, "No space left on device")

    def __getattr__(self, name):
        return getattr(self.raw, name)


def fail_close_for(monkeypatch, suffix: str):
    """Make the close of every temporary whose target ends with ``suffix`` fail with ENOSPC."""
    real = os.fdopen

    def fdopen(fd, *args, **kwargs):
        handle = real(fd, *args, **kwargs)
        name = Path(os.readlink(f"/proc/self/fd/{fd}")).name  # .<target>.<pid>-<random>.partial
        if name.startswith(".") and name.endswith(".partial"):
            target = name[1:].rsplit(f".{os.getpid()}-", 1)[0]
            if target.endswith(suffix):
                return FailingClose(handle)
        return handle

    monkeypatch.setattr(atomic.os, "fdopen", fdopen)


def read_only(monkeypatch, folder: Path):
    """``folder`` behaves as on a read-only file system (EROFS) for rnecli's temporaries: creating a
    file there fails as it would."""
    import os

    real = os.open

    def create(path, flags, *args, **kwargs):
        if flags & os.O_CREAT and Path(path).parent.resolve() == folder.resolve():
            raise OSError(errno.EROFS, "Read-only file system")
        return real(path, flags, *args, **kwargs)

    monkeypatch.setattr(atomic.os, "open", create)


# ----- 1. a failed close never renames a truncated file into place -----------------------------------

def test_1_failed_close_keeps_the_old_output_and_removes_the_temporary(tmp_path, monkeypatch):
    target = tmp_path / "out.json"
    target.write_text("old")
    fail_close_for(monkeypatch, ".json")
    with pytest.raises(OutputError, match=r"cannot write '.*out.json': no space left on the device \(ENOSPC\)"):
        with AtomicOutput(target) as handle:
            handle.write(b"new")
    assert target.read_text() == "old" and files(tmp_path) == ["out.json"]


@pytest.mark.parametrize("suffix, extra", [
    (".meta.json", []),
    (".json", ["--report", "r.json"]),
    (".toml", ["--fit-friction", "f.toml"]),
])
def test_1_failed_close_of_any_output_leaves_no_output_at_all(tmp_path, monkeypatch, suffix, extra):
    measured = tmp_path / "measured.csv"  # a log with measured effort, for --fit-friction
    assert run("torques", ARM, ARM_TRAJECTORY, "-o", measured, "-q").exit_code == 0
    (tmp_path / "measured.csv.meta.json").unlink()
    monkeypatch.chdir(tmp_path)
    fail_close_for(monkeypatch, suffix)
    result = run("torques", ARM, measured, "-o", "out.csv", *extra)
    assert result.exit_code == EXIT_OUTPUT, result.output
    assert "no space left on the device (ENOSPC)" in result.stderr and "Traceback" not in result.stderr
    assert files(tmp_path) == ["measured.csv"]


def test_1_batch_skip_existing_does_not_trust_a_failed_result(tmp_path, monkeypatch):
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "a.csv").write_bytes(ARM_TRAJECTORY.read_bytes())
    out = tmp_path / "out"
    fail_close_for(monkeypatch, "a.csv.meta.json")
    failed = run("batch", ARM, logs, "-d", out, "-j", "1")
    assert failed.exit_code == 6, failed.output
    report = json.loads((out / "report.json").read_text())
    assert report["files"][0]["status"] == "failed" and "ENOSPC" in report["files"][0]["error"]
    assert files(out) == ["report.json"]  # neither the result nor its sidecar
    monkeypatch.undo()
    again = run("batch", ARM, logs, "-d", out, "-j", "1", "--skip-existing")
    assert again.exit_code == 0 and "1 ok" in again.stderr, again.stderr
    assert files(out) == ["a.csv", "a.csv.meta.json", "report.json"]


# ----- 2. all outputs of a run together, folders checked before the run -----------------------------

def test_2_report_into_a_read_only_folder_is_refused_before_the_run(tmp_path, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir()
    read_only(monkeypatch, locked)
    monkeypatch.chdir(tmp_path)
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", "out.csv", "--report", locked / "r.json")
    assert result.exit_code == EXIT_OUTPUT, result.output
    assert result.stderr.splitlines() == [f"rnecli: error: cannot write '{locked / 'r.json'}': read-only file "
                                          f"system (EROFS) in folder '{locked}'"]
    assert files(tmp_path) == ["locked"]


@pytest.mark.parametrize("option", ["-o", "--rerun", "--report", "--fit-friction"])
def test_2_6_a_file_where_a_folder_is_expected(tmp_path, option):
    """Works as root too (where a chmod-ed folder is writable): the output's folder is a file."""
    blocker = tmp_path / "blocker"
    blocker.write_text("a file")
    values = {"-o": ["-o", blocker / "x.csv"], "--rerun": ["-o", tmp_path / "o.csv", "--rerun", blocker / "x.rrd"],
              "--report": ["-o", tmp_path / "o.csv", "--report", blocker / "r.json"],
              "--fit-friction": ["-o", tmp_path / "o.csv", "--fit-friction", blocker / "f.toml"]}[option]
    result = run("torques", ARM, ARM_TRAJECTORY, *values)
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "is not a folder" in result.stderr and len(result.stderr.splitlines()) == 1
    assert files(tmp_path) == ["blocker"]


def test_2_transaction_commits_together_or_not_at_all(tmp_path):
    (tmp_path / "a").write_text("old a")
    with pytest.raises(RuntimeError):
        with OutputTransaction():
            with AtomicOutput(tmp_path / "a") as handle:
                handle.write(b"new a")
            with AtomicOutput(tmp_path / "b") as handle:
                handle.write(b"new b")
            assert (tmp_path / "a").read_text() == "old a"  # finished, but not yet committed
            raise RuntimeError("a later output failed")
    assert files(tmp_path) == ["a"] and (tmp_path / "a").read_text() == "old a"
    with OutputTransaction():
        with OutputTransaction():  # nested: commits into the outer one
            with AtomicOutput(tmp_path / "b") as handle:
                handle.write(b"b")
        assert not (tmp_path / "b").exists()
    assert (tmp_path / "b").read_text() == "b" and no_partials(tmp_path)


def test_1_durable_outputs_are_fsynced_before_the_rename(tmp_path, monkeypatch):
    synced = []
    real = os.fsync

    def fsync(fd):
        synced.append(Path(os.readlink(f"/proc/self/fd/{fd}")).name)
        real(fd)
    monkeypatch.setattr(atomic.os, "fsync", fsync)
    with OutputTransaction(independent=True, durable=True):
        with OutputTransaction():  # e.g. run_torques' own, inside a batch file's
            with AtomicOutput(tmp_path / "r.csv") as handle:
                handle.write(b"x")
    assert any(name.startswith(".r.csv.") for name in synced)  # the file, before its rename
    assert tmp_path.name in synced  # and its folder, after
    assert files(tmp_path) == ["r.csv"]


def test_2_3_stale_temporaries_of_dead_writers_are_removed(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".out.csv.{dead.stdout.strip()}-abcd1234.partial"
    live = tmp_path / f".out.csv.{os.getpid()}-efgh5678.partial"  # a concurrent run's: kept
    other = tmp_path / ".other.csv.1-x.partial"
    for path in (stale, live, other):
        path.write_text("partial")
    assert remove_stale_temporaries(tmp_path / "out.csv") == [stale]
    check_writable(tmp_path / "out.csv")  # what every run does first
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, other.name])


# ----- 4. non-finite values -------------------------------------------------------------------------

@pytest.mark.parametrize("args", [
    ["--gravity", "nan", "0", "-9.81"], ["--gravity", "0", "0", "-inf"],
    ["--wrench", "link2", "0", "0", "nan", "0", "0", "0"], ["--default-position", "joint2=nan"],
    ["--effort-margin", "nan"], ["--velocity-margin", "inf"],
])
def test_4_non_finite_option_values_are_usage_errors(tmp_path, args):
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "o.csv", *args)
    assert result.exit_code == EXIT_USAGE, result.output
    assert "finite" in result.stderr and files(tmp_path) == []


@pytest.mark.parametrize("column, value, expected", [
    (1, "1e200", "row 7, column 'position/joint1': 1e+200 is too large"),
    (0, "1e308", "column 'time': 1e+308 is too large"),
])
def test_4_overflowing_inputs_are_bad_input_naming_the_row(tmp_path, column, value, expected):
    lines = ARM_TRAJECTORY.read_text().splitlines()
    row = 6 if column else len(lines) - 1
    cells = lines[row].split(",")
    cells[column] = value
    lines[row] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    result = run_process("torques", ARM, bad, "-o", tmp_path / "o.csv")
    stderr = result.stderr.decode()
    assert result.returncode == EXIT_BAD_INPUT, stderr
    assert expected in stderr and "RuntimeWarning" not in stderr and len(stderr.splitlines()) == 1, stderr
    assert files(tmp_path) == ["bad.csv"]


def test_4_zero_length_axis_is_an_error(tmp_path):
    robot = tmp_path / "zero.urdf"
    import re

    robot.write_text(re.sub(r'<axis xyz="[^"]*"', '<axis xyz="0 0 0"', ARM.read_text(), count=1))
    assert '<axis xyz="0 0 0"' in robot.read_text()
    for args in (["info", robot], ["torques", robot, ARM_TRAJECTORY, "-o", tmp_path / "o.csv"]):
        result = run(*args)
        assert result.exit_code == EXIT_BAD_INPUT, result.output
        assert "zero-length axis" in result.stderr and "torque is undefined" in result.stderr
    assert files(tmp_path) == ["zero.urdf"]


def test_4_a_non_finite_result_is_never_a_success(tmp_path):
    """The last line of defence, whatever produced it: a NaN in τ is an error naming the sample."""
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques
    from rnecli.trajectory import Trajectory

    t = np.arange(5) * 0.01
    qd = np.zeros((5, 2))
    qd[3, 1] = 1e200  # its square overflows in the dynamics
    chunk = Trajectory(time=t, joint_names=("joint1", "joint2"), position=np.zeros((5, 2)), velocity=qd,
                       acceleration=np.zeros((5, 2)), source="mem")
    with pytest.raises(InputError, match=r"sample 4 \(t = 0.03 s\), column 'velocity/joint2': 1e\+200 is too large"):
        run_torques(ARM, "mem", tmp_path / "o.csv", TorqueOptions(), chunks=[chunk])
    assert files(tmp_path) == []


# ----- 5. impossible limits and parameters ----------------------------------------------------------

def test_5_negative_limits_are_errors(tmp_path):
    robot = tmp_path / "neg.urdf"
    robot.write_text(ARM.read_text().replace('effort="', 'effort="-', 1))
    result = run("info", robot)
    assert result.exit_code == EXIT_BAD_INPUT and "negative effort limit" in result.stderr, result.output
    params = tmp_path / "p.toml"
    params.write_text("[joint.joint1]\neffort = -5.0\n")
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "o.csv", "--params", params, "--fail-on-limit")
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "[joint.joint1], field 'effort': expected a limit ≥ 0" in result.stderr
    params.write_text("acceleration = -3.0\n")
    result = run("retime", ARM, ARM_TRAJECTORY, "-o", tmp_path / "r.csv", "--params", params)
    assert result.exit_code == EXIT_BAD_INPUT and "expected an acceleration limit > 0" in result.stderr


def test_5_unphysical_values_are_model_warnings_in_info_and_every_run(tmp_path):
    params = tmp_path / "p.toml"
    params.write_text("[joint.joint1]\ndamping = -0.1\nfriction = -0.2\narmature = -0.3\nlower = 1.0\nupper = -1.0\n")
    expected = ["negative damping -0.1", "negative friction -0.2", "negative armature -0.3",
                "lower position limit 1 is above the upper limit -1"]
    from rnecli.loaders import load_robot

    warnings = load_robot(ARM, params).warnings
    for text in expected:
        assert any(text in w for w in warnings), warnings
    info = run("info", ARM, "--params", params)
    assert info.exit_code == 0 and all(text in info.stdout for text in expected), info.output
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "o.csv", "--params", params)
    assert result.exit_code == 0, result.output
    for text in expected:
        assert f"rnecli: warning: {ARM}: joint 'joint1': {text}" in result.stderr


def test_5_negative_fitted_friction_warns(tmp_path):
    computed = tmp_path / "computed.csv"
    assert run("torques", ARM, ARM_TRAJECTORY, "-o", computed, "--no-friction", "-q").exit_code == 0
    import pyarrow.csv as pacsv

    table = pacsv.read_csv(computed)
    columns = {name: table.column(name).to_numpy() for name in table.column_names}
    for joint in ("joint1", "joint2"):  # a measured effort with friction of the wrong sign: −3·sign(q̇)
        columns[f"effort/{joint}"] = columns[f"effort/{joint}"] - 3.0 * np.sign(columns[f"velocity/{joint}"])
    log = tmp_path / "log.csv"
    header = list(columns)
    np.savetxt(log, np.column_stack([columns[c] for c in header]), delimiter=",", header=",".join(header),
               comments="", fmt="%.17g")
    result = run("torques", ARM, log, "-o", tmp_path / "o.csv", "--no-friction", "--fit-friction", tmp_path / "f.toml")
    assert result.exit_code == 0, result.output
    assert "rnecli: warning: --fit-friction: joint 'joint1': the fitted friction is negative" in result.stderr
    assert "# warning: joint 'joint1': the fitted friction is negative" in (tmp_path / "f.toml").read_text()


def test_5_unknown_top_level_dh_key_is_an_error(tmp_path):
    robot = tmp_path / "typo.toml"
    robot.write_text('conventon = "modified"\n' + (SAMPLE_DATA / "puma560.toml").read_text())
    result = run("info", robot)
    assert result.exit_code == EXIT_BAD_INPUT
    assert "top level, field 'conventon': unknown" in result.stderr


# ----- 6. operating-system and resource errors ------------------------------------------------------

def test_6_full_disk_on_standard_output():
    with open("/dev/full", "wb") as full:
        result = subprocess.run([*RNECLI, "torques", str(ARM), str(ARM_TRAJECTORY), "-o", "-", "-q"], stdout=full,
                                stderr=subprocess.PIPE, cwd=ROOT)
    assert result.returncode == EXIT_OUTPUT
    assert result.stderr.decode().splitlines() == [
        "rnecli: error: cannot write standard output: no space left on the device (ENOSPC)"]


def test_6_closed_standard_output():
    result = subprocess.run([*RNECLI, "torques", str(ARM), str(ARM_TRAJECTORY), "-o", "-", "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=ROOT,
                            preexec_fn=lambda: os.close(1))
    assert result.returncode == EXIT_OUTPUT, result.stderr
    assert result.stderr.decode().splitlines() == [
        "rnecli: error: cannot write standard output: standard output is closed"]


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_6_file_size_limit(tmp_path, suffix):
    """`ulimit -f`: SIGXFSZ would kill the process with a core dump; it is ignored, and the EFBIG
    that the write then gets is one line, status 7, the temporary removed, an old output kept."""
    out = tmp_path / f"out{suffix}"
    out.write_bytes(b"old")

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
    result = subprocess.run([*RNECLI, "torques", str(ARM7), str(ARM7_TRAJECTORY), "-o", str(out), "-q"],
                            capture_output=True, cwd=ROOT, preexec_fn=limit)
    assert result.returncode == EXIT_OUTPUT, result.stderr
    assert result.stderr.decode().splitlines() == [
        f"rnecli: error: cannot write '{out}': file too large (a file-size limit such as `ulimit -f`?) (EFBIG)"]
    assert files(tmp_path) == [out.name] and out.read_bytes() == b"old"


def test_6_out_of_memory_is_one_line(tmp_path, monkeypatch):
    from rnecli import run as run_module

    def no_memory(*args, **kwargs):
        raise MemoryError()
    monkeypatch.setattr(run_module, "torque_chunks", no_memory)
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "o.csv")
    assert result.exit_code == EXIT_OUTPUT
    assert result.stderr.startswith("rnecli: error: out of memory") and len(result.stderr.splitlines()) == 1
    assert files(tmp_path) == []


@pytest.mark.parametrize("limit", [250_000, 300_000, 400_000, 600_000])
def test_6_address_space_limit(tmp_path, limit):
    """`ulimit -v`: shared libraries that fail to map, threads that cannot start, MemoryError —
    whichever comes first, one line and status 7 (or a success), never a traceback."""
    lines = ARM7_TRAJECTORY.read_text().splitlines()
    big = tmp_path / "in.csv"
    big.write_text("\n".join(lines[:1] + lines[1:] * 1) + "\n")

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (limit * 1024, limit * 1024))
    result = subprocess.run([*RNECLI, "torques", str(ARM7), str(big), "-o", str(tmp_path / "o.csv"), "-q"],
                            capture_output=True, cwd=ROOT, preexec_fn=cap, timeout=120)  # a hang fails
    stderr = result.stderr.decode()
    assert result.returncode in (0, EXIT_OUTPUT), stderr
    if result.returncode:
        assert len(stderr.splitlines()) == 1 and "out of memory" in stderr, stderr
        assert files(tmp_path) == ["in.csv"]
    if limit <= 300_000:  # too little for numpy and pyarrow: refused before they load (rnecli.resources)
        assert result.returncode == EXIT_OUTPUT and "MiB left under it, rnecli needs about" in stderr, stderr


def test_6_address_space_limit_with_a_rerun_recording(tmp_path):
    """The Rerun SDK reserves ~2.7 GiB of address space and aborts the process without it: under a
    smaller limit the run is refused before it loads, one line naming the recording, nothing written."""
    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (1_500_000 * 1024, 1_500_000 * 1024))
    result = subprocess.run([*RNECLI, "torques", str(ARM7), str(ARM7_TRAJECTORY), "-o", str(tmp_path / "o.csv"), "-q",
                             "--rerun", str(tmp_path / "o.rrd")], capture_output=True, cwd=ROOT, preexec_fn=cap)
    stderr = result.stderr.decode()
    assert result.returncode == EXIT_OUTPUT and len(stderr.splitlines()) == 1, stderr
    assert "o.rrd" in stderr and "the Rerun SDK reserves about" in stderr
    assert files(tmp_path) == []


@pytest.mark.parametrize("limit", [700_000, 800_000, 1_000_000, 1_600_000])
def test_6_address_space_limit_on_a_file_for_polars(tmp_path, limit):
    """A CSV large enough for polars' parser and writer, under `ulimit -v`: polars (whose library alone
    maps ~375 MiB, and which aborts the process when it cannot) is left out when it does not fit, and
    the output is the same bytes; whatever happens, status 0 or 7 with one line, never an abort."""
    rows = ARM7_TRAJECTORY.read_text().splitlines()
    header, body = rows[0], rows[1:]
    big = tmp_path / "in.csv"
    with big.open("w") as handle:
        handle.write(header + "\n")
        for rep in range(70):  # ~24 MiB: above POLARS_FROM_BYTES
            for k, row in enumerate(body):
                cells = row.split(",")
                cells[0] = repr(round((rep * len(body) + k) * 0.002, 6))
                handle.write(",".join(cells) + "\n")
    reference = tmp_path / "reference.csv"
    free = subprocess.run([*RNECLI, "torques", str(ARM7), str(big), "-o", str(reference), "-q"],
                          capture_output=True, cwd=ROOT)
    assert free.returncode == 0, free.stderr.decode()

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (limit * 1024, limit * 1024))
    out = tmp_path / "o.csv"
    result = subprocess.run([*RNECLI, "torques", str(ARM7), str(big), "-o", str(out), "-q"],
                            capture_output=True, cwd=ROOT, preexec_fn=cap, timeout=120)  # a hang fails
    stderr = result.stderr.decode()
    assert result.returncode in (0, EXIT_OUTPUT), stderr
    if result.returncode:
        assert len(stderr.splitlines()) == 1 and "out of memory" in stderr, stderr
        assert not out.exists()
    else:
        assert out.read_bytes() == reference.read_bytes()


@pytest.mark.parametrize("target", ["o.csv", "o.mcap", "rerun", "batch"])
def test_6_read_only_folder(tmp_path, monkeypatch, target):
    locked = tmp_path / "locked"
    locked.mkdir()
    read_only(monkeypatch, locked)
    args = {"o.csv": ["torques", ARM, ARM_TRAJECTORY, "-o", locked / "o.csv"],
            "o.mcap": ["torques", ARM, ARM_TRAJECTORY, "-o", locked / "o.mcap"],
            "rerun": ["torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "o.csv", "--rerun", locked / "o.rrd"],
            "batch": ["batch", ARM, ARM_TRAJECTORY, "-d", locked, "-j", "1"]}[target]
    result = run(*args)
    assert result.exit_code == EXIT_OUTPUT, result.output
    assert "read-only file system (EROFS)" in result.stderr and len(result.stderr.splitlines()) == 1
    assert files(tmp_path) == ["locked"] and files(locked) == []


# ----- 7. work known in advance is checked before allocating ----------------------------------------

def test_7_retime_refuses_too_many_samples_at_once(tmp_path):
    started = time.perf_counter()
    result = run("retime", ARM7, SAMPLE_DATA / "arm7_path.csv", "-o", tmp_path / "r.csv",
                 "--acceleration-limit", "10", "--dt", "1e-7")
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "--dt: 1e-07 s over the" in result.stderr and "samples, which would need ~" in result.stderr
    assert "GiB of memory; the limit is 2,000,000 samples" in result.stderr
    assert time.perf_counter() - started < 30 and files(tmp_path) == []


# ----- 8. a Dask scheduler that does not answer -----------------------------------------------------

@pytest.mark.parametrize("peer", ["silent", "http", "refused"])
def test_8_unreachable_scheduler_is_a_clear_line_in_bounded_time(tmp_path, peer):
    pytest.importorskip("distributed")
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    port = server.getsockname()[1]
    stop = threading.Event()
    if peer == "refused":
        server.close()
    else:
        server.listen(4)
        server.settimeout(0.2)

        def serve():
            kept = []
            while not stop.is_set():
                try:
                    connection, _ = server.accept()
                except OSError:
                    continue
                kept.append(connection)
                if peer == "http":  # another protocol: bytes Dask reads as a frame length of exabytes
                    try:
                        connection.sendall(b"HTTP/1.0 400 Bad Request\r\nServer: SimpleHTTP/0.6\r\n\r\n" * 4)
                    except OSError:
                        pass
            for connection in kept:
                connection.close()
        thread = threading.Thread(target=serve, daemon=True)
        thread.start()
    try:
        started = time.perf_counter()
        result = run_process("batch", ARM, ARM_TRAJECTORY, "-d", tmp_path / "out", "--scheduler",
                             f"tcp://127.0.0.1:{port}", "--scheduler-timeout", "2", timeout=60)
        elapsed = time.perf_counter() - started
    finally:
        stop.set()
        if peer != "refused":
            server.close()
    stderr = result.stderr.decode()
    assert result.returncode == EXIT_CLUSTER, stderr
    assert stderr.splitlines()[-1].startswith(f"rnecli: error: cannot reach the Dask scheduler at tcp://127.0.0.1:{port}")
    assert len(stderr.splitlines()) == 1 and "Traceback" not in stderr
    assert elapsed < 2 + 15  # the timeout, a second of grace, and the start-up of a loaded machine


# ----- 10. non-UTF-8 TOML ---------------------------------------------------------------------------

def test_10_non_utf8_toml(tmp_path):
    robot = tmp_path / "bin.toml"
    robot.write_bytes(b'name = "caf\xe9"\n')
    result = run("info", robot)
    assert result.exit_code == EXIT_BAD_INPUT
    assert result.stderr.splitlines() == [f"rnecli: error: {robot}: not UTF-8 text at byte 11 (0xe9); "
                                          "expected a TOML file"]
    params = tmp_path / "p.toml"
    params.write_bytes(bytes(range(256)))
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "o.csv", "--params", params)
    assert result.exit_code == EXIT_BAD_INPUT and "not UTF-8 text at byte 128 (0x80)" in result.stderr


# ----- 11. deep trees without recursion -------------------------------------------------------------

def chain_urdf(n: int, *, fixed_child_first: bool = False) -> str:
    inertial = ('<inertial><mass value="0.1"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" '
                'izz="0.001"/></inertial>')
    links = ['<link name="l0"/>'] + [f'<link name="l{i}">{inertial}</link>' for i in range(1, n + 1)]
    kind = "fixed" if fixed_child_first else "revolute"
    extra = '<axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="100" velocity="10"/>' if kind == "revolute" else ""
    joints = [f'<joint name="j{i}" type="{kind}"><parent link="l{i - 1}"/><child link="l{i}"/>'
              f'<origin xyz="0 0 0.01"/>{extra}</joint>' for i in range(1, n + 1)]
    if fixed_child_first:
        links.reverse()
        joints.reverse()
        links.append(f'<link name="tip">{inertial}</link>')
        joints.append(f'<joint name="tip" type="revolute"><parent link="l{n}"/><child link="tip"/>'
                      '<axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="100" velocity="10"/></joint>')
    return f'<robot name="deep">{"".join(links)}{"".join(joints)}</robot>'


@pytest.fixture
def shallow_stack():
    """A recursion limit far below the trees' depth: any walk that recurses per joint fails."""
    import inspect

    previous = sys.getrecursionlimit()
    sys.setrecursionlimit(len(inspect.stack()) + 220)
    yield
    sys.setrecursionlimit(previous)


def test_11_deep_trees_are_walked_iteratively(tmp_path):
    from rnecli.dynamics import inverse_dynamics
    from rnecli.loaders import load_robot

    (tmp_path / "chain.urdf").write_text(chain_urdf(300))
    (tmp_path / "fixed.urdf").write_text(chain_urdf(1500, fixed_child_first=True))
    import inspect

    previous = sys.getrecursionlimit()
    sys.setrecursionlimit(len(inspect.stack()) + 150)
    try:
        fixed = load_robot(tmp_path / "fixed.urdf")
        chain = load_robot(tmp_path / "chain.urdf")
        q = np.full((3, chain.dof), 0.01)
        tau = inverse_dynamics(chain, q, np.zeros_like(q), np.zeros_like(q), gravity=(0, 0, -9.81)).tau
    finally:
        sys.setrecursionlimit(previous)
    assert fixed.dof == 1 and np.isclose(fixed.total_mass, 1500 * 0.1 + 0.1)
    # The chain, nearly straight up along z under gravity −z with revolute y axes: joint 1 holds the
    # moment of every body's weight about it, m g Σ x_k (x_k the bodies' horizontal offsets).
    assert tau.shape == (3, 300) and np.all(np.isfinite(tau))
    import pinocchio as pin

    pmodel = pin.buildModelFromXML(chain_urdf(300))
    data = pmodel.createData()
    expected = pin.rnea(pmodel, data, q[0], np.zeros(300), np.zeros(300))
    assert np.allclose(tau[0], expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())


# ----- 13. messages ---------------------------------------------------------------------------------

def test_13_robot_without_a_name(tmp_path):
    robot = tmp_path / "noname.urdf"
    robot.write_text(ARM.read_text().replace('<robot name="planar_2link"', "<robot", 1))
    assert '<robot name=' not in robot.read_text()
    result = run("info", robot)
    assert result.exit_code == EXIT_BAD_INPUT
    assert result.stderr.splitlines() == [f"rnecli: error: {robot}: <robot>: missing attribute 'name' "
                                          "(expected <robot name=\"...\">)"]


def test_13_retime_checks_the_output_folder_before_retiming(tmp_path, monkeypatch):
    from rnecli import run as run_module

    def never(*args, **kwargs):
        raise AssertionError("retimed before the output folder was checked")
    monkeypatch.setattr(run_module, "retime_path", never)
    result = run("retime", ARM7, SAMPLE_DATA / "arm7_path.csv", "-o", tmp_path / "missing" / "r.csv",
                 "--acceleration-limit", "10")
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "cannot write: folder" in result.stderr and "does not exist" in result.stderr


def test_13_mcap_same_stamp_message_shows_plain_numbers(tmp_path):
    from test_mcap import JOINTS, ROBOT, write_ros2_mcap

    names = JOINTS
    messages = [("/joint_states", 1_000_000_000, 1_000_000_000, names, [0.0] * 7, [], []),
                ("/joint_states", 1_000_000_000, 1_000_000_001, names, [0.5] + [0.0] * 6, [], []),
                ("/joint_states", 2_000_000_000, 2_000_000_000, names, [0.0] * 7, [], [])]
    bag = tmp_path / "bag.mcap"
    write_ros2_mcap(bag, messages)
    result = run("torques", ROBOT, bag, "-o", tmp_path / "o.csv")
    assert result.exit_code == EXIT_BAD_INPUT, result.output
    assert "(0.0 and 0.5)" in result.stderr and "np.float64" not in result.stderr


# ----- issue 16, item 4: one status rule for the same failure everywhere ----------------------------

def test_16_4_the_same_failure_gets_the_same_status(tmp_path):
    """2: the command line's own form (an unknown output extension included); 3: a path that is
    missing or the wrong kind (a folder for a file, a missing output folder) — for -o and --report
    alike, inputs and outputs alike; 7: the operating system refuses (tests above)."""
    cases = {
        EXIT_USAGE: [["torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "x.txt"],
                     ["retime", ARM, ARM_TRAJECTORY, "-o", tmp_path / "x.txt"]],
        EXIT_BAD_INPUT: [["torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "no" / "x.csv"],
                         ["torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "x.csv", "--report", tmp_path / "no" / "r.json"],
                         ["torques", ARM, tmp_path / "missing.csv", "-o", tmp_path / "x.csv"],
                         ["torques", ARM, tmp_path, "-o", tmp_path / "x.csv"],
                         ["torques", tmp_path, ARM_TRAJECTORY, "-o", tmp_path / "x.csv"],
                         ["torques", ARM, ARM_TRAJECTORY, "-o", tmp_path],
                         ["info", tmp_path],
                         ["batch", ARM, ARM_TRAJECTORY, "-d", ARM_TRAJECTORY]],
    }
    for status, commands in cases.items():
        for args in commands:
            result = run(*args)
            assert result.exit_code == status, (args, result.output)
    assert files(tmp_path) == []
