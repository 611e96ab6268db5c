"""Running a compiled kernel over a trajectory, one block of samples at a time.

A block is ``BLOCK`` samples (or fewer, at the end): small enough that every temporary of the kernel
stays in cache, worked on contiguous per-component rows (one (N,) array per joint and x/y/z
component: the inputs are transposed in, the outputs transposed out). The scratch buffers of a
block size are reused through a queue of workspaces.
"""

from __future__ import annotations

import queue

import numpy as np

from ..tracer import Kernel

BLOCK = 4096  # samples per block: the 7-DOF arm's ~56 temporaries of 32 KiB fit a 2 MiB L2 cache


def run_blocks(kernel: Kernel, inputs, outputs, start: int, stop: int, block: int, workspaces: queue.SimpleQueue):
    """Run ``kernel`` on samples ``start:stop`` of ``inputs`` (q, q̇, q̈ (T, n), gravity (T, 3) or
    None, body force and moment (T, n, 3) or None), ``block`` samples at a time, into ``outputs``
    (τ (T, n), joint force and moment (T, n, 3) or None). ``workspaces``: a queue of reusable scratch
    buffers (lists of ``kernel.n_buffers`` arrays of one block's length)."""
    function, n_buffers = kernel.function, kernel.n_buffers
    q_full, qd_full, qdd_full, g, body_force, body_moment = inputs
    tau, force, moment = outputs
    n = tau.shape[1]
    for first in range(start, stop, block):
        last = min(first + block, stop)
        size = last - first
        try:
            ws = workspaces.get_nowait()
        except queue.Empty:
            ws = None
        if ws is None or ws[0].shape[0] != size:
            ws = [np.empty(size) for _ in range(n_buffers)]
        rows = [np.ascontiguousarray(a[first:last].T) for a in (q_full, qd_full, qdd_full)]
        g_rows = None if g is None else np.ascontiguousarray(-g[first:last].T)
        bf = bm = None
        if body_force is not None:
            bf, bm = body_force[first:last], body_moment[first:last]
        tau_rows = np.empty((n, size))
        f_rows = m_rows = None
        if force is not None:  # one per joint: a floating base's six wrench rows are in tau only
            f_rows = np.empty((force.shape[1], 3, size))
            m_rows = np.empty((force.shape[1], 3, size))
        function(*rows, g_rows, bf, bm, tau_rows, f_rows, m_rows, ws)
        tau[first:last] = tau_rows.T
        if force is not None and f_rows is not None and m_rows is not None:
            force[first:last] = f_rows.transpose(2, 0, 1)
            moment[first:last] = m_rows.transpose(2, 0, 1)
        if size == block:
            workspaces.put(ws)
