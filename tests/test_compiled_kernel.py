"""The compiled kernel (rnecli.dynamics.compiled): the numpy kernel's results bit for bit, and every way
of not having one (no compiler, a failing one, a wrong one, a corrupt or missing cache) ends in the
numpy kernel with the same results.

The oracle here is the numpy kernel itself (``RNECLI_KERNEL=numpy``), which the rest of the suite
checks against Pinocchio and closed forms: equality is exact (``array_equal`` on the bits), since the
compiled kernel does the same IEEE operations in the same order. Needs a C compiler (``cc``).
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, SAMPLE_DATA, kernel_variant
from rnecli.dynamics import BaseMotion, compiled, rnea
from rnecli.dynamics.plan import plan_for
from rnecli.dynamics.recursion import base_acceleration, kernel
from rnecli.loaders import load_robot

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")
FLOATING = ROOT / "tests" / "data" / "floating"


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cache folder of the test's own, and a process that knows no compiled kernel yet."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("RNECLI_NO_CACHE", raising=False)
    monkeypatch.delenv("CC", raising=False)
    compiled.forget()
    yield tmp_path / "xdg" / "rnecli" / "kernels"
    compiled.forget()


def _bits_equal(a, b) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a.view(np.int64), b.view(np.int64))


def _both(monkeypatch, call):
    """``call()`` with the numpy kernel, then compiled (built and waited for): both results."""
    monkeypatch.setenv("RNECLI_KERNEL", "numpy")
    reference = call()
    monkeypatch.setenv("RNECLI_KERNEL", "compiled")
    return reference, call()


def _motion(rng, T, n):
    q = rng.uniform(-np.pi, np.pi, (T, n))
    q[:5] = 0.0  # tan(0) = 0, cos = 1 exactly
    q[5:10] = [np.pi / 2] * n if n else q[5:10]
    return q, rng.normal(size=(T, n)) * 2.0, rng.normal(size=(T, n)) * 5.0


@pytest.mark.parametrize("robot", ["arm7.urdf", "gantry_prismatic.urdf", "torso_two_arms.urdf", "puma560.toml"])
@pytest.mark.parametrize("variant", ["plain", "loads", "gravity series"])
def test_bit_identical_on_fixed_base_robots(cache, monkeypatch, robot, variant):
    model = load_robot(SAMPLE_DATA / robot)
    n = model.n_joints
    rng = np.random.default_rng(7)
    T = 4 * 1024 + 3  # a partial vector at the end, and several blocks
    q, qd, qdd = _motion(rng, T, n)
    kwargs = kernel_variant(rng, T, n, variant)
    for wrenches in (True, False):
        reference, ours = _both(monkeypatch,
                                lambda w=wrenches: rnea(model, q, qd, qdd, wrenches=w, block=1024, **kwargs))
        for a, b in zip(reference, ours):
            assert (a is None) == (b is None)
            if a is not None:
                assert _bits_equal(a, b)
    key = (base_acceleration(kwargs.get("gravity", (0.0, 0.0, -9.81))), variant == "loads", False)
    assert compiled.status(kernel(plan_for(model), *key)).startswith("compiled kernel")


def test_bit_identical_with_a_floating_base_and_strided_inputs(cache, monkeypatch):
    """solo12 floating: the base's coordinates come as column parts; the joint columns are views into a
    wider table (a CSV's columns), not contiguous arrays."""
    model = load_robot(FLOATING / "solo12.urdf").with_floating_base()
    n = model.n_joints
    rng = np.random.default_rng(11)
    T = 3 * 1024 + 1
    table = rng.normal(size=(T, 3 * n + 5))
    q, qd, qdd = table[:, 1:1 + n], table[:, 1 + n:1 + 2 * n], table[:, 1 + 2 * n:1 + 3 * n]
    quat = rng.normal(size=(T, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    w, dw, a, p, v = (rng.normal(size=(T, 3)) for _ in range(5))
    base = BaseMotion(quat, w, a, dw, position=p, linear_velocity=v)
    reference, ours = _both(monkeypatch, lambda: rnea(model, q, qd, qdd, base=base, block=1000))
    for x, y in zip(reference, ours):
        assert _bits_equal(x, y)


def test_non_float64_input_falls_back_to_numpy(cache, monkeypatch):
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    rng = np.random.default_rng(3)
    q, qd, qdd = (x.astype(np.float32) for x in _motion(rng, 2048, model.n_joints))
    reference, ours = _both(monkeypatch, lambda: rnea(model, q, qd, qdd))
    for a, b in zip(reference, ours):
        assert _bits_equal(a, b)


def test_threads_use_the_cached_library(cache, monkeypatch):
    """Worker processes (threads ≥ 2) find the library the parent built, and agree bit for bit."""
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    rng = np.random.default_rng(5)
    q, qd, qdd = _motion(rng, 40_000, model.n_joints)
    reference, ours = _both(monkeypatch, lambda: rnea(model, q, qd, qdd, threads=2, block=2048))
    for a, b in zip(reference, ours):
        assert _bits_equal(a, b)
    assert len(list(cache.glob("*.so"))) == 1


def test_auto_builds_in_the_background_only_for_long_work(cache, monkeypatch):
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    rng = np.random.default_rng(9)
    q, qd, qdd = _motion(rng, 2048, model.n_joints)
    monkeypatch.setenv("RNECLI_KERNEL", "auto")
    expected = rnea(model, q, qd, qdd, wrenches=False)[0]
    assert not cache.exists() or not list(cache.iterdir())  # a small call never invokes the compiler
    monkeypatch.setattr(compiled, "COMPILE_WORK", 1.0)
    monkeypatch.setattr(compiled, "MIN_WORK", 1.0)
    k = kernel(plan_for(model), base_acceleration((0.0, 0.0, -9.81)), False, False)
    deadline = time.monotonic() + 120
    while not compiled.status(k).startswith("compiled kernel"):
        assert _bits_equal(rnea(model, q, qd, qdd, wrenches=False)[0], expected)
        assert time.monotonic() < deadline, compiled.status(k)
        time.sleep(0.05)
    assert _bits_equal(rnea(model, q, qd, qdd, wrenches=False)[0], expected)
    assert sorted(p.suffix for p in cache.iterdir()) == [".so"]  # no lock, partial file or error left


def _fake_compiler(folder: Path, script: str) -> str:
    path = folder / "fake-cc"
    path.write_text("#!/bin/sh\n" + textwrap.dedent(script))
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return str(path)


@pytest.mark.parametrize("compiler, reason", [
    ("/nonexistent/cc", "no C compiler"),
    ("false", "the C compiler failed"),
])
def test_without_a_working_compiler_the_numpy_kernel_is_used(cache, monkeypatch, compiler, reason):
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    rng = np.random.default_rng(2)
    q, qd, qdd = _motion(rng, 2048, model.n_joints)
    monkeypatch.setenv("RNECLI_KERNEL", "numpy")
    expected = rnea(model, q, qd, qdd)
    monkeypatch.setenv("CC", compiler)
    monkeypatch.setenv("RNECLI_KERNEL", "compiled")
    with pytest.warns(RuntimeWarning, match=reason):
        got = rnea(model, q, qd, qdd)
    for a, b in zip(expected, got):
        assert _bits_equal(a, b)
    monkeypatch.setenv("RNECLI_KERNEL", "auto")  # auto: silent
    monkeypatch.setattr(compiled, "COMPILE_WORK", 1.0)
    monkeypatch.setattr(compiled, "MIN_WORK", 1.0)
    compiled.forget()
    for a, b in zip(expected, rnea(model, q, qd, qdd)):
        assert _bits_equal(a, b)


def test_a_wrong_library_is_set_aside_by_the_bit_check(cache, monkeypatch, tmp_path):
    """A "compiler" that builds something else (one sign flipped): the self-check refuses it, marks it
    bad, and the numpy kernel's results come out; a later process does not try it again."""
    cc = _fake_compiler(tmp_path, """
        for a in "$@"; do case "$a" in *.c) src="$a";; esac; done
        sed -i '0,/(0x1/s//(-0x1/' "$src"
        exec cc "$@"
    """)
    monkeypatch.setenv("CC", cc)
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    rng = np.random.default_rng(4)
    q, qd, qdd = _motion(rng, 2048, model.n_joints)
    with pytest.warns(RuntimeWarning, match="bit-identity check"):
        reference, ours = _both(monkeypatch, lambda: rnea(model, q, qd, qdd, wrenches=False))
    assert _bits_equal(reference[0], ours[0])
    k = kernel(plan_for(model), base_acceleration((0.0, 0.0, -9.81)), False, False)
    assert "bit-identity check" in compiled.status(k)
    assert list(cache.glob("*.bad"))
    compiled.forget()
    with pytest.warns(RuntimeWarning, match="bit-identity check"):
        assert _bits_equal(rnea(model, q, qd, qdd, wrenches=False)[0], reference[0])
    assert "bit-identity check" in compiled.status(k)


def test_a_corrupt_cached_library_is_rebuilt(cache, monkeypatch, tmp_path):
    """A truncated or foreign file under a library's name (replaced, as a crash mid-copy elsewhere could
    leave it): removed, rebuilt, and the results are the numpy kernel's. Built first by another process,
    so that this one never mapped the original (a library file changed in place under a process that
    has it loaded is beyond any program's help)."""
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    rng = np.random.default_rng(6)
    q, qd, qdd = _motion(rng, 2048, model.n_joints)
    monkeypatch.setenv("RNECLI_KERNEL", "numpy")
    reference = rnea(model, q, qd, qdd)
    build = f"from rnecli.dynamics import compiled, plan; from rnecli.dynamics.recursion import kernel, " \
            f"base_acceleration; from rnecli.loaders import load_robot; " \
            f"k = kernel(plan.plan_for(load_robot({str(SAMPLE_DATA / 'arm7.urdf')!r})), " \
            f"base_acceleration((0.0, 0.0, -9.81)), False, True); compiled.prepare(k, 10**6)"
    env = dict(os.environ, RNECLI_KERNEL="compiled", PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, "-c", build], env=env, check=True)
    (library,) = cache.glob("*.so")
    (tmp_path / "garbage").write_bytes(b"\x7fELF not really")
    os.replace(tmp_path / "garbage", library)
    monkeypatch.setenv("RNECLI_KERNEL", "compiled")
    for a, b in zip(reference, rnea(model, q, qd, qdd)):
        assert _bits_equal(a, b)
    k = kernel(plan_for(model), base_acceleration((0.0, 0.0, -9.81)), False, True)
    assert compiled.status(k).startswith("compiled kernel")
    assert library.stat().st_size > 1000


def test_no_cache_means_no_build(cache, monkeypatch):
    monkeypatch.setenv("RNECLI_NO_CACHE", "1")
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    rng = np.random.default_rng(8)
    q, qd, qdd = _motion(rng, 2048, model.n_joints)
    monkeypatch.setenv("RNECLI_KERNEL", "compiled")
    with pytest.warns(RuntimeWarning, match="the cache is off"):
        rnea(model, q, qd, qdd)
    assert not cache.exists()


def test_concurrent_processes_build_once_and_agree(cache, tmp_path):
    """Two processes start on an empty cache at once: one builds, the other waits for it (the lock);
    both give the same bytes, and the cache holds one library and nothing else."""
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        import numpy as np
        from rnecli.dynamics import rnea
        from rnecli.loaders import load_robot
        model = load_robot({str(SAMPLE_DATA / "arm7.urdf")!r})
        rng = np.random.default_rng(1)
        T = 5000
        q, qd, qdd = rng.normal(size=(T, 7)), rng.normal(size=(T, 7)), rng.normal(size=(T, 7))
        np.save(sys.argv[1], rnea(model, q, qd, qdd, wrenches=False)[0])
    """))
    env = dict(os.environ, RNECLI_KERNEL="compiled", PYTHONPATH=str(ROOT))
    runs = [subprocess.Popen([sys.executable, str(script), str(tmp_path / f"tau{k}.npy")], env=env) for k in range(2)]
    assert [run.wait(timeout=300) for run in runs] == [0, 0]
    env["RNECLI_KERNEL"] = "numpy"
    subprocess.run([sys.executable, str(script), str(tmp_path / "reference.npy")], env=env, check=True)
    reference = np.load(tmp_path / "reference.npy")
    for k in range(2):
        assert _bits_equal(np.load(tmp_path / f"tau{k}.npy"), reference)
    assert sorted(p.suffix for p in cache.iterdir()) == [".so"]


def test_cli_output_is_byte_identical(cache, tmp_path):
    """A whole ``rnecli torques`` run with the compiled kernel writes the numpy kernel's bytes."""
    rng = np.random.default_rng(12)
    T = 3000
    t = np.arange(T) * 1e-3
    q = np.cumsum(rng.normal(0.0, 1e-3, (T, 7)), axis=0)
    names = load_robot(SAMPLE_DATA / "arm7.urdf").joint_names
    header = ",".join(["time", *names])
    source = tmp_path / "motion.csv"
    np.savetxt(source, np.column_stack([t, q]), delimiter=",", header=header, comments="", fmt="%.17g")
    outputs = {}
    for mode in ("numpy", "compiled"):
        env = dict(os.environ, RNECLI_KERNEL=mode, PYTHONPATH=str(ROOT))
        target = tmp_path / f"{mode}.csv"
        subprocess.run([sys.executable, "-m", "rnecli.cli", "torques", str(SAMPLE_DATA / "arm7.urdf"), str(source),
                        "-o", str(target), "-q"], env=env, check=True)
        outputs[mode] = target.read_bytes()
    assert outputs["numpy"] == outputs["compiled"]
    assert list(cache.glob("*.so"))


def test_concurrent_calls_in_threads_agree(cache, monkeypatch):
    """Calls of one compiled kernel from several threads at once (ctypes releases the GIL): each call
    has its own tan rows, so none sees another's."""
    from concurrent.futures import ThreadPoolExecutor

    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    rng = np.random.default_rng(13)
    motions = [_motion(rng, 9000, model.n_joints) for _ in range(4)]
    monkeypatch.setenv("RNECLI_KERNEL", "numpy")
    expected = [rnea(model, *m, wrenches=False, block=1024)[0] for m in motions]
    monkeypatch.setenv("RNECLI_KERNEL", "compiled")
    rnea(model, *motions[0], wrenches=False)  # built once, before the threads
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda m: rnea(model, *m, wrenches=False, block=1024)[0], motions * 3))
    for k, tau in enumerate(got):
        assert _bits_equal(tau, expected[k % 4])


