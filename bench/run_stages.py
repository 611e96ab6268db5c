"""Wall time of each shared stage of one in-process ``rnecli torques`` run, against its floor.

Wraps the stages' entry points (no profiler: cProfile's per-call cost would inflate the stages
made of many small numpy calls) and runs the command line once in this process:

* derivatives (``complete_derivatives``, central differences here) and the halo's concatenation;
* the dynamics (``inverse_dynamics``), of which friction;
* the report accumulation (``ReportAccumulator.on_chunk``), the derivative-noise estimate and the
  degrees hint (run observers);
* the writer's ``write`` (the caller's share: the writing runs on its own thread).

The floor of a stage is one numpy pass over the bytes it must read and write (one contiguous
``np.add(x, 0.0, out=y)`` over that many bytes, timed here): accumulation reads τ, q, q̇ (3 × 8·n
bytes a sample), derivatives read q and write q̇, q̈ (3 × 8·n), friction reads q̇ and writes its
torque (2 × 8·n). Usage (the input of ``bench/parquet.py``, or any trajectory)::

    python bench/run_stages.py sample_data/arm7.urdf in.parquet -o out.parquet
"""

from __future__ import annotations

import collections
import importlib
import sys
import time

import numpy as np

TIMES: dict[str, float] = collections.defaultdict(float)
CALLS: dict[str, int] = collections.defaultdict(int)
SAMPLES = [0]  # the samples the report saw


def wrap(module: str, name: str, label: str, owner: str | None = None) -> None:
    target = importlib.import_module(module)
    holder = getattr(target, owner) if owner else target
    function = getattr(holder, name)

    def timed(*args, **kwargs):
        started = time.perf_counter()
        if label == "report accumulation":
            SAMPLES[0] += args[1].trajectory.n_samples
        try:
            return function(*args, **kwargs)
        finally:
            TIMES[label] += time.perf_counter() - started
            CALLS[label] += 1
    setattr(holder, name, timed)


def pass_seconds_per_byte() -> float:
    """One contiguous numpy pass (read + write), per byte, best of 9 over 64 MiB."""
    x = np.random.default_rng(0).random(1 << 23)
    y = np.empty_like(x)
    best = float("inf")
    for _ in range(9):
        started = time.perf_counter()
        np.add(x, 0.0, out=y)
        best = min(best, time.perf_counter() - started)
    return best / (2 * x.nbytes)


def main(argv: list[str]) -> None:
    started = time.perf_counter()
    from rnecli.cli import main as cli

    wrap("rnecli.pipeline", "complete_derivatives", "derivatives")
    wrap("rnecli.pipeline", "concatenate", "derivatives' halo (concatenate)")
    wrap("rnecli.pipeline", "inverse_dynamics", "dynamics (inverse_dynamics)")
    wrap("rnecli.dynamics.inverse", "_with_friction", "  of which friction")
    wrap("rnecli.analysis.accumulate", "on_chunk", "report accumulation", "ReportAccumulator")
    wrap("rnecli.analysis.noise", "on_chunk", "derivative noise", "DerivativeNoise")
    wrap("rnecli.session", "on_chunk", "degrees hint", "DegreesHint")
    for module, owner in (("rnecli.io.parquet", "ColumnarResultWriter"), ("rnecli.io.csv", "CsvResultWriter")):
        if hasattr(importlib.import_module(module), owner):
            wrap(module, "write", "writer.write (caller's share)", owner)
    run_started = time.perf_counter()
    try:
        cli.main(["torques", *argv, "-q"], standalone_mode=False)
    except SystemExit:
        pass
    run = time.perf_counter() - run_started
    samples = SAMPLES[0]
    per_byte = pass_seconds_per_byte()
    from rnecli.loaders import load_robot

    n = load_robot(argv[0]).dof
    floors = {"report accumulation": 3, "derivatives": 3, "  of which friction": 2}
    print(f"imports + command line: {run_started - started:.3f} s; the run: {run:.3f} s; samples: {samples}")
    print("| stage | calls | wall s | floor s (one pass over its bytes) |\n|---|---|---|---|")
    for label, seconds in TIMES.items():
        floor = f"{floors[label] * 8 * n * samples * per_byte:.3f}" if label in floors and samples else ""
        print(f"| {label} | {CALLS[label]} | {seconds:.3f} | {floor} |")


if __name__ == "__main__":
    main(sys.argv[1:])
