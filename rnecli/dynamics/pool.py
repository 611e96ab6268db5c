"""Worker processes for :func:`rnecli.dynamics.rnea` with ``threads`` ≥ 2.

The fast kernel is a straight line of ~850 numpy calls per block of samples; each call releases and
retakes the GIL, so threads serialise on it and gain nothing. Processes do not share a GIL: with
``threads = N`` the samples of a call are split between this process and N − 1 worker processes.

Design (one small pool per worker count, started lazily on first use and kept for later calls):

* each worker owns one shared-memory *slot* (:class:`multiprocessing.shared_memory.SharedMemory`)
  holding its inputs (q, q̇, q̈, and gravity / body loads when per-sample) and outputs (τ, joint
  force and moment) for up to ``capacity`` samples, laid out by :func:`_layout`;
* the model's kernel constants (a :class:`rnecli.dynamics.plan.Plan`, without its compiled kernels)
  are sent to a worker once per model; the worker traces and compiles the same kernel itself;
* per round, the parent copies each worker's share of the inputs into its slot (plain row copies),
  sends ``(model token, kernel key, sample count, block)`` through a pipe, computes its own share
  in-process meanwhile, then waits for every worker's reply and copies their outputs out.
  Calls longer than N × ``capacity`` samples go in several rounds.

Every sample goes through the same kernel, block by block, as with one thread (the kernel is
element-wise: a sample's result does not depend on its neighbours or the block edges), so the result
is bit-identical to ``threads = 1``.

Workers are started with ``fork`` when this process runs a single thread (cheap, nothing to import),
otherwise from the ``forkserver`` (forking a multi-threaded process can deadlock the child). They
are daemonic, ignore Ctrl-C (the parent handles it), exit when their pipe closes or the parent dies
(``PR_SET_PDEATHSIG`` on Linux, also after a SIGKILL of the parent; the resource tracker then
unlinks the shared memory), and
are stopped and joined at interpreter exit (no zombies). A worker that dies or fails makes the call
raise :class:`WorkerError` naming it; the pool is then discarded and the next call starts a new one.

:func:`status` tells what runs (worker pids, shared-memory slots), for tests and diagnostics.
"""

from __future__ import annotations

import atexit
import os
import queue
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..processes import die_with_parent, start_method
from .blocks import run_blocks
from .plan import Plan
from .recursion import kernel

SLOT_BYTES = 16 << 20  # shared memory per worker at the start; a round moves up to this much per worker
MODELS_KEPT = 8  # kernel plans a worker keeps (one per model recently used)


class WorkerError(RuntimeError):
    """An rnea worker process died or failed (an internal error, not bad input)."""


def _widths(plan: Plan) -> tuple[int, int, int, int]:
    """(q columns, q̇ / q̈ / τ columns, body-load rows, joint-wrench rows) of a plan's calls: a floating
    base (its body is the plan's extra joint) adds its 7 position and 6 velocity coordinates after the
    joints' and its body's load row; the joint wrenches stay one per joint."""
    n = plan.n
    return (n + 7, n + 6, n + 1, n) if len(plan.joints) > n else (n, n, n, n)


def _layout(widths: tuple[int, int, int, int], capacity: int, g_array: bool, loads: bool, wrenches: bool):
    """(name, shape, byte offset) of each array in a slot for ``capacity`` samples (``widths``: see
    :func:`_widths`)."""
    nq, nv, n_loads, n_wrenches = widths
    shapes: list[tuple[str, tuple[int, ...]]] = [("q", (capacity, nq)), ("qd", (capacity, nv)),
                                                 ("qdd", (capacity, nv))]
    if g_array:
        shapes.append(("g", (capacity, 3)))
    if loads:
        shapes += [("bf", (capacity, n_loads, 3)), ("bm", (capacity, n_loads, 3))]
    shapes.append(("tau", (capacity, nv)))
    if wrenches:
        shapes += [("force", (capacity, n_wrenches, 3)), ("moment", (capacity, n_wrenches, 3))]
    offset, out = 0, []
    for name, shape in shapes:
        out.append((name, shape, offset))
        offset += 8 * int(np.prod(shape))
    return out


