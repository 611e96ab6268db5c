"""How the fast kernel's blocks are fed (rnecli.dynamics.blocks): a floating base's coordinates as
column parts beside the joints', and the reused per-block workspaces, change no result by a bit."""

from __future__ import annotations

import queue
from pathlib import Path

import numpy as np

from rnecli.dynamics import BaseMotion, rnea
from rnecli.dynamics.blocks import run_blocks
from rnecli.dynamics.plan import plan_for
from rnecli.dynamics.recursion import base_acceleration, kernel
from rnecli.loaders import load_robot

FLOATING = Path(__file__).parent / "data" / "floating"


def _motion(rng, T, n):
    q, qd, qdd = (rng.uniform(-1.5, 1.5, (T, n)) for _ in range(3))
    quat = rng.normal(size=(T, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    w, a, dw, p, v = (rng.normal(size=(T, 3)) for _ in range(5))
    return q, qd, qdd, BaseMotion(quat, w, a, dw, position=p, linear_velocity=v)


def test_base_coordinate_parts_are_the_coordinates_side_by_side():
    rng = np.random.default_rng(1)
    T = 7
    _, _, _, base = _motion(rng, T, 1)
    for motion in (base, BaseMotion(base.orientation, base.angular_velocity, base.linear_acceleration,
                                    base.angular_acceleration)):
        whole = motion.coordinates(T)
        parts = motion.coordinate_parts(T)
        for array, series in zip(whole, parts):
            assert np.array_equal(array, np.hstack(series))
    absent = BaseMotion(base.orientation, base.angular_velocity, base.linear_acceleration,
                        base.angular_acceleration).coordinate_parts(T)
    assert not absent[0][0].flags.writeable and not absent[0][0].any()  # a zero view, no memory


def test_floating_blocks_from_parts_equal_blocks_from_one_wide_array():
    """rnea feeds the free flyer's coordinates as parts; the same kernel on the hstacked (T, n + 7)
    arrays (what rnea did before) gives the same bits, for any block length and with loads."""
    model = load_robot(FLOATING / "solo12.urdf").with_floating_base()
    n = model.n_joints
    rng = np.random.default_rng(2)
    T = 1000
    q, qd, qdd, base = _motion(rng, T, n)
    bf, bm = rng.normal(size=(T, n + 1, 3)), rng.normal(size=(T, n + 1, 3))
    wide = [np.hstack([a, b]) for a, b in zip((q, qd, qdd), base.coordinates(T))]
    for loads in (False, True):
        compiled = kernel(plan_for(model), base_acceleration((0.0, 0.0, -9.81)), loads, True)
        expected = np.empty((T, n + 6)), np.empty((T, n, 3)), np.empty((T, n, 3))
        inputs = (*wide, None, bf if loads else None, bm if loads else None)
        run_blocks(compiled, inputs, expected, 0, T, 4096, queue.SimpleQueue())
        for block in (1, 97, 4096):
            kwargs = dict(body_force=bf, body_moment=bm) if loads else {}
            got = rnea(model, q, qd, qdd, base=base, block=block, **kwargs)
            for a, b in zip(got, expected):
                assert np.array_equal(a, b), (loads, block)


def test_a_workspace_queue_serves_blocks_of_several_lengths_and_kernels():
    """Workspaces are reused only for the same kernel and block length: one queue through calls of
    different lengths and two kernels gives what fresh queues give."""
    arm = load_robot(Path(__file__).parents[1] / "sample_data" / "arm7.urdf")
    rng = np.random.default_rng(3)
    shared: queue.SimpleQueue = queue.SimpleQueue()
    for wrenches in (False, True, False):
        compiled = kernel(plan_for(arm), base_acceleration((0.0, 0.0, -9.81)), False, wrenches)
        for T in (10, 64, 10):
            q, qd, qdd = (rng.normal(size=(T, arm.n_joints)) for _ in range(3))
            outs = []
            for workspaces in (shared, queue.SimpleQueue()):
                joint = [np.empty((T, arm.n_joints, 3)) for _ in range(2)] if wrenches else [None, None]
                out = (np.empty((T, arm.n_joints)), *joint)
                run_blocks(compiled, (q, qd, qdd, None, None, None), out, 0, T, 32, workspaces)
                outs.append(out)
            for a, b in zip(*outs):
                assert (a is None and b is None) or np.array_equal(a, b)


def test_floating_base_calls_share_the_worker_processes_bit_identically(monkeypatch):
    """threads ≥ 2 on a floating base: the free flyer's columns (7 position, 6 velocity coordinates) and
    the base body's load row pass through the shared slots; the same bits as one process, with small
    slots (several rounds) and per-sample gravity, loads and wrench outputs."""
    from rnecli.dynamics import pool

    pool.shutdown()
    try:
        monkeypatch.setattr(pool, "SLOT_BYTES", 8192)
        model = load_robot(FLOATING / "solo12.urdf").with_floating_base()
        n = model.n_joints
        rng = np.random.default_rng(4)
        T = 777
        q, qd, qdd, base = _motion(rng, T, n)
        bf, bm = rng.normal(size=(T, n + 1, 3)), rng.normal(size=(T, n + 1, 3))
        gravity = rng.normal(size=(T, 3)) * 9.81
        for kwargs in ({}, {"gravity": gravity, "body_force": bf, "body_moment": bm}):
            for wrenches in (False, True):
                one = rnea(model, q, qd, qdd, base=base, wrenches=wrenches, **kwargs)
                for threads, block in ((2, 16), (3, 100)):
                    many = rnea(model, q, qd, qdd, base=base, wrenches=wrenches, threads=threads, block=block, **kwargs)
                    for a, b in zip(many, one):
                        assert (a is None and b is None) or np.array_equal(a, b), (kwargs.keys(), wrenches, threads)
        status = pool.status(2)
        assert status is not None and len(status.pids) == 1
    finally:
        pool.shutdown()
