"""The compiled report accumulation (rnecli/analysis/compiled.py) gives the numpy path's figures bit for bit.

The numpy path (``ReportAccumulator._numpy_rows``) is the reference: the same chunks go through both, and
every piece of state the report is made of (peaks with their signs and times, first times, the integrals'
totals and the carried sample) must have the same bits, on inputs made to hit the corners: ties of a
peak, exact zeros of both signs (a joint at rest), excursions beyond every limit, a NaN in a sub-block,
irregular steps, strided arrays, chunks that end inside a sub-block, a switch between the paths mid-run.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from rnecli.analysis import accumulate, compiled
from rnecli.analysis.accumulate import ReportAccumulator
from rnecli.loaders import load_robot

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_DATA = ROOT / "sample_data"

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cache folder of the test's own, compiled mode, and a process that knows no library yet."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("RNECLI_NO_CACHE", raising=False)
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("RNECLI_KERNEL", "compiled")
    accumulate.LIBRARY.forget()
    yield tmp_path / "xdg" / "rnecli" / "kernels"
    accumulate.LIBRARY.forget()


def _bits(a) -> np.ndarray:
    return np.asarray(a, float).view(np.int64)


def _assert_same_state(a: ReportAccumulator, b: ReportAccumulator) -> None:
    sa, sb = a._state_arrays(), b._state_arrays()
    for name in sa:
        nan = np.isnan(sa[name])
        assert (nan == np.isnan(sb[name])).all(), name
        assert np.array_equal(_bits(sa[name])[~nan], _bits(sb[name])[~nan]), name
    nan = np.isnan(a._integrals.total)
    assert (nan == np.isnan(b._integrals.total)).all()
    assert np.array_equal(_bits(a._integrals.total)[~nan], _bits(b._integrals.total)[~nan])


def _motion(rng, T: int, n: int, *, nan: bool):
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, T))
    t[T // 3:T // 3 + 500] = t[T // 3] + 1e-3 * np.arange(500)  # uniform steps for a while
    k = np.arange(T)[:, None]
    tau = 40.0 * np.sin(2e-3 * k + rng.uniform(0, 6, n)) + rng.normal(0, 1.0, (T, n))
    tau[:, 0] = np.round(tau[:, 0])  # ties of the peak
    qd = 2.0 * np.cos(1.3e-3 * k + rng.uniform(0, 6, n))
    qd[1000:7000, 1] = 0.0  # at rest: P = ±0 by the sign of τ
    qd[:, 2] = np.round(qd[:, 2], 1)
    q = 1.5 * np.sin(0.7e-3 * k + rng.uniform(0, 6, n))
    if nan:
        tau[5000, n - 1] = np.nan
        q[9000, n - 2] = np.nan
    return t, tau, q, qd


def _accumulators(n: int):
    model = SimpleNamespace(independent=np.arange(n), dof=n, independent_names=tuple(f"j{j}" for j in range(n)),
                            is_prismatic=np.zeros(n, bool), effort_limit=np.linspace(30.0, 45.0, n),
                            velocity_limit=np.r_[np.full(n - 1, 1.9), 0.0], lower=np.r_[-1.4, np.full(n - 1, -np.inf)],
                            upper=np.r_[np.full(n - 1, 1.45), np.inf], floating=False, mass=np.ones(n),
                            base_link="base")
    return ReportAccumulator(model), ReportAccumulator(model)  # type: ignore[arg-type]


@pytest.mark.parametrize("nan", [False, True])
@pytest.mark.parametrize("chunk", [40_000, 8192, 12_345])
def test_same_bits_as_numpy(cache, nan, chunk):
    rng = np.random.default_rng(3)
    n, T = 6, 60_000
    t, tau, q, qd = _motion(rng, T, n, nan=nan)
    tau = np.asfortranarray(tau)  # as the kernel hands it over: strided rows
    reference, tested = _accumulators(n)
    function = accumulate.LIBRARY.for_rows(chunk)
    assert function is not None, accumulate.LIBRARY.status()
    for number, start in enumerate(range(0, T, chunk)):
        rows = slice(start, start + chunk)
        reference._numpy_rows(t[rows], tau[rows], q[rows], qd[rows])
        if number == 1:  # the numpy path for one chunk: the state carries over between the paths
            tested._numpy_rows(t[rows], tau[rows], q[rows], qd[rows])
        else:
            assert tested._compiled_rows(function, t[rows], tau[rows], q[rows], qd[rows])
        _assert_same_state(reference, tested)
    # the checks had something to find
    assert not np.isnan(reference.first_effort.time).all() and not np.isnan(reference.first_above.time).all()
    assert not np.isnan(reference.first_below.time).all() and not np.isnan(reference.first_velocity.time).all()


def test_zero_power_keeps_the_numpy_sign(cache):
    """A joint at rest all along: P = ±0 everywhere; the peaks' ±0 and the work integrals agree."""
    n, T = 3, 20_000
    t = np.arange(T) * 1e-3
    tau = np.tile([-2.0, 3.0, -0.0], (T, 1))
    qd = np.zeros((T, n))
    q = np.zeros((T, n))
    reference, tested = _accumulators(n)
    function = accumulate.LIBRARY.for_rows(T)
    reference._numpy_rows(t, tau, q, qd)
    assert tested._compiled_rows(function, t, tau, q, qd)
    _assert_same_state(reference, tested)
    assert not np.signbit(tested._integrals.total).any()


