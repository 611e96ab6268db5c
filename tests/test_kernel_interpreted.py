"""The numpy kernel's first calls run its operations from data (rnecli.tracer._Deferred), the later ones
its compiled source: the two give the same bits, for every input and output the kernel has, and a
short run never compiles.

The oracle is the compiled source itself (which the rest of the suite checks against Pinocchio and
closed forms): equality is exact, since both make the same numpy calls on the same operands in the
same order."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ROOT, SAMPLE_DATA, kernel_variant
from rnecli import tracer
from rnecli.dynamics import BaseMotion, rnea
from rnecli.dynamics.plan import plan_for
from rnecli.loaders import load_robot

FLOATING = ROOT / "tests" / "data" / "floating"


def _bits(a):
    return None if a is None else np.ascontiguousarray(a).view(np.int64)


def _run(monkeypatch, model, interpreted_calls, call):
    """``call()`` on kernels traced anew, with ``interpreted_calls`` calls run from data."""
    monkeypatch.setattr(tracer, "INTERPRETED_CALLS", interpreted_calls)
    plan_for(model).kernels.clear()
    return call()


@pytest.mark.parametrize("robot", ["arm7.urdf", "gantry_prismatic.urdf", "torso_two_arms.urdf", "puma560.toml",
                                   "planar_2link.urdf"])
@pytest.mark.parametrize("variant", ["plain", "loads", "gravity series"])
def test_interpreted_calls_give_the_compiled_bits(monkeypatch, robot, variant):
    model = load_robot(SAMPLE_DATA / robot)
    n = model.n_joints
    rng = np.random.default_rng(11)
    T = 3 * 512 + 5  # several blocks, a short one last
    q = rng.uniform(-np.pi, np.pi, (T, n))
    q[:4] = 0.0
    qd, qdd = rng.normal(size=(T, n)) * 2.0, rng.normal(size=(T, n)) * 5.0
    kwargs = kernel_variant(rng, T, n, variant)
    for wrenches in (True, False):
        def call(w=wrenches):
            return rnea(model, q, qd, qdd, wrenches=w, block=512, **kwargs)
        compiled = _run(monkeypatch, model, 0, call)
        interpreted = _run(monkeypatch, model, 10**9, call)
        mixed = _run(monkeypatch, model, 2, call)  # two blocks from data, then the compiled function
        for a, b, c in zip(compiled, interpreted, mixed):
            assert (a is None) == (b is None) == (c is None)
            if a is not None:
                assert np.array_equal(_bits(a), _bits(b)) and np.array_equal(_bits(a), _bits(c))


def test_floating_base_interpreted_is_compiled_bit_for_bit(monkeypatch):
    model = load_robot(FLOATING / "solo12.urdf").with_floating_base()
    rng = np.random.default_rng(3)
    T, n = 700, model.n_joints
    q, qd, qdd = (rng.normal(size=(T, n)) for _ in range(3))
    position, linear_velocity, angular_velocity = (rng.normal(size=(T, 3)) for _ in range(3))
    orientation = rng.normal(size=(T, 4))
    orientation /= np.linalg.norm(orientation, axis=1, keepdims=True)
    base = BaseMotion(position=position, orientation=orientation, linear_velocity=linear_velocity,
                      angular_velocity=angular_velocity, linear_acceleration=rng.normal(size=(T, 3)),
                      angular_acceleration=rng.normal(size=(T, 3)))

    def call():
        return rnea(model, q, qd, qdd, base=base, block=256)
    compiled = _run(monkeypatch, model, 0, call)
    interpreted = _run(monkeypatch, model, 10**9, call)
    for a, b in zip(compiled, interpreted):
        if a is not None:
            assert np.array_equal(_bits(a), _bits(b))


def test_a_short_run_never_compiles_and_a_long_one_does(monkeypatch):
    compiles = []
    real = compile

    def counting(source, filename, *args, **kwargs):
        if filename == "<rnecli rnea kernel>":
            compiles.append(filename)
        return real(source, filename, *args, **kwargs)

    monkeypatch.setattr("builtins.compile", counting)
    model = load_robot(SAMPLE_DATA / "arm7.urdf")
    plan_for(model).kernels.clear()
    rng = np.random.default_rng(0)
    n = model.n_joints
    few = [rng.normal(size=(100, n)) for _ in range(3)]
    rnea(model, *few, block=64)  # 2 blocks
    assert compiles == []
    many = [rng.normal(size=(64 * (tracer.INTERPRETED_CALLS + 4), n)) for _ in range(3)]
    rnea(model, *many, block=64)
    assert len(compiles) == 1
    rnea(model, *many, block=64)
    assert len(compiles) == 1  # compiled once, kept
