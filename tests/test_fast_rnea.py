"""The compiled Newton–Euler kernel (rnecli.dynamics.rnea) against two independent oracles:
the original clear implementation (tests/reference_rnea.py) and Pinocchio, for every joint kind of
rnecli.joints; its invariance: bit-identical results for any block size, thread count and split of
the samples; the source it shows (kernel_source); and its worker processes (rnecli.dynamics.pool)."""

from __future__ import annotations

import numpy as np
import pytest

from oracle import pinocchio_model, pinocchio_rnea, random_model
from reference_rnea import reference_rnea
from rnecli.dynamics import inverse_dynamics, kernel_source, rnea
from rnecli.joints import KINDS
from rnecli.loaders import load_robot
from rnecli.processes import start_method

# Relative to the largest magnitude of each output: the kernel and the references are the same
# arithmetic in a different order, so they agree to a few ulp (observed ≤ 1e-15); 1e-12 leaves room
# for ill-conditioned random trees while still catching any wrong term (those are O(1)).
TOL = 1e-12


def _random_motion(rng, T, n, scale=3.0):
    return [rng.uniform(-scale, scale, (T, n)) for _ in range(3)]


def _assert_close(actual, expected, tol=TOL):
    scale = max(1.0, float(np.abs(expected).max()))
    assert np.abs(actual - expected).max() <= tol * scale


@pytest.mark.parametrize("seed", range(8))
def test_kernel_matches_reference_on_random_trees(seed):
    rng = np.random.default_rng(seed)
    model = random_model(rng, n_moving=int(rng.integers(1, 14)), n_fixed=int(rng.integers(0, 3)),
                         prismatic_fraction=[0.0, 0.3, 0.7, 1.0][seed % 4], tree=seed % 3 != 0)
    T, n = 257, model.n_joints
    q, qd, qdd = _random_motion(rng, T, n)
    gravity = rng.normal(size=3) * 5
    force, moment = rng.normal(size=(T, n, 3)), rng.normal(size=(T, n, 3))
    for kwargs in ({}, {"gravity": gravity, "body_force": force, "body_moment": moment},
                   {"gravity": rng.normal(size=(T, 3))}):
        fast = rnea(model, q, qd, qdd, **kwargs)
        ref = reference_rnea(model, q, qd, qdd, **kwargs)
        for a, b in zip(fast, ref):
            _assert_close(a, b)


@pytest.mark.parametrize("kind", list(KINDS.values()), ids=lambda k: k.name)
def test_every_joint_kind_matches_the_reference(kind):
    """Trees of one joint kind only (each of its URDF types), with fixed joints, loads, armature and
    per-sample gravity: a kind added to rnecli.joints is tested here without a new test. Pinocchio
    checks every kind too (test_dynamics.py::test_every_joint_kind_against_pinocchio)."""
    for seed in range(4):
        rng = np.random.default_rng(500 + seed)
        model = random_model(rng, n_moving=int(rng.integers(2, 9)), n_fixed=int(rng.integers(0, 3)),
                             tree=seed % 2 == 0, types=kind.urdf_types)
        assert set(model.kinds) == {kind}
        model = model.replace(armature=rng.uniform(0.0, 1.0, model.n_joints))
        T, n = 129, model.n_joints
        q, qd, qdd = _random_motion(rng, T, n)
        force, moment = rng.normal(size=(T, n, 3)), rng.normal(size=(T, n, 3))
        for kwargs in ({}, {"gravity": rng.normal(size=3) * 5, "body_force": force, "body_moment": moment},
                       {"gravity": rng.normal(size=(T, 3))}):
            fast = rnea(model, q, qd, qdd, **kwargs)
            for a, b in zip(fast, reference_rnea(model, q, qd, qdd, **kwargs)):
                _assert_close(a, b)
            again = rnea(model, q, qd, qdd, block=7, **kwargs)
            for a, b in zip(again, fast):
                assert np.array_equal(a, b)


