"""Peak memory and time of ``rnecli torques`` with and without ``--plot``, on a long synthetic log.

    python bench/plot_memory.py --samples 1000000

Writes a CSV of the arm7 sample robot moving smoothly at 1 kHz (positions only, so q̇ and q̈ are
derived and the noise estimate runs too), then runs ``torques`` on it, interleaved, without a plot,
with ``--plot x.png`` and with ``--plot x.html``, and prints each run's wall time and peak RSS (the
child's ``ru_maxrss``). The picture's envelope keeps O(bins) values per series, so the peak RSS with
``--plot`` should be that of the run without it plus matplotlib's own (~tens of MB), whatever the length.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RNECLI = Path(sys.executable).parent / "rnecli"


def write_log(path: Path, samples: int) -> None:
    t = np.arange(samples) * 1e-3
    header = "time," + ",".join(f"position/arm7_joint{k}" for k in range(1, 8))
    with path.open("w") as f:
        f.write(header + "\n")
        for start in range(0, samples, 100_000):
            tt = t[start:start + 100_000]
            q = np.column_stack([tt] + [0.3 * np.sin(0.7 * tt + k) + 0.1 * k for k in range(7)])
            np.savetxt(f, q, delimiter=",", fmt="%.17g")


def measured(args) -> tuple[float, float]:
    """Wall time and peak RSS (MB) of one run, in a wrapper process of its own."""
    code = ("import resource, subprocess, sys, time; s = time.perf_counter(); "
            "subprocess.run(sys.argv[1:], check=True); "
            "print(time.perf_counter() - s, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)")
    out = subprocess.run([sys.executable, "-c", code, str(RNECLI), *args], check=True, capture_output=True,
                         text=True).stdout.split()
    return float(out[0]), float(out[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=1)
    a = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "log.csv"
        write_log(log, a.samples)
        print(f"{a.samples} samples, {log.stat().st_size / 1e6:.0f} MB of CSV")
        robot = ROOT / "sample_data" / "arm7.urdf"
        cases = {"no plot": [], "--plot png": ["--plot", os.path.join(folder, "x.png")],
                 "--plot html": ["--plot", os.path.join(folder, "x.html")]}
        results: dict[str, list] = {name: [] for name in cases}
        for _ in range(a.repeat):
            for name, extra in cases.items():  # interleaved
                results[name].append(measured(["torques", str(robot), str(log), "-o", os.path.join(folder, "o.csv"),
                                               "-q", *extra]))
        for name, values in results.items():
            times, rss = zip(*values)
            print(f"{name:12s} median {np.median(times):7.2f} s   peak RSS {max(rss):7.1f} MB")


if __name__ == "__main__":
    main()
