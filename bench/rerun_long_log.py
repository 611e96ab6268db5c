"""How long a long log takes to record, and how big the .rrd gets.

    PYTHONPATH=. python bench/rerun_long_log.py [--seconds 600] [--rate 1000]

Runs ``run_torques`` on a synthetic arm7 motion (sums of sines, in 100 000-sample chunks) three
times: without a recording, with ``--rerun`` defaults (geometry at 100 Hz, series at full rate),
and with ``--rerun-decimate 10``; prints wall time and file sizes.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rnecli.loaders import load_robot  # noqa: E402
from rnecli.pipeline import TorqueOptions  # noqa: E402
from rnecli.recording import RerunRecorder  # noqa: E402
from rnecli.run import run_torques  # noqa: E402
from rnecli.trajectory import Trajectory  # noqa: E402


def chunks(model, seconds, rate, size=100_000):
    n = int(seconds * rate) + 1
    freq = np.linspace(0.1, 0.4, model.dof)
    for start in range(0, n, size):
        t = np.arange(start, min(n, start + size)) / rate
        q = 0.5 * np.sin(2 * np.pi * freq * t[:, None])
        yield Trajectory(time=t, joint_names=model.independent_names, position=q)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--rate", type=float, default=1000.0)
    args = parser.parse_args()
    robot = ROOT / "sample_data" / "arm7.urdf"
    model = load_robot(robot)
    options = TorqueOptions()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "out.csv"
        runs = (("no recording", None), ("--rerun", {}), ("--rerun --rerun-decimate 10", {"decimate": 10}))
        for label, recorder_args in runs:
            rrd = Path(folder) / "out.rrd"
            started = time.perf_counter()
            if recorder_args is None:
                summary = run_torques(robot, "synthetic", out, options, model=model,
                                      chunks=chunks(model, args.seconds, args.rate))
                size = "-"
            else:
                with RerunRecorder(model, robot, path=rrd, options=options, **recorder_args) as recorder:
                    summary = run_torques(robot, "synthetic", out, options, model=model,
                                          chunks=chunks(model, args.seconds, args.rate), observers=[recorder])
                size = f"{os.path.getsize(rrd) / 1e6:.1f} MB"
            elapsed = time.perf_counter() - started
            print(f"{label:<30} {summary.samples} samples: {elapsed:7.2f} s, .rrd {size}")


if __name__ == "__main__":
    main()
