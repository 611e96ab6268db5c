#!/usr/bin/env python3
"""What a compiled kernel would gain: the traced kernel's own operations emitted as C, measured.

    python bench/compiled_prototype.py                  # the 32-DOF tree, arm7 and Talos floating
    python bench/compiled_prototype.py --robots tree --rounds 9

A prototype for the README's "what limits the kernel" (issue 17), not part of rnecli and not a
dependency: it needs a C compiler on the machine (``cc``) and is skipped without one. It takes the
compiled numpy kernel that ``rnea`` runs (its source, one numpy call a line, and its constants),
writes every line as the same IEEE operation on one sample — ``w5 = w3 * k2;`` with each scratch
row a local double, the constants as exact hexadecimal literals — inside one loop over the
samples, reading the inputs sample-major straight from the (T, n) arrays and writing τ likewise
(no transposed blocks, no intermediate arrays: every intermediate stays in a register or L1).
Built with ``-O2 -ffp-contract=off`` (no fused multiply-add: each product is rounded as numpy
rounds it), so the only operation that may differ from numpy's is ``tan`` (libm's against numpy's).

For each robot, interleaved rounds time the C loop, rnecli's ``rnea`` (one process) and
``pinocchio.rneaInParallel(1)`` on the same samples; printed: median rates, the median of the
per-round ratios, and how many of the τ values are bit-identical to rnea's (and the largest
relative difference).
"""

from __future__ import annotations

import argparse
import ctypes
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from random_tree import random_tree_urdf

ROOT = Path(__file__).resolve().parents[1]
_CALL = re.compile(r"^\s+(_\w+)\((.*)\)$")
_C_OPS = {"_add": "+", "_sub": "-", "_mul": "*", "_div": "/"}


def c_source(kernel, q_width: int, n_tau: int) -> str:
    """The C translation of a compiled kernel without loads or wrench outputs (constant gravity)."""
    namespace = kernel.function.__globals__
    inputs: dict = {}
    outputs: dict = {}
    body = []

    def value(name: str) -> str:
        if name in inputs:
            return inputs[name]
        if re.fullmatch(r"k\d+", name):
            return float(namespace[name]).hex()
        return name
    for line in kernel.source.splitlines()[1:]:
        stripped = line.strip()
        match = re.fullmatch(r"(q|qd|qdd)_(\d+) = \1\[(\d+)\]", stripped)
        if match:
            inputs[f"{match[1]}_{match[2]}"] = f"{match[1]}[{int(match[3])}]"
            continue
        match = re.fullmatch(r"tau_(\d+) = tau\[(\d+)\]", stripped)
        if match:
            outputs[f"tau_{match[1]}"] = f"tau[{int(match[2])}]"
            continue
        if stripped.endswith("= W"):
            buffers = [b.strip() for b in stripped[:-3].split(",") if b.strip()]
            body.append("double " + ", ".join(buffers) + ";")
            continue
        match = re.fullmatch(r"(tau_\d+)\.fill\((k\d+)\)", stripped)
        if match:
            body.append(f"{outputs[match[1]]} = {value(match[2])};")
            continue
        match = _CALL.match(line)
        assert match, f"cannot translate: {line}"
        function, args = match[1], [a.strip() for a in match[2].split(",")]
        if function in _C_OPS:
            body.append(f"{args[2]} = {value(args[0])} {_C_OPS[function]} {value(args[1])};")
        elif function == "_tan":
            body.append(f"{args[1]} = tan({value(args[0])});")
        elif function == "_neg":
            target = outputs.get(args[1], args[1])
            body.append(f"{target} = -{value(args[0])};")
        elif function == "_copyto":
            body.append(f"{outputs[args[0]]} = {value(args[1])};")
        else:
            raise AssertionError(f"cannot translate: {line}")
    loop = "\n".join("        " + statement for statement in body)
    return f"""#include <math.h>
void rnea(const double *q_all, const double *qd_all, const double *qdd_all, double *tau_all, long T)
{{
    for (long i = 0; i < T; ++i) {{
        const double *q = q_all + i * {q_width}, *qd = qd_all + i * {n_tau}, *qdd = qdd_all + i * {n_tau};
        double *tau = tau_all + i * {n_tau};
{loop}
    }}
}}
"""


def build(source: str, folder: Path):
    path = folder / "kernel.c"
    path.write_text(source)
    library = folder / "kernel.so"
    started = time.perf_counter()
    subprocess.run(["cc", "-O2", "-ffp-contract=off", "-fno-fast-math", "-shared", "-fPIC", "-o", str(library),
                    str(path), "-lm"], check=True)
    function = ctypes.CDLL(str(library)).rnea
    function.restype = None
    function.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_long]
    return function, time.perf_counter() - started


