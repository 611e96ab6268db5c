"""Shared fixtures, and a summary of the largest oracle deviations seen in the run."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
SAMPLE_DATA = ROOT / "sample_data"
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))


def assert_one_line_input_error(call, path, expected):
    """``call()`` raises :class:`InputError` whose message is one line, starts with the file's name
    and contains ``expected`` (the file, the field and what was expected)."""
    from rnecli.errors import InputError

    with pytest.raises(InputError) as info:
        call()
    message = str(info.value)
    assert message.startswith(f"{path}: ") and expected in message and "\n" not in message


def kernel_variant(rng, T: int, n: int, variant: str) -> dict:
    """``rnea`` keyword arguments of a kernel variant, random: "plain" (none), "loads" (body forces and
    moments, (T, n, 3) each), "gravity series" (a (T, 3) gravity)."""
    if variant == "loads":
        return {"body_force": rng.normal(size=(T, n, 3)), "body_moment": rng.normal(size=(T, n, 3))}
    if variant == "gravity series":
        return {"gravity": rng.normal(0.0, 9.81, (T, 3))}
    assert variant == "plain", variant
    return {}


def sample_robots(*suffixes):
    """Every sample robot file with one of ``suffixes``: new robots are covered automatically."""
    return sorted(p for s in suffixes for p in SAMPLE_DATA.glob(f"*{s}"))


@pytest.fixture(autouse=True, scope="session")
def _isolated_model_cache(tmp_path_factory):
    """Every test (and every process a test starts) caches robot models in a folder of its own,
    never in the user's ~/.cache/rnecli."""
    previous = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("xdg-cache"))
    # The numpy kernel, unless a test asks for another: in auto mode, which tests run with a compiled
    # kernel would depend on when a background build ends. The compiled kernel's results are the numpy
    # kernel's bit for bit (tests/test_compiled_kernel.py), so what the rest of the suite checks holds
    # for both.
    kernel = os.environ.get("RNECLI_KERNEL")
    os.environ["RNECLI_KERNEL"] = "numpy"
    yield
    for name, value in (("XDG_CACHE_HOME", previous), ("RNECLI_KERNEL", kernel)):
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


@pytest.fixture
def sample_data():
    return SAMPLE_DATA


def pytest_terminal_summary(terminalreporter):
    from oracle import DEVIATIONS

    if DEVIATIONS:
        terminalreporter.write_sep("-", "largest deviation |ours - reference| / (1 + |reference|)")
        for kind, value in sorted(DEVIATIONS.items()):
            terminalreporter.write_line(f"{kind:<48} {value:.3g}")
