"""How many samples a chunk holds: the default ``--chunk-size``, scaled to the width of the run.

A run streams its trajectory in chunks of samples (:mod:`rnecli.pipeline`); a chunk's working
memory grows with the samples it holds *and* with the width of each sample: the joint columns in,
the derivatives, the per-body kinematics of the dynamics (rotations, twists, wrenches of every
body), the result columns out. A fixed 65536 samples is ~0.3 GiB for a 7-joint arm but ~1.3 GiB
for a 32-joint floating humanoid with two force/torque sensors, so the default is a *byte budget*
(:data:`rnecli.defaults.CHUNK_BYTES`) divided by an estimate of the bytes per sample, capped at
:data:`rnecli.defaults.CHUNK_SAMPLES` (the 7-joint arm keeps its 65536) and rounded down to a
multiple of :data:`rnecli.defaults.CHUNK_MIN_SAMPLES`.

The estimate is linear in the moving bodies (a floating base counts its 6 DOF as 6 more) and the
load series, with coefficients measured from the peak resident memory of ``rnecli torques``
CSV → CSV runs (arm7: ~4.4 kB per sample at 65536 samples; Talos, 32 joints: ~17 kB fixed,
~20 kB floating with two wrench sensors). Results never depend on the chunk length
(tests/test_chunking.py): this is only about memory (and cache: narrower chunks are also faster
for wide robots).

Cheap to import (no numpy): the command line reads it before any data.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from . import defaults

if TYPE_CHECKING:
    from .model import RobotModel

#: A floating base's 6 coordinates, counted as bodies by the estimate (base pose and rates in, base
#: wrench out, the base's rows of every per-body array).
FLOATING_BASE_BODIES = 6
#: Joint reaction wrenches (--wrenches): a (T, n, 3) force and moment per joint and 6 columns out each,
#: measured: about three times the memory per body (Talos at 16384 samples: +29 kB per sample).
WRENCHES_FACTOR = 3


def row_bytes(model: "RobotModel", *, wrenches: bool = False, loads: int = 0) -> int:
    """Estimated working memory of one sample of a chunk, in bytes: ``model``'s moving joints (a
    floating base adds :data:`FLOATING_BASE_BODIES`), times 2 with joint reaction wrenches, plus
    ``loads`` time-varying load series (``wrench/<link>/…`` columns, wrench topics), each one more
    body's worth (6 columns in, a (T, 3) force and moment through the recursion)."""
    bodies = model.n_joints + (FLOATING_BASE_BODIES if model.floating else 0)
    per_body = defaults.CHUNK_BODY_BYTES * (WRENCHES_FACTOR if wrenches else 1)
    return defaults.CHUNK_ROW_BYTES + per_body * bodies + defaults.CHUNK_BODY_BYTES * loads


def chunk_rows(model: "RobotModel", *, wrenches: bool = False, loads: int = 0,
               budget: int = defaults.CHUNK_BYTES) -> int:
    """The default samples per chunk for a run of ``model`` (see the module doc): ``budget`` bytes
    over :func:`row_bytes`, at most :data:`~rnecli.defaults.CHUNK_SAMPLES`, a multiple of
    :data:`~rnecli.defaults.CHUNK_MIN_SAMPLES` and never fewer."""
    rows = budget // row_bytes(model, wrenches=wrenches, loads=loads)
    # A multiple of the minimum: chunk edges stay at round sample counts (no effect on results).
    rows = rows // defaults.CHUNK_MIN_SAMPLES * defaults.CHUNK_MIN_SAMPLES
    return int(min(defaults.CHUNK_SAMPLES, max(defaults.CHUNK_MIN_SAMPLES, rows)))