def test_no_home_folder_means_numpy(cache, monkeypatch):
    """No $HOME and no $XDG_CACHE_HOME (a bare service account): no cache folder, so the numpy kernel."""
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.delenv("HOME", raising=False)
    monkeypatch.setattr(Path, "home", classmethod(lambda cls: (_ for _ in ()).throw(RuntimeError("no home"))))
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    q, qd, qdd = _motion(np.random.default_rng(14), 2048, model.n_joints)
    monkeypatch.setenv("RNECLI_KERNEL", "auto")
    monkeypatch.setattr(compiled, "COMPILE_WORK", 1.0)
    monkeypatch.setattr(compiled, "MIN_WORK", 1.0)
    reference = rnea(model, q, qd, qdd, wrenches=False)[0]
    monkeypatch.setenv("RNECLI_KERNEL", "numpy")
    assert _bits_equal(reference, rnea(model, q, qd, qdd, wrenches=False)[0])


def test_a_lock_whose_builder_is_gone_is_taken_over(cache, monkeypatch):
    """A build lock left by a builder that died (its pid is gone): the next build does not wait for it."""
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    q, qd, qdd = _motion(np.random.default_rng(15), 2048, model.n_joints)
    k = kernel(plan_for(model), base_acceleration((0.0, 0.0, -9.81)), False, False)
    monkeypatch.setenv("RNECLI_KERNEL", "compiled")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    state = compiled._state(k)
    assert state is not None
    cache.mkdir(parents=True)
    state.path.with_suffix(".lock").write_text(str(dead.pid))
    started = time.monotonic()
    rnea(model, q, qd, qdd, wrenches=False)
    assert compiled.status(k).startswith("compiled kernel") and time.monotonic() - started < 120
    assert not state.path.with_suffix(".lock").exists()


