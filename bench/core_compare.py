#!/usr/bin/env python3
"""The dynamics core of two rnecli checkouts, timed in one run: is a change slower?

    python bench/core_compare.py --baseline /path/to/other/checkout [--rounds 7] [--samples 1000000]

Times ``rnecli.dynamics.inverse_dynamics`` (no friction, one thread) on the sample 7-DOF arm, the
two-armed torso and a seeded 32-DOF random tree (written as a URDF, so both checkouts build the same
model through their own loaders). Each measurement runs in a fresh process with that checkout first
on ``sys.path``; the two checkouts alternate (A B A B …) so a drift of the shared machine's speed hits
both alike. Prints the median seconds of each and the median of the per-pair ratios this/baseline.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np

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


def random_tree_urdf(n: int, seed: int = 3) -> str:
    """A humanoid-like tree of ``n`` revolute joints: random parents among the earlier bodies, random
    axes (coordinate axes and oblique ones), placements, masses, centres of mass and inertias."""
    rng = np.random.default_rng(seed)
    links = ['<link name="base"/>']
    joints = []
    for i in range(n):
        parent = "base" if i == 0 else f"l{int(rng.integers(max(0, i - 4), i))}"
        axis = np.eye(3)[rng.integers(3)] if rng.random() < 0.7 else rng.normal(size=3)
        axis = axis / np.linalg.norm(axis)
        xyz, rpy, com = rng.uniform(-0.3, 0.3, 3), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-0.1, 0.1, 3)
        d = rng.uniform(0.01, 0.1, 3)
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/>'
            f'<mass value="{rng.uniform(0.5, 5)}"/><inertia ixx="{d[1] + d[2]}" iyy="{d[0] + d[2]}" '
            f'izz="{d[0] + d[1]}" ixy="0" ixz="0" iyz="0"/></inertial></link>')
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/><limit lower="-3" upper="3" effort="100" velocity="5"/>'
            '</joint>')
    return '<robot name="tree">' + "".join(links + joints) + "</robot>"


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
