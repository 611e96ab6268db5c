#!/usr/bin/env python3
"""The compiled Newton–Euler kernels of two rnecli checkouts, compared as text: is a change op-for-op neutral?

    python bench/kernel_compare.py --baseline /path/to/other/checkout

The fast kernel is traced and compiled into straight-line Python (one numpy call per line). A change to
the tracer or to the recursion that leaves every generated line the same cannot change a result bit
or the kernel's speed. This script builds the same models in both checkouts (every sample robot, and
random trees of ``tests/oracle.py`` — revolute, continuous, prismatic, fixed and mimic joints, some with
armature), has each checkout compile every kernel variant (gravity zero, along z, oblique, per sample;
body loads on and off; wrench outputs on and off) through the public ``rnea``, captures each
kernel's source and its constants (the 0-d arrays ``k0, k1, …`` it reads), and compares them.

Each checkout runs in its own process with its root (and its ``tests/``, for ``oracle.py``) first on
``sys.path``. The source is captured by replacing the ``compile`` and ``exec`` that the checkout's
compiler module calls, so it works on code that has no ``kernel_source`` yet. Exit status 1 on any
difference, with the first differing line shown.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CAPTURE = textwrap.dedent("""
    import builtins, importlib, json, sys
    root = {root!r}
    sys.path[:0] = [root, root + "/tests"]
    import numpy as np
    from rnecli.dynamics import rnea
    from rnecli.loaders import load_robot
    from oracle import random_model

    captured = []
    compiler = None
    for name in ("rnecli.tracer", "rnecli.dynamics"):  # the module whose function calls compile and exec
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        # (an editable install may serve a module the other checkout lacks: it must be this checkout's)
        if module.__file__.startswith(root + "/") and "exec(compile(" in open(module.__file__).read():
            compiler = module
            break

    def capturing_compile(source, filename, mode):
        captured.append({{"source": source}})
        return builtins.compile(source, filename, mode)

    def capturing_exec(code, namespace):
        builtins.exec(code, namespace)
        captured[-1]["constants"] = {{k: float(v) for k, v in namespace.items()
                                     if k[:1] == "k" and k[1:].isdigit()}}

    import rnecli.dynamics
    assert compiler is not None and rnecli.dynamics.__file__.startswith(root + "/"), rnecli.dynamics.__file__
    compiler.compile = capturing_compile
    compiler.exec = capturing_exec

    models = {{}}
    for path in {robots!r}:
        models[path.rsplit("/", 1)[-1]] = load_robot(path)
    for seed in range(12):
        rng = np.random.default_rng(1000 + seed)
        model = random_model(rng, n_moving=int(rng.integers(1, 12)), n_fixed=int(rng.integers(0, 4)),
                             prismatic_fraction=[0.0, 0.3, 0.6, 1.0][seed % 4], tree=seed % 3 != 0,
                             mimic=seed % 5 == 1)
        if seed % 2:
            model = model.replace(armature=rng.uniform(0.0, 1.0, model.n_joints) * (rng.random(model.n_joints) < 0.6))
        models[f"random-{{seed}}"] = model

    out = {{}}
    for name, model in models.items():
        n = model.n_joints
        q = np.zeros((1, n))
        for gname, gravity in (("z", (0.0, 0.0, -9.81)), ("zero", (0.0, 0.0, 0.0)),
                               ("oblique", (0.3, -1.2, -9.7)), ("per-sample", np.array([[0.1, 0.2, -9.8]]))):
            for loads in (False, True):
                for wrenches in (False, True):
                    before = len(captured)
                    loads_kw = dict(body_force=np.zeros((1, n, 3)), body_moment=np.zeros((1, n, 3))) if loads else {{}}
                    rnea(model, q, q, q, gravity=gravity, wrenches=wrenches, **loads_kw)
                    key = f"{{name}} gravity={{gname}} loads={{loads}} wrenches={{wrenches}}"
                    out[key] = captured[-1] if len(captured) > before else None
    json.dump(out, sys.stdout)
""")


def capture(root: Path) -> dict:
    robots = sorted(str(p) for p in (ROOT / "sample_data").iterdir() if p.suffix in (".urdf", ".toml"))
    code = _CAPTURE.format(root=str(root), robots=robots)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=str(root))
    if done.returncode != 0:
        raise SystemExit(f"capturing the kernels of {root} failed:\n{done.stderr}")
    return json.loads(done.stdout)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", type=Path, required=True, help="the other checkout (its root folder)")
    args = parser.parse_args()
    ours, theirs = capture(ROOT), capture(args.baseline.resolve())
    assert ours.keys() == theirs.keys()
    differ = lines = kernels = 0
    assert any(v is not None for v in ours.values()) and any(v is not None for v in theirs.values())
    for key in ours:
        a, b = ours[key], theirs[key]
        if (a is None) != (b is None):
            differ += 1
            if differ <= 3:
                print(f"{key}: compiled in one checkout only")
            continue
        if a is None:
            continue
        kernels += 1
        lines += a["source"].count("\n")
        if a != b:
            differ += 1
            if differ <= 3:
                left, right = a["source"].splitlines(), b["source"].splitlines()
                at = next((k for k, (x, y) in enumerate(zip(left, right)) if x != y), min(len(left), len(right)))
                print(f"{key}: differs at line {at + 1} (of {len(left)} / {len(right)})")
                print(f"  this:     {left[at] if at < len(left) else '<end>'}")
                print(f"  baseline: {right[at] if at < len(right) else '<end>'}")
                if a["source"] == b["source"]:
                    print(f"  (same source; constants differ: {a['constants']} vs {b['constants']})")
    print(f"{kernels} kernels ({lines} lines) from {len({k.split(' ')[0] for k in ours})} models compared: "
          f"{differ} differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