def compare(name: str, path: Path, samples: int, rounds: int, folder: Path) -> None:
    import pinocchio as pin

    from rnecli.dynamics import BaseMotion, rnea
    from rnecli.dynamics.plan import plan_for
    from rnecli.dynamics.recursion import base_acceleration, kernel
    from rnecli.loaders import load_robot

    floating = name == "talos"
    model = load_robot(path)
    pm = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer()) if floating else pin.buildModelFromUrdf(str(path))
    if floating:
        model = model.with_floating_base()
    n = model.n_joints
    compiled = kernel(plan_for(model), base_acceleration((0.0, 0.0, -9.81)), False, False)
    q_width, n_tau = n + 7 * floating, n + 6 * floating  # a free flyer: 7 position coordinates, 6 velocity
    function, seconds = build(c_source(compiled, q_width, n_tau), folder)
    v_index = np.array([pm.joints[pm.getJointId(j)].idx_v for j in model.joint_names])
    q_index = np.array([pm.joints[pm.getJointId(j)].idx_q for j in model.joint_names])
    rng = np.random.default_rng(0)
    T = samples
    q, qd, qdd = rng.uniform(-1.5, 1.5, (T, n)), rng.normal(size=(T, n)), rng.normal(size=(T, n))
    Q, V, A = (np.zeros((m, T), order="F") for m in (pm.nq, pm.nv, pm.nv))
    Q[q_index], V[v_index], A[v_index] = q.T, qd.T, qdd.T
    kwargs = {}
    wide = (q, qd, qdd)
    if floating:
        quat = rng.normal(size=(T, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        w, dw, a, p, v = (rng.normal(size=(T, 3)) for _ in range(5))
        base = BaseMotion(quat, w, a, dw, position=p, linear_velocity=v)
        kwargs["base"] = base
        wide = tuple(np.ascontiguousarray(np.hstack([x, y])) for x, y in zip(wide, base.coordinates(T)))
        Q[0:3], Q[3:7], V[0:3], V[3:6] = p.T, quat.T, v.T, w.T
        A[0:3], A[3:6] = (a - np.cross(w, v)).T, dw.T
    tau_c = np.empty((T, n_tau))
    out = np.zeros((pm.nv, T), order="F")
    pool = pin.ModelPool(pm, 1)
    jobs = {
        "C loop": lambda: function(*(x.ctypes.data for x in wide), tau_c.ctypes.data, T),
        "rnecli rnea": lambda: rnea(model, q, qd, qdd, wrenches=False, **kwargs),
        "pin.rneaInParallel(1)": lambda: pin.rneaInParallel(1, pool, Q, V, A, out),
    }
    for job in jobs.values():
        job()
    times: dict = {key: [] for key in jobs}
    for _ in range(rounds):
        for key, job in jobs.items():
            started = time.process_time()
            job()
            times[key].append(time.process_time() - started)
    ours = rnea(model, q, qd, qdd, wrenches=False, **kwargs)[0]
    same = np.count_nonzero(tau_c == ours)
    diff = np.abs(tau_c - ours).max() / np.abs(ours).max()
    print(f"{name} ({n} joints{' + free flyer' if floating else ''}), {T:.0e} samples, {rounds} interleaved rounds, "
          f"process CPU time (C built in {seconds:.1f} s from {compiled.n_lines} kernel lines):")
    for key in jobs:
        print(f"  {key:<22} {T / statistics.median(times[key]):10.4g} samples/s")
    pairs = (("C loop", "rnecli rnea"), ("C loop", "pin.rneaInParallel(1)"), ("rnecli rnea", "pin.rneaInParallel(1)"))
    for a, b in pairs:
        ratios = [y / x for x, y in zip(times[a], times[b])]
        print(f"  {a} vs {b}: median {statistics.median(ratios):.2f}× (range {min(ratios):.2f}–{max(ratios):.2f})")
    print(f"  τ bit-identical to rnea's: {same} of {tau_c.size} (largest relative difference {diff:.1e})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", choices=("arm7", "tree", "talos"), default=["tree", "arm7", "talos"])
    parser.add_argument("--samples", type=float, default=1e5)
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args(argv)
    if shutil.which("cc") is None:
        print("no C compiler (cc) on this machine: nothing to measure")
        return 0
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        paths = {"arm7": ROOT / "sample_data" / "arm7.urdf", "tree": folder / "tree32.urdf",
                 "talos": ROOT / "tests" / "data" / "floating" / "talos_reduced.urdf"}
        paths["tree"].write_text(random_tree_urdf(32, seed=2026, prismatic_fraction=0.1))
        for name in args.robots:
            sub = folder / name
            sub.mkdir()
            compare(name, paths[name], int(args.samples), args.rounds, sub)
    return 0


if __name__ == "__main__":
    sys.exit(main())
