"""Start-up of small runs (issue 17): what a cached run imports, and the helpers that keep it light.

A cached run (the model from rnecli's model cache) must not import the URDF parser's stack
(yourdfpy, trimesh, scipy) nor libraries the run does not use; an MCAP run with regular JointState
messages does not import mcap-ros2-support's generic decoder. Checked in a fresh interpreter, as
the console script starts."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import SAMPLE_DATA
from rnecli.io import _median

HEAVY = ("yourdfpy", "trimesh", "scipy", "toppra", "rerun", "polars", "pandas", "matplotlib", "dask", "rosbags",
         "numpy.ma", "mcap_ros2")

PROBE = """
import json, sys
from rnecli.cli import main
try:
    main.main(sys.argv[1:])
except SystemExit as exit:
    status = exit.code
print(json.dumps([status, sorted(sys.modules)]))
"""


def imported_by(args, tmp_path):
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    env.pop("RNECLI_NO_CACHE", None)
    command = [sys.executable, "-c", PROBE, *[str(a) for a in args]]
    subprocess.run(command, env=env, check=True, capture_output=True)  # fills the model cache
    result = subprocess.run(command, env=env, check=True, capture_output=True, text=True)
    status, modules = json.loads(result.stdout.strip().splitlines()[-1])
    assert status in (0, None)
    return set(modules)


def heavy(modules):
    return sorted(m for m in modules if m in HEAVY or m.split(".")[0] in HEAVY)


def test_cached_csv_run_imports_nothing_heavy(tmp_path):
    modules = imported_by(["torques", SAMPLE_DATA / "arm7.urdf", SAMPLE_DATA / "arm7_trajectory.csv",
                           "-o", tmp_path / "out.csv", "-q"], tmp_path)
    assert heavy(modules) == []
    # pyarrow's CSV reader and writer, yes; not pyarrow.compute (~65 ms of wrappers made at import:
    # the writer calls the compiled functions, rnecli.io.csv._compute_functions)
    assert "pyarrow.csv" in modules and "pyarrow.compute" not in modules
    # nor the retiming (only with --retime)
    assert "rnecli.retime" not in modules and "rnecli.cli.retime" not in modules


def test_cached_mcap_run_imports_nothing_heavy(tmp_path):
    from mcap.writer import Writer

    from rnecli.io.jointstate import JOINT_STATE, JOINT_STATE_MSGDEF, encode_joint_states

    source = tmp_path / "in.mcap"
    joints = [f"arm7_joint{i}" for i in range(1, 8)]
    n = 50
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    q = np.sin(np.arange(n)[:, None] * 0.01 + np.arange(7))
    payloads = encode_joint_states(stamps, joints, q, np.cos(q), q)
    with open(source, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema(JOINT_STATE, "ros2msg", JOINT_STATE_MSGDEF.encode())
        channel = writer.register_channel("/joint_states", "cdr", schema)
        for i in range(n):
            writer.add_message(channel, int(stamps[i]), payloads[i].tobytes(), int(stamps[i]), i)
        writer.finish()
    modules = imported_by(["torques", SAMPLE_DATA / "arm7.urdf", source, "-o", tmp_path / "out.mcap", "-q"],
                          tmp_path)
    # numpy.ma too: the MCAP reader and writer use io.jointstate.distinct, not np.unique (which imports it)
    assert heavy(modules) == []
    assert "rnecli.io.mcap.results" in modules  # the run did write MCAP (with /tf)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 10, 2501])
def test_median_is_numpys_bit_for_bit(n):
    rng = np.random.default_rng(n)
    for scale in (1e-9, 1.0, 1e9):
        values = rng.normal(size=n) * scale
        assert _median(values) == float(np.median(values))
    values[n // 2] = np.nan
    assert np.isnan(_median(values))


@pytest.mark.parametrize("seed", range(4))
def test_distinct_is_numpys_unique(seed):
    from rnecli.io.jointstate import distinct

    rng = np.random.default_rng(seed)
    for values in (rng.integers(0, 5, size=100), rng.integers(-10**12, 10**12, size=7), np.array([], np.int64),
                   np.array([3]), rng.integers(0, 3, size=(4, 5))):
        unique, inverse = np.unique(values, return_inverse=True)
        ours, ours_inverse = distinct(values, return_inverse=True)
        assert np.array_equal(ours, unique) and ours.dtype == unique.dtype
        assert np.array_equal(ours_inverse, inverse.reshape(-1))
        assert np.array_equal(distinct(values), unique)


GC_PROBE = """
import atexit, gc, json, sys
from rnecli.cli import main
seen = {}
import rnecli.resources as resources
resume = resources.resume_garbage_collection
def watched():
    seen.setdefault("paused_until_resumed", not gc.isenabled())
    seen.setdefault("first_resumed_by", sys._getframe(1).f_code.co_name)
    resume()
resources.resume_garbage_collection = watched
import rnecli.run
rnecli.run.resume_garbage_collection = watched
atexit.register(lambda: print(json.dumps({**seen, "enabled_at_exit": gc.isenabled(),
                                           "frozen": gc.get_freeze_count()})))
main()
"""


@pytest.mark.parametrize("command", ["torques", "torques --retime", "info"])
def test_the_collector_pauses_for_start_up_only(tmp_path, command):
    """The console command runs its start-up with the cyclic collector off, and turns it back on
    (the start-up's objects frozen) after torques' first chunk, before torques --retime retimes its
    path, or when another command is chosen."""
    robot = SAMPLE_DATA / "arm7.urdf"
    args = {"torques": ["torques", robot, SAMPLE_DATA / "arm7_trajectory.csv", "-o", tmp_path / "out.csv", "-q"],
            "torques --retime": ["torques", robot, SAMPLE_DATA / "arm7_path.csv", "--retime",
                                 "--acceleration-limit", "10", "-o", tmp_path / "out.csv", "-q"],
            "info": ["info", robot]}[command]
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    result = subprocess.run([sys.executable, "-c", GC_PROBE, *map(str, args)], env=env, capture_output=True,
                            text=True, check=True)
    seen = json.loads(result.stdout.strip().splitlines()[-1])
    resumer = {"torques": "run_torques", "torques --retime": "torques", "info": "resolve_command"}[command]
    assert seen == {"paused_until_resumed": True, "first_resumed_by": resumer, "enabled_at_exit": True,
                    "frozen": seen["frozen"]}
    assert seen["frozen"] > 10_000  # the imports' objects, out of later collections


def test_the_collector_is_left_as_the_caller_set_it():
    """Without the console command's pause, resume changes nothing (a library caller's collector is
    its own); a collector the user turned off stays off through a pause and a resume."""
    import gc

    from rnecli import resources

    assert gc.isenabled()
    frozen = gc.get_freeze_count()
    resources.resume_garbage_collection()
    assert gc.isenabled() and gc.get_freeze_count() == frozen
    gc.disable()
    try:
        resources.pause_garbage_collection()
        resources.resume_garbage_collection()
        assert not gc.isenabled() and gc.get_freeze_count() == frozen
    finally:
        gc.enable()
