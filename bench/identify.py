"""Benchmark of ``rnecli identify``: a 7-DOF arm (sample_data/arm7.urdf) from a log of N samples (default
1e6 at 1 kHz) with positions, velocities, accelerations and measured effort, end to end through the
command line, in a child process whose peak RSS is reported (bounded memory: it must not grow with N).

    python bench/identify.py                  # 1e6 samples
    python bench/identify.py --samples 200000 --samples 1000000   # RSS at two lengths
    python bench/identify.py --repeat 3       # the median of three runs (the machine may be shared)

The log is written once per length (a Fourier trajectory through the true model — the file's arm with a
2 kg payload — plus noise on the effort) to a temporary folder, with pyarrow's CSV writer.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "sample_data" / "arm7.urdf"


def write_log(path: Path, samples: int, rate: float = 1000.0, seed: int = 1) -> None:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    from rnecli.dynamics import inverse_dynamics
    from rnecli.loaders import load_robot
    from rnecli.model import JointSpec, LinkSpec, build_model
    from rnecli.loaders import read_description

    description = read_description(ARM)
    description.links.append(LinkSpec("payload", mass=2.0, com=[0.01, 0.0, 0.05], inertia=np.eye(3) * 4e-3))
    description.joints.append(JointSpec("payload_fixed", "fixed", "arm7_tcp", "payload"))
    true_model = build_model(description)
    model = load_robot(ARM)
    rng = np.random.default_rng(seed)
    dof = model.dof
    lower, upper = model.lower[model.independent], model.upper[model.independent]
    center, half = 0.5 * (lower + upper), 0.45 * (upper - lower)
    harmonics = 8
    w = 2 * np.pi * 0.1 * np.arange(1, harmonics + 1)
    a, b = rng.normal(size=(2, dof, harmonics)) / np.arange(1, harmonics + 1)
    names = model.independent_names
    writer = None
    block = 100_000
    try:
        for start in range(0, samples, block):
            t = np.arange(start, min(start + block, samples)) / rate
            phase = np.outer(t, w)
            s, c = np.sin(phase), np.cos(phase)
            scale = 1.0 / (np.abs(a).sum(axis=1) + np.abs(b).sum(axis=1)) * half
            q = (s @ a.T + c @ b.T) * scale + center
            qd = ((c * w) @ a.T - (s * w) @ b.T) * scale
            qdd = (-(s * w**2) @ a.T - (c * w**2) @ b.T) * scale
            tau = inverse_dynamics(true_model, q, qd, qdd).tau + rng.normal(size=q.shape) * 0.05
            columns = {"time": t}
            for k, quantity in enumerate(("position", "velocity", "acceleration", "effort")):
                values = (q, qd, qdd, tau)[k]
                for j, name in enumerate(names):
                    columns[f"{quantity}/{name}"] = values[:, j]
            table = pa.table(columns)
            if writer is None:
                writer = pacsv.CSVWriter(str(path), table.schema)
            writer.write_table(table)
    finally:
        if writer is not None:
            writer.close()


def run(log: Path, out: Path) -> tuple[float, float]:
    """Wall time (s) and the child's peak RSS (MB) of one `rnecli identify` run."""
    command = [sys.executable, "-c", "from rnecli.cli import main; main()", "identify", str(ARM), str(log),
               "-o", str(out), "-q"]
    script = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
              "r = subprocess.run(sys.argv[1:]); e = time.perf_counter() - t; "
              "print(e, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024); sys.exit(r.returncode)")
    result = subprocess.run([sys.executable, "-c", script, *command], capture_output=True, text=True, cwd=ROOT)
    if result.returncode != 0:
        raise SystemExit(result.stderr)
    elapsed, rss = result.stdout.split()
    return float(elapsed), float(rss)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, action="append", help="log length(s); default 1000000")
    parser.add_argument("--repeat", type=int, default=2, help="runs per length; the median is reported (default 2)")
    args = parser.parse_args()
    lengths = args.samples or [1_000_000]
    with tempfile.TemporaryDirectory() as folder:
        for samples in lengths:
            log = Path(folder) / f"log_{samples}.csv"
            started = time.perf_counter()
            write_log(log, samples)
            print(f"wrote {samples} samples ({log.stat().st_size / 1e6:.0f} MB) in "
                  f"{time.perf_counter() - started:.1f} s")
            runs = [run(log, Path(folder) / "identified.toml") for _ in range(max(1, args.repeat))]
            for elapsed, rss in runs:
                print(f"rnecli identify, 7-DOF arm, {samples} samples: {elapsed:.1f} s, peak RSS {rss:.0f} MB")
            print(f"  median of {len(runs)}: {np.median([r[0] for r in runs]):.1f} s, "
                  f"peak RSS {max(r[1] for r in runs):.0f} MB")


if __name__ == "__main__":
    main()
