"""Issue 15 item 12, the long version: run early-error commands many times while the CPUs are busy
and count the exit statuses. Before the fix, 2–3 runs in 50 ended with "terminate called without an
active exception" (status 134) after the right error line; every run must exit with 3.

    python bench/hostile_exit_loop.py --runs 200 --burners 2
"""

from __future__ import annotations

import argparse
import collections
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ARM7 = ROOT / "sample_data" / "arm7.urdf"
JOINTS = [f"arm7_joint{i}" for i in range(1, 8)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--burners", type=int, default=2, help="busy-looping processes for CPU load")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        no_joint = folder / "nojoint.csv"
        no_joint.write_text("time,position/nothing\n0,0\n0.1,0\n0.2,0\n")
        inf = folder / "inf.csv"
        inf.write_text("time," + ",".join(f"position/{j}" for j in JOINTS) + "\n0," + ",".join(["0"] * 7)
                       + "\n0.1,inf," + ",".join(["0"] * 6) + "\n")
        missing = folder / "missing_joint.csv"
        missing.write_text("time," + ",".join(f"position/{j}" for j in JOINTS[:-1]) + "\n0," + ",".join(["0"] * 6)
                           + "\n0.1," + ",".join(["0"] * 6) + "\n")
        cases = [(no_joint, []), (inf, []), (missing, []), (inf, ["--threads", "2"])]
        burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.burners)]
        statuses: collections.Counter = collections.Counter()
        aborts = 0
        started = time.perf_counter()
        try:
            for k in range(args.runs):
                trajectory, extra = cases[k % len(cases)]
                result = subprocess.run([sys.executable, "-m", "rnecli.cli", "torques", str(ARM7), str(trajectory),
                                         "-o", str(folder / "o.csv"), *extra], capture_output=True)
                statuses[result.returncode] += 1
                aborts += b"terminate called" in result.stderr
                if (k + 1) % 25 == 0:  # so that a run cut short still tells what it saw
                    print(f"  {k + 1} runs: statuses {dict(statuses)}, 'terminate called' {aborts} times", flush=True)
        finally:
            for burner in burners:
                burner.kill()
                burner.wait()
        elapsed = time.perf_counter() - started
    print(f"{args.runs} runs under {args.burners} busy loops in {elapsed:.1f} s: statuses {dict(statuses)}, "
          f"'terminate called' {aborts} times")
    return 0 if set(statuses) == {3} and aborts == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
