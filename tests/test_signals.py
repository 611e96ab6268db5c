"""Signals and the way out (issue 15, items 3 and 12): SIGTERM and SIGHUP act as Ctrl-C (nothing
partial is left; status 128 + the signal), worker processes die with their parent even when it is
killed outright (SIGKILL), shared memory is unlinked, and an early error exits with its status every
time (no abort from native threads during the interpreter's finalisation).

The long version of the exit-order loop (200 repetitions under CPU load) is
``bench/hostile_exit_loop.py``."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, SAMPLE_DATA
from rnecli.errors import EXIT_BAD_INPUT, EXIT_HANGUP, EXIT_TERMINATED

ARM7 = SAMPLE_DATA / "arm7.urdf"
RNECLI = [sys.executable, "-m", "rnecli.cli"]
JOINTS = [f"arm7_joint{i}" for i in range(1, 8)]

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux signals and /proc")


@pytest.fixture(scope="module")
def long_log(tmp_path_factory) -> Path:
    """A trajectory long enough to be caught mid-run (~2 s of work on an idle machine)."""
    path = tmp_path_factory.mktemp("signals") / "long.csv"
    t = np.arange(150_000) * 1e-3
    q = np.sin(np.outer(t, np.arange(1, 8) * 0.3))
    np.savetxt(path, np.column_stack([t, q]), delimiter=",", comments="", fmt="%.9g",
               header=",".join(["time"] + [f"position/{j}" for j in JOINTS]))
    return path


def partials(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.endswith(".partial")]


def start(*args, cwd=ROOT) -> subprocess.Popen:
    return subprocess.Popen([*RNECLI, *map(str, args)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=cwd)


def wait_for(condition, timeout=60.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return False


def children(pid: int) -> list[int]:
    """The direct children of ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def descendants(pid: int) -> list[int]:
    """Children, grandchildren... (workers forked from a forkserver are its children, not ours)."""
    out, todo = [], [pid]
    while todo:
        for child in children(todo.pop()):
            out.append(child)
            todo.append(child)
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("suffix, signum, status", [
    (".csv", signal.SIGTERM, EXIT_TERMINATED), (".csv", signal.SIGHUP, EXIT_HANGUP),
    (".mcap", signal.SIGTERM, EXIT_TERMINATED)])
def test_3_sigterm_and_sighup_leave_nothing_partial(tmp_path, long_log, suffix, signum, status):
    out = tmp_path / f"out{suffix}"
    process = start("torques", ARM7, long_log, "-o", out, "-q", "--chunk-size", "2000")
    try:
        assert wait_for(lambda: partials(tmp_path) or process.poll() is not None), "no temporary appeared"
        assert process.poll() is None, process.communicate()
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == status, stderr.decode()
    name = signal.Signals(signum).name
    assert stderr.decode().splitlines() == [f"rnecli: interrupted ({name}); no partial output was kept"]
    assert list(tmp_path.iterdir()) == []


def slot_names(pid: int) -> set[str]:
    """The shared-memory segments (``/dev/shm/psm_*``) that process ``pid`` maps."""
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return set()
    return {line.rsplit("/", 1)[1] for line in maps.splitlines() if "/dev/shm/psm_" in line}


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_3_workers_and_shared_memory_do_not_outlive_the_run(tmp_path, long_log, signum):
    out = tmp_path / "out.csv"
    process = start("torques", ARM7, long_log, "-o", out, "-q", "--threads", "2", "--chunk-size", "2000")
    try:
        assert wait_for(lambda: partials(tmp_path) or process.poll() is not None)
        assert process.poll() is None, process.communicate()
        kids = descendants(process.pid)
        slots = slot_names(process.pid)
        assert kids and slots, "a worker and its shared-memory slot should be running"
        process.send_signal(signum)
        process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert wait_for(lambda: not any(alive(k) for k in kids), timeout=15), \
        [Path(f"/proc/{k}/cmdline").read_bytes() for k in kids if alive(k)]
    assert wait_for(lambda: not any((Path("/dev/shm") / s).exists() for s in slots), timeout=15), slots
    if signum == signal.SIGTERM:
        assert list(tmp_path.iterdir()) == []
    else:  # SIGKILL: only a recognisable temporary may remain, and the next run removes it
        assert all(p.name.startswith(".out.csv.") for p in tmp_path.iterdir())
        done = subprocess.run([*RNECLI, "torques", str(ARM7), str(SAMPLE_DATA / "arm7_trajectory.csv"), "-o",
                               str(out), "-q"], cwd=ROOT, capture_output=True)
        assert done.returncode == 0, done.stderr
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "out.csv.meta.json"]


def test_3_batch_workers_die_with_a_killed_parent(tmp_path, long_log):
    logs = tmp_path / "logs"
    logs.mkdir()
    for k in range(3):
        os.link(long_log, logs / f"log{k}.csv")
    out = tmp_path / "out"
    process = start("batch", ARM7, logs, "-d", out, "-j", "2", "-q")
    try:
        assert wait_for(lambda: out.is_dir() and any(p.name.startswith(".log") for p in partials(out))
                        or process.poll() is not None)
        assert process.poll() is None, process.communicate()
        kids = descendants(process.pid)
        assert kids
        process.kill()
        process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert wait_for(lambda: not any(alive(k) for k in kids), timeout=15)
    time.sleep(0.5)
    before = sorted(p.name for p in out.iterdir())
    time.sleep(1.0)  # nothing is written any more
    assert sorted(p.name for p in out.iterdir()) == before


def test_12_early_errors_exit_with_their_status_every_time_under_load(tmp_path):
    """The intermittent abort ("terminate called without an active exception", status 134) on early
    error paths while the CPUs are busy. A short loop here; 200 runs: bench/hostile_exit_loop.py."""
    no_joint = tmp_path / "nojoint.csv"
    no_joint.write_text("time,position/nothing\n0,0\n0.1,0\n0.2,0\n")
    inf = tmp_path / "inf.csv"
    inf.write_text("time," + ",".join(f"position/{j}" for j in JOINTS) + "\n0," + ",".join(["0"] * 7)
                   + "\n0.1,inf," + ",".join(["0"] * 6) + "\n")
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])]  # one busy core of two
    try:
        statuses = []
        for k in range(4):
            trajectory = (no_joint, inf)[k % 2]
            result = subprocess.run([*RNECLI, "torques", str(ARM7), str(trajectory), "-o", str(tmp_path / "o.csv"),
                                     "--threads", "2"], capture_output=True, cwd=ROOT, timeout=120)
            statuses.append(result.returncode)
            assert b"terminate called" not in result.stderr and len(result.stderr.splitlines()) == 1, result.stderr
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()
    assert statuses == [EXIT_BAD_INPUT] * 4