def test_an_interrupted_run_leaves_no_compiler_running(cache, monkeypatch, tmp_path):
    """cancel_builds (what the CLI does on Ctrl-C or SIGTERM): the build's process group is killed,
    its lock and scratch folder removed, and no library appears."""
    cc = _fake_compiler(tmp_path, """
        sleep 60
        exec cc "$@"
    """)
    monkeypatch.setenv("CC", cc)
    monkeypatch.setenv("RNECLI_KERNEL", "auto")
    monkeypatch.setattr(compiled, "COMPILE_WORK", 1.0)
    monkeypatch.setattr(compiled, "MIN_WORK", 1.0)
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    q, qd, qdd = _motion(np.random.default_rng(16), 2048, model.n_joints)
    rnea(model, q, qd, qdd, wrenches=False)  # starts the build in the background
    k = kernel(plan_for(model), base_acceleration((0.0, 0.0, -9.81)), False, False)
    state = compiled._state(k)
    assert state is not None and state.process is not None and state.process.poll() is None
    scratch = Path(state.scratch)
    assert scratch.exists() and state.path.with_suffix(".lock").exists()
    compiled.cancel_builds()
    assert state.process.poll() is not None
    assert not scratch.exists() and not state.path.with_suffix(".lock").exists() and not state.path.exists()
    with pytest.raises(ProcessLookupError):
        os.killpg(state.process.pid, 0)


