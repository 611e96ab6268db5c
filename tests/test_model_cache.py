"""The model cache (rnecli/loaders/cache.py): a cached model is the built model bit for bit, the
key follows the files' content, bad entries are ignored and replaced, and it can be turned off."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import threading
import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA, sample_robots

import rnecli.loaders as loaders
from rnecli.cli import main
from rnecli.loaders import cache


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    """A fresh, empty cache folder for one test."""
    home = tmp_path / "xdg"
    monkeypatch.setenv("XDG_CACHE_HOME", str(home))
    monkeypatch.delenv(cache.ENVIRONMENT_OFF, raising=False)
    return home / "rnecli"


def entries(folder):
    return sorted(folder.glob("model-*.json")) if folder.is_dir() else []


def assert_identical(a, b, where="model"):
    """Independent of the cache's own comparison: types, dtypes, shapes and bytes, recursively."""
    assert type(a) is type(b), where
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), where
        assert a.flags.writeable == b.flags.writeable, where
    elif dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            assert_identical(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            assert_identical(x, y, f"{where}[{k}]")
    elif hasattr(a, "items"):
        assert list(a) == list(b), where
        for k in a:
            assert_identical(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, float):
        assert a.hex() == b.hex() or (a != a and b != b), where
    else:
        assert a == b, where


@pytest.mark.parametrize("robot", sample_robots(".urdf", ".toml"), ids=lambda p: p.name)
def test_cached_model_is_the_built_model_bit_for_bit(robot, cache_home):
    built = loaders.build_robot(robot)
    first = loaders.load_robot(robot)  # a miss: built and stored
    assert len(entries(cache_home)) == 1
    second = loaders.load_robot(robot)  # a hit
    assert_identical(built, first)
    assert_identical(built, second)
    assert second is not first


def test_params_are_part_of_the_key(tmp_path, cache_home):
    params = tmp_path / "params.toml"
    params.write_text('[joint.arm7_joint1]\ndamping = 0.5\n')
    robot = SAMPLE_DATA / "arm7.urdf"
    plain = loaders.load_robot(robot)
    with_params = loaders.load_robot(robot, params)
    assert with_params.damping[0] == 0.5 and plain.damping[0] != 0.5
    params.write_text('[joint.arm7_joint1]\ndamping = 0.25\n')  # same name, new content: a new entry
    changed = loaders.load_robot(robot, params)
    assert changed.damping[0] == 0.25
    assert len(entries(cache_home)) == 3
    assert_identical(changed, loaders.build_robot(robot, params))


def test_a_changed_robot_file_is_a_miss(tmp_path, cache_home):
    robot = tmp_path / "arm.urdf"
    text = (SAMPLE_DATA / "arm7.urdf").read_text()
    robot.write_text(text)
    before = loaders.load_robot(robot)
    robot.write_text(text.replace('<mass value="', '<mass value="1', 1))
    after = loaders.load_robot(robot)
    assert not np.array_equal(before.mass, after.mass)
    assert_identical(after, loaders.build_robot(robot))


def test_a_hit_does_not_build(cache_home, monkeypatch):
    robot = SAMPLE_DATA / "arm7.urdf"
    expected = loaders.load_robot(robot)

    def fail(*args, **kwargs):
        raise AssertionError("built again")

    monkeypatch.setattr(loaders, "build_robot", fail)
    assert_identical(expected, loaders.load_robot(robot))
    with pytest.raises(AssertionError, match="built again"):
        loaders.load_robot(robot, cache=False)
    monkeypatch.setenv(cache.ENVIRONMENT_OFF, "1")
    with pytest.raises(AssertionError, match="built again"):
        loaders.load_robot(robot)


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty", "other key", "planted class"])
def test_a_bad_entry_is_ignored_and_replaced(damage, cache_home):
    robot = SAMPLE_DATA / "torso_two_arms.urdf"
    expected = loaders.build_robot(robot)
    loaders.load_robot(robot)
    (entry,) = entries(cache_home)
    data = entry.read_bytes()
    head, _, body = data.partition(b"\n")
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":
        k = len(head) + 1 + len(body) // 2
        data = data[:k] + bytes([data[k] ^ 0x01]) + data[k + 1:]
    elif damage == "garbage":
        data = os.urandom(4096)
    elif damage == "empty":
        data = b""
    elif damage == "other key":
        header = json.loads(head)
        header["key"] = "0" * 64
        data = json.dumps(header).encode() + b"\n" + body
    else:  # a well-formed entry naming a class outside rnecli: never instantiated
        import hashlib

        planted = json.dumps({"model": {"__dc__": "subprocess:Popen", "fields": {"args": ["true"]}},
                              "warnings": []}).encode()
        header = json.loads(head)
        header["sha256"] = hashlib.sha256(planted).hexdigest()
        data = json.dumps(header).encode() + b"\n" + planted
    entry.write_bytes(data)
    assert_identical(expected, loaders.load_robot(robot))
    assert entry.read_bytes().partition(b"\n")[2] == body  # replaced by a good entry


def test_an_unwritable_cache_folder_is_no_failure(tmp_path, monkeypatch):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    robot = SAMPLE_DATA / "arm7.urdf"
    assert_identical(loaders.build_robot(robot), loaders.load_robot(robot))


def test_relative_xdg_cache_home_is_ignored(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/folder")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert cache.cache_folder() == tmp_path / ".cache" / "rnecli"


def test_bad_robot_files_still_fail_as_before(tmp_path, cache_home):
    from rnecli.errors import InputError

    with pytest.raises(InputError, match="no such file"):
        loaders.load_robot(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'></joint></robot>")
    for _ in range(2):  # nothing is cached for a file that fails
        with pytest.raises(InputError, match="expected a <parent"):
            loaders.load_robot(bad)
    assert entries(cache_home) == []


def test_loader_warnings_are_replayed_on_a_hit(cache_home, monkeypatch):
    robot = SAMPLE_DATA / "planar_2link.urdf"
    original = loaders.build_robot

    def noisy(path, params=None, **options):
        warnings.warn("the loader noticed something", UserWarning, stacklevel=2)
        return original(path, params, **options)

    monkeypatch.setattr(loaders, "build_robot", noisy)
    for _ in range(2):  # the miss, then the hit: the same warning each time
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            loaders.load_robot(robot)
        assert [(w.category, str(w.message)) for w in caught] == [(UserWarning, "the loader noticed something")]


def test_concurrent_stores_leave_one_good_entry(cache_home):
    robot = SAMPLE_DATA / "torso_two_arms.urdf"
    expected = loaders.build_robot(robot)
    key = cache._key((robot, None), {})
    entry = cache_home / f"model-{key}.json"
    errors = []

    def store():
        try:
            for _ in range(20):
                cache._store(entry, key, expected, [])
                found = cache._load(entry, key)
                assert found is not None  # a reader sees a whole entry, never a partial one
        except BaseException as error:  # noqa: BLE001 — reported below
            errors.append(error)

    threads = [threading.Thread(target=store) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert entries(cache_home) == [entry]
    assert not list(cache_home.glob(".*partial"))


def _cli(*args):
    result = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    return result.exit_code, result.output


@pytest.mark.parametrize("robot", ["puma560.toml", "arm7.urdf"])
def test_torques_output_identical_with_and_without_cache(robot, tmp_path, cache_home):
    trajectory = SAMPLE_DATA / ("puma560_trajectory.csv" if robot.startswith("puma") else "arm7_trajectory.csv")
    runs = {}
    for name, extra in (("uncached", ["--no-cache"]), ("miss", []), ("hit", [])):
        out = tmp_path / f"{name}.csv"
        code, text = _cli("torques", SAMPLE_DATA / robot, trajectory, "-o", out, "--wrenches", *extra)
        assert code == 0, text
        runs[name] = (out.read_bytes(), text.replace(str(out), "OUT").split("wrote")[0])
        if name == "uncached":
            assert entries(cache_home) == []
    assert runs["uncached"] == runs["miss"] == runs["hit"]  # the warnings (puma560 has two) included
    assert len(entries(cache_home)) == 1


def test_info_no_cache_writes_no_entry(cache_home):
    code, text = _cli("info", SAMPLE_DATA / "arm7.urdf", "--no-cache")
    assert code == 0 and entries(cache_home) == []
    assert _cli("info", SAMPLE_DATA / "arm7.urdf") == (code, text)
    assert _cli("info", SAMPLE_DATA / "arm7.urdf") == (code, text)
    assert len(entries(cache_home)) == 1


def test_a_hit_imports_no_urdf_parser(cache_home):
    """What makes a small run fast: on a hit, yourdfpy (trimesh, scipy) is not imported."""
    code = ("import sys; from rnecli.loaders import load_robot; load_robot(sys.argv[1]); "
            "print(sorted(m for m in ('yourdfpy', 'trimesh', 'scipy') if m in sys.modules))")
    env = dict(os.environ, XDG_CACHE_HOME=str(cache_home.parent))
    runs = [subprocess.run([sys.executable, "-c", code, str(SAMPLE_DATA / "arm7.urdf")], env=env, check=True,
                           capture_output=True, text=True).stdout.strip() for _ in range(2)]
    assert runs[0] != "[]" and runs[1] == "[]"