def _bytes_per_sample(widths: tuple[int, int, int, int], g_array: bool, loads: bool, wrenches: bool) -> int:
    nq, nv, n_loads, n_wrenches = widths
    return 8 * (nq + 3 * nv + 3 * g_array + 6 * n_loads * loads + 6 * n_wrenches * wrenches)


def _copy_in(target: np.ndarray, series, first: int, size: int) -> None:
    """Samples ``first:first + size`` of ``series`` (an array, or a tuple of column parts side by side)
    into the first rows of ``target``."""
    if not isinstance(series, tuple):
        np.copyto(target[:size], series[first:first + size])
        return
    at = 0
    for part in series:
        width = part.shape[1]
        np.copyto(target[:size, at:at + width], part[first:first + size])
        at += width


def _views(buffer, layout) -> dict:
    return {name: np.ndarray(shape, float, buffer=buffer, offset=offset) for name, shape, offset in layout}


# ----- worker side ---------------------------------------------------------------------------------

def _worker_main(conn) -> None:
    """Serve requests from the parent until the pipe closes or ``None`` arrives."""
    import signal
    from multiprocessing import shared_memory

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A forked worker inherits the CLI's SIGTERM/SIGHUP handlers (which raise to clean up the
    # parent's outputs): a worker has none; it just stops. It also stops when the parent dies, even
    # by SIGKILL (its pipe may not close: a forked worker holds copies of the parent's ends).
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_DFL)
    die_with_parent()
    plans: dict = {}  # token → Plan (insertion order = age)
    shm = None
    workspaces: queue.SimpleQueue = queue.SimpleQueue()
    workspace_key = None
    try:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                return  # the parent is gone
            if message is None:
                return
            v = None  # no view of the slot may outlive a request (the slot can be replaced)
            kind = message[0]
            try:
                if kind == "plan":
                    _, token, plan = message
                    plans[token] = plan
                    while len(plans) > MODELS_KEPT:
                        plans.pop(next(iter(plans)))
                    continue  # no reply: the pipe keeps order, the next "run" uses it
                if kind == "attach":
                    if shm is not None:
                        shm.close()
                    shm = shared_memory.SharedMemory(name=message[1])
                    conn.send(("ok",))
                    continue
                _, token, key, capacity, size, block = message  # "run"
                plan = plans[token]
                compiled = kernel(plan, *key)
                base, loads, wrenches = key
                g_array = base == ("array",) * 3
                assert shm is not None, "a run request before the slot was attached"
                v = _views(shm.buf, _layout(_widths(plan), capacity, g_array, loads, wrenches))
                if workspace_key != (token, key, block):  # scratch buffers fit one kernel
                    workspaces, workspace_key = queue.SimpleQueue(), (token, key, block)
                run_blocks(compiled, (v["q"], v["qd"], v["qdd"], v.get("g"), v.get("bf"), v.get("bm")),
                           (v["tau"], v.get("force"), v.get("moment")), 0, size, block, workspaces)
                del v
                conn.send(("ok",))
            except Exception:  # report it; the parent raises WorkerError
                import traceback

                conn.send(("error", traceback.format_exc()))
    finally:
        if shm is not None:
            try:
                shm.close()
            except BufferError:
                pass
        conn.close()


# ----- parent side ---------------------------------------------------------------------------------

