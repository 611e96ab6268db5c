"""A seeded random kinematic tree written as a URDF: the benchmarks' own model generator.

Written as a file so that every consumer builds the model through its own loader — two checkouts
compared by ``core_compare.py``, rnecli and Pinocchio's URDF parser in ``bench.py`` — and the same
seed always gives the same robot. (The tests' random models live in ``tests/oracle.py``; the
benchmarks do not depend on the tests.)
"""

from __future__ import annotations

import numpy as np


def random_tree_urdf(n: int, seed: int = 3, prismatic_fraction: float = 0.0) -> str:
    """A humanoid-like tree of ``n`` joints: random parents among the earlier bodies, random axes
    (coordinate axes and oblique ones), placements, masses, centres of mass and inertias. Joints are
    revolute, or prismatic with probability ``prismatic_fraction`` (0 draws nothing more, so the
    revolute trees of a seed are the same whether or not the option exists)."""
    rng = np.random.default_rng(seed)
    links = ['<link name="base"/>']
    joints = []
    for i in range(n):
        parent = "base" if i == 0 else f"l{int(rng.integers(max(0, i - 4), i))}"
        axis = np.eye(3)[rng.integers(3)] if rng.random() < 0.7 else rng.normal(size=3)
        axis = axis / np.linalg.norm(axis)
        xyz, rpy, com = rng.uniform(-0.3, 0.3, 3), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-0.1, 0.1, 3)
        d = rng.uniform(0.01, 0.1, 3)
        kind = "prismatic" if prismatic_fraction > 0.0 and rng.random() < prismatic_fraction else "revolute"
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/>'
            f'<mass value="{rng.uniform(0.5, 5)}"/><inertia ixx="{d[1] + d[2]}" iyy="{d[0] + d[2]}" '
            f'izz="{d[0] + d[1]}" ixy="0" ixz="0" iyz="0"/></inertial></link>')
        joints.append(
            f'<joint name="j{i}" type="{kind}"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/><limit lower="-3" upper="3" effort="100" velocity="5"/>'
            '</joint>')
    return '<robot name="tree">' + "".join(links + joints) + "</robot>"