@pytest.mark.parametrize("seed", range(3))
def test_kernel_matches_pinocchio(seed):
    pytest.importorskip("pinocchio")
    rng = np.random.default_rng(100 + seed)
    model = random_model(rng, n_moving=9, prismatic_fraction=0.4)
    T, n = 40, model.n_joints
    q, qd, qdd = _random_motion(rng, T, n)
    pm, v_index = pinocchio_model(model)
    tau_pin, wrench_pin = pinocchio_rnea(pm, v_index, q, qd, qdd, gravity=(0.2, -0.5, -9.81))
    tau, force, moment = rnea(model, q, qd, qdd, gravity=(0.2, -0.5, -9.81))
    _assert_close(tau, tau_pin)
    _assert_close(force, wrench_pin[:, :, :3])
    _assert_close(moment, wrench_pin[:, :, 3:])


def test_sample_arm_matches_reference_at_awkward_angles():
    """sin/cos come from tan(q/2): angles at and next to ±π, ±π/2, 0, and large multiples of π."""
    model = load_robot("sample_data/arm7.urdf")
    special = np.array([np.pi, -np.pi, np.nextafter(np.pi, 4), np.nextafter(-np.pi, -4), np.pi / 2, -np.pi / 2,
                        0.0, -0.0, 1e-300, 3 * np.pi, -7 * np.pi, 1e3 * np.pi, 12345.678, -1e6, 2.5e7])
    rng = np.random.default_rng(5)
    q = rng.choice(special, size=(400, model.n_joints))
    qd, qdd = rng.normal(size=(2, 400, model.n_joints)) * 2
    for a, b in zip(rnea(model, q, qd, qdd), reference_rnea(model, q, qd, qdd)):
        _assert_close(a, b, 1e-13)


def test_pendulum_closed_form():
    """One revolute joint about z with gravity along −y: τ = I_o q̈ + m g l cos q (physical identity)."""
    from rnecli.model import JointSpec, LinkSpec, RobotDescription, build_model

    m, length, izz = 2.5, 0.4, 0.03
    links = [LinkSpec("base", mass=0.0, com=np.zeros(3), inertia=np.zeros((3, 3))),
             LinkSpec("arm", mass=m, com=np.array([length, 0, 0]), inertia=np.diag([0.01, 0.02, izz]))]
    joints = [JointSpec(name="j", kind="continuous", parent="base", child="arm", origin_rotation=np.eye(3),
                        origin_translation=np.zeros(3), axis=np.array([0.0, 0, 1]))]
    model = build_model(RobotDescription("pendulum", links, joints, "test"))
    q = np.linspace(-20, 20, 4001)[:, None]
    qdd = np.cos(3 * q)
    tau, _, _ = rnea(model, q, np.sin(q), qdd, gravity=(0.0, -9.81, 0.0))
    expected = (izz + m * length * length) * qdd + m * 9.81 * length * np.cos(q)
    _assert_close(tau, expected, 1e-14)


def test_bit_identical_for_any_block_threads_and_split():
    rng = np.random.default_rng(7)
    model = random_model(rng, n_moving=8, prismatic_fraction=0.3)
    T, n = 701, model.n_joints
    q, qd, qdd = _random_motion(rng, T, n)
    force, moment = rng.normal(size=(T, n, 3)), rng.normal(size=(T, n, 3))
    whole = rnea(model, q, qd, qdd, body_force=force, body_moment=moment)
    for block, threads in ((1, 1), (7, 2), (64, 1), (300, 2), (4096, 1)):
        again = rnea(model, q, qd, qdd, body_force=force, body_moment=moment, block=block, threads=threads)
        for a, b in zip(again, whole):
            assert np.array_equal(a, b)
    cuts = np.sort(rng.choice(np.arange(1, T), size=12, replace=False))
    parts = [rnea(model, q[a:b], qd[a:b], qdd[a:b], body_force=force[a:b], body_moment=moment[a:b])
             for a, b in zip([0, *cuts], [*cuts, T])]
    for k in range(3):
        assert np.array_equal(np.concatenate([p[k] for p in parts]), whole[k])