def test_a_wrong_library_is_set_aside(cache, monkeypatch):
    """The self-check catches a library that differs from the numpy path (here: ties keep the last
    sample instead of the first); it is marked bad and the numpy path runs."""
    wrong = compiled.TEXT.replace("if (ax > ha) { ha = ax; ka = i; }", "if (ax >= ha) { ha = ax; ka = i; }")
    assert wrong != compiled.TEXT
    monkeypatch.setattr(accumulate.LIBRARY, "text", wrong)
    assert accumulate.LIBRARY.for_rows(100_000) is None
    assert "bit-identity" in accumulate.LIBRARY.status()
    assert list(cache.glob("*.bad"))


def test_small_chunks_stay_in_numpy(cache, monkeypatch):
    monkeypatch.setenv("RNECLI_KERNEL", "auto")
    assert accumulate.LIBRARY.for_rows(accumulate.MIN_ROWS - 1) is None
    assert "not looked for" in accumulate.LIBRARY.status()
    assert not cache.exists() or not list(cache.iterdir())


def _report(tmp_path: Path, kernel: str, cache: Path) -> str:
    import os

    out = tmp_path / "report.json"  # the same name each time: the report's provenance holds the command line
    env = dict(os.environ, RNECLI_KERNEL=kernel, XDG_CACHE_HOME=str(cache))
    subprocess.run([sys.executable, "-m", "rnecli.cli", "torques", str(SAMPLE_DATA / "arm7.urdf"),
                    str(tmp_path / "in.csv"), "--report", str(out), "--effort-margin", "0.3",
                    "--velocity-margin", "0.4", "-q"], check=True, env=env, cwd=ROOT)
    report = json.loads(out.read_text())
    report["run"].pop("elapsed_s", None)
    report["run"].get("provenance", {}).pop("elapsed_s", None)
    return json.dumps(report, sort_keys=True)  # repr of every float: the bits, ±0 included


def test_the_command_line_report_is_the_same(tmp_path):
    """A whole run: the report's text (every float by its repr) with the numpy path and compiled."""
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    T = 50_000
    t = np.arange(T) * 1e-3
    q = 1.2 * np.sin(0.4 * t[:, None] + np.arange(model.dof))
    q[:, 3] = 0.25  # a joint that holds still
    header = "time," + ",".join(f"position/{name}" for name in model.independent_names)
    np.savetxt(tmp_path / "in.csv", np.column_stack([t, q]), delimiter=",", header=header, comments="", fmt="%.17g")
    numpy_report = _report(tmp_path, "numpy", tmp_path / "xdg")
    compiled_report = _report(tmp_path, "compiled", tmp_path / "xdg")
    assert list((tmp_path / "xdg" / "rnecli" / "kernels").glob("*.so"))
    assert compiled_report == numpy_report
    assert '"violations": [{' in numpy_report


def test_a_foreign_library_in_the_cache_is_replaced(cache, tmp_path):
    """A shared object at the library's path without its function (planted, or another build) is not a
    crash: it is removed, and the numpy path runs until a library is built there (in a fresh process:
    this one has the real library loaded under that name)."""
    import os

    library = accumulate.LIBRARY
    assert library.for_rows(100_000) is not None  # built, in the test's cache
    path = library.library.path
    other = tmp_path / "other.c"
    other.write_text("int something_else(void) { return 1; }\n")
    subprocess.run(["cc", "-shared", "-fPIC", "-o", str(tmp_path / "other.so"), str(other)], check=True)
    (tmp_path / "other.so").replace(path)
    probe = ("from rnecli.analysis import accumulate; import sys; "
             "sys.exit(0 if accumulate.LIBRARY.for_rows(100) is None else 3)")
    env = dict(os.environ, RNECLI_KERNEL="auto", XDG_CACHE_HOME=str(cache.parent.parent))
    probe_big = probe.replace("for_rows(100)", "for_rows(10**6)")
    done = subprocess.run([sys.executable, "-c", probe_big], env=env, cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr  # no crash: numpy, and the foreign file is gone
    assert not path.exists() or "something_else" not in path.read_bytes().decode(errors="replace")
    env["RNECLI_KERNEL"] = "compiled"  # the next process builds (or finds) the real one and uses it
    done = subprocess.run([sys.executable, "-c", probe], env=env, cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 3, done.stderr
