#!/usr/bin/env python3
"""The dynamics core of two rnecli checkouts, timed in one run: is a change slower?

    python bench/core_compare.py --baseline /path/to/other/checkout [--rounds 7] [--samples 1000000]

Times ``rnecli.dynamics.inverse_dynamics`` (no friction, one thread) on the sample 7-DOF arm, the
two-armed torso and a seeded 32-DOF random tree (``random_tree.py``, written as a URDF, so both
checkouts build the same model through their own loaders). Each measurement runs in a fresh process
with that checkout first on ``sys.path``; the two checkouts alternate (A B A B …) so a drift of the
shared machine's speed hits both alike. Prints the median seconds of each and the median of the
per-pair ratios this/baseline.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from random_tree import random_tree_urdf

ROOT = Path(__file__).resolve().parents[1]

_TIMER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {root!r})
    import numpy as np
    from rnecli.loaders import load_robot
    from rnecli.dynamics import inverse_dynamics
    model = load_robot({robot!r})
    rng = np.random.default_rng(7)
    T = {samples}
    q, qd, qdd = (rng.uniform(-2, 2, (T, model.dof)) for _ in range(3))
    inverse_dynamics(model, q[:5000], qd[:5000], qdd[:5000], friction=False)  # trace, compile, warm caches
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        inverse_dynamics(model, q, qd, qdd, friction=False)
        best = min(best, time.perf_counter() - start)
    print(best)
""")


def measure(root: Path, robot: Path, samples: int) -> float:
    code = _TIMER.format(root=str(root), robot=str(robot), samples=samples)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(done.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", type=Path, required=True, help="the other checkout (its root folder)")
    parser.add_argument("--rounds", type=int, default=7, help="A/B pairs per robot")
    parser.add_argument("--samples", type=int, default=1_000_000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        tree = Path(scratch) / "tree32.urdf"
        tree.write_text(random_tree_urdf(32))
        robots = [ROOT / "sample_data" / "arm7.urdf", ROOT / "sample_data" / "torso_two_arms.urdf", tree]
        print(f"T = {args.samples}, {args.rounds} interleaved pairs, best of 3 calls per process")
        print(f"{'robot':<22} {'this s':>9} {'baseline s':>11} {'ratio':>7}")
        for robot in robots:
            ours, theirs, ratios = [], [], []
            for _ in range(args.rounds):
                a = measure(ROOT, robot, args.samples)
                b = measure(args.baseline.resolve(), robot, args.samples)
                ours.append(a)
                theirs.append(b)
                ratios.append(a / b)
            print(f"{robot.name:<22} {statistics.median(ours):9.4f} {statistics.median(theirs):11.4f} "
                  f"{statistics.median(ratios):7.3f}  (ratios {min(ratios):.3f}–{max(ratios):.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