class _Pool:
    def __init__(self, n_workers: int):
        import multiprocessing
        from multiprocessing import shared_memory

        self.pid = os.getpid()
        self.lock = threading.Lock()  # one call at a time: the pipes carry one request each
        method = start_method()
        context: Any = multiprocessing.get_context(method)
        if method == "forkserver":  # a no-op once the server runs (e.g. started by rnecli.batch)
            context.set_forkserver_preload(["numpy", "rnecli.dynamics", "rnecli.dynamics.pool"])
        self.workers = []  # (process, connection, shared memory)
        self.sent: list[dict] = []  # per worker: the tokens of the plans it holds, oldest first
        self.slot_bytes = SLOT_BYTES
        try:
            for _ in range(n_workers):
                # The slot first: that starts the resource tracker, which the worker then shares,
                # so its own registration of the slot is dropped when this process unlinks it.
                shm = shared_memory.SharedMemory(create=True, size=self.slot_bytes)
                parent_end, child_end = context.Pipe()
                process = context.Process(target=_worker_main, args=(child_end,), daemon=True,
                                          name="rnecli-rnea")
                try:
                    process.start()
                except BaseException:
                    _release(shm)
                    raise
                child_end.close()
                self.workers.append((process, parent_end, shm))
                self.sent.append({})
                parent_end.send(("attach", shm.name))
            for k in range(n_workers):
                self._reply(k)
        except BaseException:
            self.close()
            raise

    def _send(self, k: int, message) -> None:
        process, conn, _ = self.workers[k]
        try:
            conn.send(message)
        except (OSError, EOFError):
            process.join(1.0)
            raise WorkerError(f"rnea worker process {process.pid} died (exit code {process.exitcode}); "
                              "killed, or out of memory?") from None

    def _reply(self, k: int):
        process, conn, _ = self.workers[k]
        try:
            answer = conn.recv()
        except (EOFError, OSError):
            process.join(1.0)
            raise WorkerError(f"rnea worker process {process.pid} died (exit code {process.exitcode}); "
                              "killed, or out of memory?") from None
        if answer[0] != "ok":
            raise WorkerError(f"rnea worker process {process.pid} failed:\n{answer[1]}")

    def _grow(self, needed: int) -> None:
        """Give every worker a slot of at least ``needed`` bytes."""
        from multiprocessing import shared_memory

        size = max(needed, 2 * self.slot_bytes)
        for k, (process, conn, old) in enumerate(self.workers):
            shm = shared_memory.SharedMemory(create=True, size=size)
            self.workers[k] = (process, conn, shm)
            _release(old)
            self._send(k, ("attach", shm.name))
        for k in range(len(self.workers)):
            self._reply(k)
        self.slot_bytes = size

    def run(self, plan: Plan, key, block, inputs, outputs) -> None:
        try:
            self._run(plan, key, block, inputs, outputs)
        except BaseException:  # a worker died or failed, or Ctrl-C: replies may be outstanding
            _discard(self)
            raise

    def _run(self, plan: Plan, key, block, inputs, outputs) -> None:
        base, loads, wrenches = key
        T = (inputs[0][0] if isinstance(inputs[0], tuple) else inputs[0]).shape[0]
        widths = _widths(plan)
        g_array = inputs[3] is not None
        per_sample = _bytes_per_sample(widths, g_array, loads, wrenches)
        if per_sample * block > self.slot_bytes:
            self._grow(per_sample * block)
        capacity = self.slot_bytes // per_sample // block * block  # whole blocks per worker
        layout = _layout(widths, capacity, g_array, loads, wrenches)
        views = [_views(shm.buf, layout) for _, _, shm in self.workers]
        token = plan.token
        for k in range(len(self.workers)):
            if token not in self.sent[k]:
                self._send(k, ("plan", token, plan.without_kernels()))
                # The worker keeps the MODELS_KEPT plans it received last and forgets the oldest:
                # forget it here too, so that it is sent again when that model comes back.
                self.sent[k][token] = None
                while len(self.sent[k]) > MODELS_KEPT:
                    self.sent[k].pop(next(iter(self.sent[k])))
        compiled = kernel(plan, *key)
        workspaces: queue.SimpleQueue = queue.SimpleQueue()
        parties = len(self.workers) + 1
        names_in = ["q", "qd", "qdd", "g", "bf", "bm"]
        names_out = ["tau", "force", "moment"]
        start = 0
        while start < T:
            total = min(T - start, parties * capacity)
            share = min(capacity, -(-total // parties // block) * block)  # whole blocks, rounded up
            # The workers take the first shares (copied in now), this process the rest.
            ranges = []
            at = start
            for k in range(len(self.workers)):
                size = min(share, start + total - at)
                if size <= 0:
                    break
                ranges.append((k, at, size))
                at += size
            for k, first, size in ranges:
                v = views[k]
                for name, array in zip(names_in, inputs):
                    if array is not None:
                        _copy_in(v[name], array, first, size)
                self._send(k, ("run", token, key, capacity, size, block))
            run_blocks(compiled, inputs, outputs, at, start + total, block, workspaces)
            for k, _, _ in ranges:
                self._reply(k)
            for k, first, size in ranges:
                v = views[k]
                for name, array in zip(names_out, outputs):
                    if array is not None:
                        np.copyto(array[first:first + size], v[name][:size])
            start += total
        del views

    def close(self) -> None:
        """Stop the workers (politely, then by force), reap them, free the shared memory."""
        for _, conn, _ in self.workers:
            try:
                conn.send(None)
            except (OSError, ValueError):
                pass
        for process, conn, shm in self.workers:
            process.join(2.0)
            if process.is_alive():
                process.terminate()
                process.join(2.0)
            if process.is_alive():
                process.kill()
                process.join()
            conn.close()
            _release(shm)
        self.workers = []


def _release(shm) -> None:
    try:
        shm.close()
    except BufferError:  # a view is still alive somewhere; the mapping goes with the process
        pass
    try:
        shm.unlink()
    except FileNotFoundError:
        pass


_pools: dict = {}  # worker count → _Pool
_lock = threading.Lock()


def _discard(pool: _Pool) -> None:
    with _lock:
        for k, p in list(_pools.items()):
            if p is pool:
                del _pools[k]
    pool.close()


def run(plan: Plan, key, threads: int, block: int, inputs, outputs) -> bool:
    """Compute ``outputs`` from ``inputs`` (see :func:`rnecli.dynamics.blocks.run_blocks`) with this process
    and ``threads`` − 1 workers. False (nothing done) where worker processes cannot be started here
    (a daemonic process may not have children): the caller then computes in-process."""
    pool = start(threads)
    if pool is None:
        return False
    if not pool.lock.acquire(blocking=False):
        return False  # another thread of this process is using these workers: compute in-process
    try:
        pool.run(plan, key, block, inputs, outputs)
    finally:
        pool.lock.release()
    return True


def start(threads: int):
    """The pool for ``threads`` (started now if need be), or None where worker processes cannot be
    started (a daemonic process may not have children).

    Starting it early, while this process is small, is cheaper: a forked worker shares this
    process's pages copy-on-write, so every page this process writes afterwards that existed at the
    fork costs a page copy."""
    import multiprocessing

    with _lock:
        pool = _pools.get(threads)
        if pool is not None and pool.pid != os.getpid():  # inherited through a fork: not ours
            del _pools[threads]
            pool = None
        if pool is None:
            if multiprocessing.current_process().daemon:
                return None
            pool = _pools[threads] = _Pool(threads - 1)
            _register_finalizer()
    return pool


@dataclass(frozen=True)
class PoolStatus:
    """What runs for one worker count: the workers' process ids, the names of their shared-memory
    slots (as under /dev/shm) and the slots' size in bytes."""

    pids: tuple[int, ...]
    slot_names: tuple[str, ...]
    slot_bytes: int


def status(threads: int) -> PoolStatus | None:
    """The pool of this process for ``threads``, or None if none runs (never started, shut down, or
    discarded after a worker failed)."""
    with _lock:
        pool = _pools.get(threads)
        if pool is None or pool.pid != os.getpid():
            return None
        return PoolStatus(tuple(process.pid for process, _, _ in pool.workers),
                          tuple(shm.name.lstrip("/") for _, _, shm in pool.workers), pool.slot_bytes)


def shutdown() -> None:
    """Stop every worker of this process (also run at interpreter exit, and when this process is
    itself a multiprocessing worker that exits)."""
    with _lock:
        pools = list(_pools.items())
        _pools.clear()
    for _, pool in pools:
        if pool.pid == os.getpid():
            pool.close()


atexit.register(shutdown)
_finalizer = None


def _register_finalizer() -> None:
    """A multiprocessing child leaves through ``os._exit`` (no atexit); its exit function runs
    the finalizers of priority ≥ 0 before terminating daemonic children, so ours stops them first."""
    global _finalizer
    if _finalizer is None or not _finalizer.still_active():
        from multiprocessing import util

        _finalizer = util.Finalize(None, shutdown, exitpriority=10)
