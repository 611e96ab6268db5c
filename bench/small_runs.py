"""Small runs, whole process: the model cache's effect (issue 17's "small runs" target).

Times, interleaved, ``--repeats`` times each (median and best), in fresh processes:

* ``rnecli --help``;
* ``rnecli info sample_data/arm7.urdf`` with the cache warm, and with ``--no-cache``;
* the README's run command (``rnecli torques sample_data/arm7.urdf sample_data/arm7_trajectory.csv
  -o …``) with the cache warm, and with ``--no-cache``;
* ``python -c "import numpy"``, the floor of any run that computes.

The cache lives in a fresh temporary folder (``XDG_CACHE_HOME``), warmed by one run first.

    .venv/bin/python bench/small_runs.py --repeats 7
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_data"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    scratch = Path(tempfile.mkdtemp(prefix="rnecli-small-"))
    env = dict(os.environ, XDG_CACHE_HOME=str(scratch / "cache"))
    env.pop("RNECLI_NO_CACHE", None)
    # An installed rnecli has its bytecode (pip compiles it; an editable install writes it on first
    # import): with PYTHONDONTWRITEBYTECODE set, every run would compile rnecli's sources again.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    rnecli = [sys.executable, "-m", "rnecli.cli"]
    run = [*rnecli, "torques", SAMPLE / "arm7.urdf", SAMPLE / "arm7_trajectory.csv", "-o", scratch / "out.csv"]
    jobs = {
        "python -c 'import numpy' (floor)": [sys.executable, "-c", "import numpy"],
        "rnecli --help": [*rnecli, "--help"],
        "rnecli info arm7.urdf (cached)": [*rnecli, "info", SAMPLE / "arm7.urdf"],
        "rnecli info arm7.urdf --no-cache": [*rnecli, "info", SAMPLE / "arm7.urdf", "--no-cache"],
        "README run command (cached)": run,
        "README run command --no-cache": [*run, "--no-cache"],
    }
    subprocess.run([str(a) for a in run], env=env, check=True, capture_output=True)  # warm the cache
    walls: dict[str, list[float]] = {name: [] for name in jobs}
    cpus: dict[str, list[float]] = {name: [] for name in jobs}
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for _ in range(args.repeats):
        for name, job in jobs.items():
            started = time.perf_counter()
            process = subprocess.Popen([str(a) for a in job], env=env, stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL)
            _, status, usage = os.wait4(process.pid, 0)
            walls[name].append(time.perf_counter() - started)
            process.returncode = status  # reaped here, not by Popen
            if status != 0:
                raise SystemExit(f"{name}: wait status {status}")
            # CPU seconds (user + system) too: on a shared machine the wall time includes waiting for a core.
            cpus[name].append(usage.ru_utime + usage.ru_stime)
    print(f"\n| job (whole process, {args.repeats} interleaved runs) | median s | best s | CPU s, median / best |")
    print("|---|---|---|---|")
    for name, values in walls.items():
        print(f"| {name} | {statistics.median(values):.3f} | {min(values):.3f} | "
              f"{statistics.median(cpus[name]):.3f} / {min(cpus[name]):.3f} |")
    print(f"\nload average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