def test_inverse_dynamics_threads_and_wrench_flag():
    model = load_robot("sample_data/torso_two_arms.urdf")
    rng = np.random.default_rng(3)
    q, qd, qdd = _random_motion(rng, 5000, model.dof)
    one = inverse_dynamics(model, q, qd, qdd, wrenches=True)
    two = inverse_dynamics(model, q, qd, qdd, wrenches=True, threads=2)
    bare = inverse_dynamics(model, q, qd, qdd)
    assert np.array_equal(one.tau, two.tau) and np.array_equal(one.joint_force, two.joint_force)
    assert np.array_equal(one.tau, bare.tau) and bare.joint_force is None


def test_empty_trajectory():
    model = load_robot("sample_data/arm7.urdf")
    tau, force, moment = rnea(model, *np.zeros((3, 0, model.n_joints)))
    assert tau.shape == (0, model.n_joints) and force.shape == (0, model.n_joints, 3)


def test_tiny_and_huge_robots_keep_their_relative_accuracy():
    """Lengths, masses and inertias are never rounded to 0 whatever their scale (only rotation entries
    within 1e-15 of 0/±1 are): a micro-robot and a giant one match the reference to 1e-12 relative."""
    import dataclasses

    rng = np.random.default_rng(11)
    base = random_model(rng, n_moving=6, prismatic_fraction=0.3)
    q, qd, qdd = _random_motion(rng, 50, base.n_joints)
    for length, mass in ((1e-5, 1e-9), (1e4, 1e6)):
        model = dataclasses.replace(base, joint_translation=base.joint_translation * length,
                                    com=base.com * length, mass=base.mass * mass,
                                    inertia=base.inertia * mass * length**2)
        qs = q * np.where(model.is_prismatic, length, 1.0)  # prismatic positions scale with the robot
        gravity = np.array([0.0, 0.0, -9.81]) * length
        fast = rnea(model, qs, qd, qdd, gravity=gravity)
        ref = reference_rnea(model, qs, qd, qdd, gravity=gravity)
        for a, b in zip(fast, ref):
            assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()


# ----- what runs: the compiled kernel's source ----------------------------------------------------

def test_kernel_source_is_the_kernel_that_runs():
    """kernel_source shows the function rnea runs: valid Python, one line per numpy call, reading
    the inputs and writing the outputs of the variant asked for, and the same text rnea's cache holds."""
    model = load_robot("sample_data/gantry_prismatic.urdf")  # a prismatic robot: both kinds' steps
    n = model.n_joints
    source = kernel_source(model)
    compile(source, "<kernel>", "exec")
    assert source.startswith("def kernel(q, qd, qdd, g, bf, bm, tau, fo, mo, W):\n")
    for i in range(n):
        assert f"    tau_{i} = tau[{i}]\n" in source and f"    q_{i} = q[{i}]\n" in source
        assert f"fo_{i}_0" in source and f"mo_{i}_2" in source
    assert "bf_" not in source and "g_0" not in source  # no loads; constant gravity folded in
    bare = kernel_source(model, wrenches=False)
    assert "fo_" not in bare and "mo_" not in bare and bare.count("\n") < source.count("\n")
    loaded = kernel_source(model, loads=True, gravity=np.zeros((4, 3)))
    assert "bf_0_0 = bf[:, 0, 0]" in loaded and "g_2 = g[2]" in loaded
    # Zero gravity folds more zeros away: fewer operations than gravity along z.
    assert kernel_source(model, gravity=(0.0, 0.0, 0.0)).count("\n") < source.count("\n")
    q = np.zeros((3, n))
    rnea(model, q, q, q)
    assert kernel_source(model) == source


# ----- threads ≥ 2: worker processes (rnecli.dynamics.pool) ---------------------------------------

@pytest.fixture
def fresh_pools():
    """No worker pool left over from other tests, none left behind."""
    from rnecli.dynamics import pool

    pool.shutdown()
    yield pool
    pool.shutdown()


def _worker_pids(pool_module, threads):
    return list(pool_module.status(threads).pids)