def test_auto_mode_uses_a_cached_library_for_a_long_call(cache, monkeypatch):
    """The choice is by a call's work (samples × kernel lines), not a block's: a long call in auto
    mode runs on the cached library; a short one does not load it for itself, but runs on it once a
    longer call of the process has loaded it (a long run's last, partial chunk), with the same bits."""
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    rng = np.random.default_rng(17)
    long_motion = _motion(rng, 40_000, model.n_joints)
    reference, _ = _both(monkeypatch, lambda: rnea(model, *long_motion, wrenches=False))  # builds it
    compiled.forget()
    runs: list = []
    original = compiled.Native.run
    monkeypatch.setattr(compiled.Native, "run", lambda self, *a: runs.append(a[3] - a[2]) or original(self, *a))
    monkeypatch.setenv("RNECLI_KERNEL", "auto")
    assert _bits_equal(rnea(model, *long_motion, wrenches=False)[0], reference[0])
    calls = [n for n in runs if n != compiled.CHECK_SAMPLES]  # not the self-check's
    assert calls == [40_000]  # one call over every block
    short = tuple(x[:100] for x in long_motion)
    assert _bits_equal(rnea(model, *short, wrenches=False)[0], reference[0][:100])
    assert [n for n in runs if n != compiled.CHECK_SAMPLES] == [40_000, 100]  # loaded: the short call too
    compiled.forget()
    runs.clear()
    assert _bits_equal(rnea(model, *short, wrenches=False)[0], reference[0][:100])
    assert runs == []  # nothing loaded in this process: a short call stays with numpy
