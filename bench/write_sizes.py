"""System time of writing a large new file in calls of different sizes (why ``io.atomic`` writes in
256 KiB pieces).

Each job deletes the previous file, then writes ``--mib`` MiB of random bytes into a new one with
``os.write`` calls of one size, in a fresh process (so no job inherits another's page-cache state
through Python's allocator), interleaved size by size, ``--repeats`` times. Prints each size's
median and worst wall and system time. On Linux 6.x (large page-cache folios) the calls of several
MiB were the slow and erratic ones on this project's VM: 0.4–8 s for 540 MiB, against 0.15–0.27 s
in calls of 64 KiB–1 MiB. Usage::

    python bench/write_sizes.py --mib 540 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

JOB = r"""
import json, os, sys, time
size, total, path = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
piece = os.urandom(size)
try:
    os.unlink(path)
except FileNotFoundError:
    pass
fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
started, before = time.perf_counter(), os.times()
written = 0
while written < total:
    written += os.write(fd, piece)
os.close(fd)
after = os.times()
print(json.dumps({"wall": time.perf_counter() - started, "sys": after.system - before.system}))
"""


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mib", type=int, default=540, help="the file's size")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", default="64,256,1024,4096,9216", help="call sizes in KiB, comma-separated")
    args = parser.parse_args(argv)
    sizes = [int(k) << 10 for k in args.sizes.split(",")]
    folder = Path(tempfile.mkdtemp(prefix="rnecli-write-sizes-"))
    target = folder / "file.bin"
    results: dict[int, list[dict]] = {size: [] for size in sizes}
    try:
        for _ in range(args.repeats):
            for size in sizes:
                done = subprocess.run([sys.executable, "-c", JOB, str(size), str(args.mib << 20), str(target)],
                                      check=True, capture_output=True, text=True)
                results[size].append(json.loads(done.stdout))
    finally:
        target.unlink(missing_ok=True)
        folder.rmdir()
    print(f"| call size | wall s, median (worst) | system s, median (worst) |  ({args.mib} MiB, "
          f"{args.repeats} interleaved repeats)\n|---|---|---|")
    for size, runs in results.items():
        wall, system = [r["wall"] for r in runs], [r["sys"] for r in runs]
        print(f"| {size >> 10} KiB | {statistics.median(wall):.2f} ({max(wall):.2f}) | "
              f"{statistics.median(system):.2f} ({max(system):.2f}) |")


if __name__ == "__main__":
    main()