@pytest.mark.parametrize("threads", [2, 3])
def test_processes_bit_identical_with_every_input_and_output(fresh_pools, monkeypatch, threads):
    """Per-sample gravity, body loads and wrench outputs all pass through the shared slots; a slot
    too small for one block is grown, and a call longer than the slots goes in several rounds."""
    monkeypatch.setattr(fresh_pools, "SLOT_BYTES", 4096)  # a few samples per round
    rng = np.random.default_rng(17)
    model = random_model(rng, n_moving=6, prismatic_fraction=0.3)
    T, n = 999, model.n_joints
    q, qd, qdd = _random_motion(rng, T, n)
    force, moment = rng.normal(size=(T, n, 3)), rng.normal(size=(T, n, 3))
    gravity = rng.normal(size=(T, 3)) * 9.81
    for kwargs in ({}, {"gravity": gravity}, {"body_force": force, "body_moment": moment, "gravity": gravity}):
        for wrenches in (False, True):
            one = rnea(model, q, qd, qdd, wrenches=wrenches, **kwargs)
            for block in (5, 16, 100):
                many = rnea(model, q, qd, qdd, wrenches=wrenches, threads=threads, block=block, **kwargs)
                for a, b in zip(many, one):
                    assert (a is None and b is None) or np.array_equal(a, b), (kwargs.keys(), wrenches, block)
    assert len(_worker_pids(fresh_pools, threads)) == threads - 1
    assert fresh_pools.status(threads).slot_bytes > 4096  # grown for the 100-sample blocks


def test_processes_started_from_forkserver_when_threads_run(fresh_pools):
    """With another thread alive this process is not forked (the child could inherit a held lock):
    the workers come from the fork server, and the models reach them by pickle."""
    import threading

    stop = threading.Event()
    helper = threading.Thread(target=stop.wait)
    helper.start()
    try:
        assert start_method() == "forkserver"
        model = load_robot("sample_data/torso_two_arms.urdf")
        rng = np.random.default_rng(5)
        q, qd, qdd = _random_motion(rng, 3000, model.n_joints)
        one = rnea(model, q, qd, qdd)
        two = rnea(model, q, qd, qdd, threads=2, block=256)
    finally:
        stop.set()
        helper.join()
    for a, b in zip(one, two):
        assert np.array_equal(a, b)


def test_worker_death_raises_and_a_new_pool_follows(fresh_pools):
    import os
    import signal

    model = load_robot("sample_data/arm7.urdf")
    rng = np.random.default_rng(9)
    q, qd, qdd = _random_motion(rng, 1000, model.n_joints)
    one = rnea(model, q, qd, qdd, wrenches=False)
    rnea(model, q, qd, qdd, threads=2, block=64, wrenches=False)
    (pid,) = _worker_pids(fresh_pools, 2)
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(fresh_pools.WorkerError, match=f"rnea worker process {pid} died"):
        rnea(model, q, qd, qdd, threads=2, block=64, wrenches=False)
    assert fresh_pools.status(2) is None  # discarded, its worker reaped
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, 0)
    again = rnea(model, q, qd, qdd, threads=2, block=64, wrenches=False)  # a new pool
    assert np.array_equal(again[0], one[0]) and _worker_pids(fresh_pools, 2) != [pid]


def test_a_failing_worker_raises_with_its_traceback_and_a_new_pool_follows():
    """A worker whose computation raises reports its traceback; the call raises WorkerError naming it,
    the pool is discarded and the next call works. The worker is made to fail by forking it while the
    pool module's block runner is broken (this process's own share uses the real one again): in a fresh
    interpreter, which is single-threaded, so the workers are forked and inherit the broken runner."""
    import os
    import subprocess
    import sys

    script = ("import numpy as np\n"
              "from rnecli.dynamics import pool, rnea, start_workers\n"
              "from rnecli.loaders import load_robot\n"
              "from rnecli.processes import start_method\n"
              "assert start_method() == 'fork'\n"
              "real = pool.run_blocks\n"
              "def broken(*args, **kwargs):\n"
              "    raise RuntimeError('broken block runner')\n"
              "pool.run_blocks = broken\n"
              "start_workers(2)\n"
              "pool.run_blocks = real\n"
              "(pid,) = pool.status(2).pids\n"
              "m = load_robot('sample_data/arm7.urdf')\n"
              "q = np.random.default_rng(1).normal(size=(1000, 7))\n"
              "try:\n"
              "    rnea(m, q, q, q, threads=2, block=64)\n"
              "except pool.WorkerError as error:\n"
              "    print(pid, pool.status(2) is None)\n"
              "    print(error)\n"
              "again = rnea(m, q, q, q, threads=2, block=64)[0]\n"
              "print('same', bool(np.array_equal(again, rnea(m, q, q, q)[0])), pool.status(2).pids != (pid,))\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert done.returncode == 0, done.stderr
    first, *message = done.stdout.splitlines()
    pid, discarded = first.split()
    assert discarded == "True"
    text = "\n".join(message)
    assert f"rnea worker process {pid} failed:" in text and "RuntimeError: broken block runner" in text
    assert message[-1] == "same True True"


def test_workers_forget_no_model_the_parent_thinks_they_hold(fresh_pools):
    """A worker keeps the plans of the MODELS_KEPT models it used last: a model used again after more
    than that many others is sent again (it used to fail in the worker with a KeyError)."""
    models = [random_model(np.random.default_rng(40 + k), n_moving=3) for k in range(fresh_pools.MODELS_KEPT + 2)]
    for model in models + models[:2]:
        q, qd, qdd = _random_motion(np.random.default_rng(1), 300, model.n_joints)
        many = rnea(model, q, qd, qdd, threads=2, block=32)
        for a, b in zip(many, rnea(model, q, qd, qdd)):
            assert np.array_equal(a, b)


def test_workers_exit_with_the_parent(tmp_path):
    """A program that used threads=2 exits promptly with status 0, no warning on stderr (no leaked
    shared memory), and its workers are gone."""
    import os
    import subprocess
    import sys
    import time

    script = ("import numpy as np\n"
              "from rnecli.loaders import load_robot\n"
              "from rnecli.dynamics import pool, rnea\n"
              "m = load_robot('sample_data/arm7.urdf')\n"
              "q = np.zeros((5000, 7))\n"
              "rnea(m, q, q, q, threads=2)\n"
              "print(*pool.status(2).pids)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert done.returncode == 0 and done.stderr == "", done.stderr
    for pid in map(int, done.stdout.split()):
        deadline = time.monotonic() + 5
        while os.path.exists(f"/proc/{pid}") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not os.path.exists(f"/proc/{pid}")


def test_concurrent_callers_share_the_workers_safely(fresh_pools):
    """Calls from several threads at once: one uses the workers, the others compute in-process."""
    from concurrent.futures import ThreadPoolExecutor

    model = load_robot("sample_data/arm7.urdf")
    rng = np.random.default_rng(4)
    motions = [_random_motion(rng, 2000, model.n_joints) for _ in range(6)]
    expected = [rnea(model, *m, wrenches=False)[0] for m in motions]
    rnea(model, *motions[0], threads=2, block=128)  # the pool, forked while single-threaded
    with ThreadPoolExecutor(3) as pool:
        got = list(pool.map(lambda m: rnea(model, *m, threads=2, block=128, wrenches=False)[0], motions * 3))
    for k, tau in enumerate(got):
        assert np.array_equal(tau, expected[k % len(motions)])


def test_worker_processes_stopped_when_a_multiprocessing_child_exits(fresh_pools):
    """A process-pool worker (e.g. of ``rnecli batch``) that used threads=2 stops its own workers on
    exit (it leaves through os._exit: no atexit), so none is orphaned and their shared memory is freed."""
    import os
    import time
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing

    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()  # shared with the child: a slot it leaked would stay till we exit
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as executor:
        pids, slots = executor.submit(_use_workers_and_report).result()
    for slot in slots:
        assert not os.path.exists(f"/dev/shm/{slot}")
    for pid in pids:
        deadline = time.monotonic() + 5
        while os.path.exists(f"/proc/{pid}") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not os.path.exists(f"/proc/{pid}")


def _use_workers_and_report():
    from rnecli.dynamics import pool

    model = load_robot("sample_data/arm7.urdf")
    q = np.zeros((3000, model.n_joints))
    rnea(model, q, q, q, threads=2, block=512)
    status = pool.status(2)
    return list(status.pids), list(status.slot_names)
