#!/usr/bin/env python3
"""Reading bags: messages/s of rnecli's trajectory reader on the same JointState log stored as a
plain .mcap, a rosbag2 folder split into 3 .mcap files, a rosbag2 sqlite3 bag and a ROS 1 bag
(each written by rosbags, 7 joints, positions and velocities), and the cost of ``rnecli info`` on
each (summaries and indexes; it should not grow with the log's length).

    python bench/bench_bags.py              # 200 000 messages
    python bench/bench_bags.py --messages 50000

Best of ``--repeat`` wall-clock runs, formats interleaved (the machine is shared); peak memory is
not measured here (the readers hold one batch of 16 384 messages at a time).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=200_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    from test_rosbag import JOINTS, StoragePlugin, write_ros1_bag, write_rosbag2, write_split_mcap_bag

    from rnecli.io import read_trajectory_chunks
    from rnecli.io.log_info import describe_trajectory

    n = args.messages
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000
    rng = np.random.default_rng(0)
    position, velocity = rng.standard_normal((n, 7)), rng.standard_normal((n, 7))
    folder = Path(tempfile.mkdtemp(prefix="rnecli-bench-bags-"))
    try:
        written = {}
        started = time.perf_counter()
        write_rosbag2(folder / "single", stamps, position, velocity, storage=StoragePlugin.MCAP)
        written["mcap (one file)"] = next((folder / "single").glob("*.mcap"))
        written["rosbag2, 3 split .mcap"] = write_split_mcap_bag(folder / "split", stamps, position, velocity)
        written["rosbag2 sqlite3 (.db3)"] = write_rosbag2(folder / "sqlite", stamps, position, velocity,
                                                          storage=StoragePlugin.SQLITE3)
        written["ROS 1 .bag"] = write_ros1_bag(folder / "log.bag", stamps, position, velocity)
        print(f"wrote {n} messages in 4 forms with rosbags in {time.perf_counter() - started:.1f} s")
        best = {name: float("inf") for name in written}
        info_best = dict(best)
        for _ in range(args.repeat):
            for name, path in written.items():
                t = time.perf_counter()
                samples = sum(c.n_samples for c in read_trajectory_chunks(path, joint_names=JOINTS))
                best[name] = min(best[name], time.perf_counter() - t)
                assert samples == n, (name, samples)
                t = time.perf_counter()
                describe_trajectory(path, model_joints=JOINTS)
                info_best[name] = min(info_best[name], time.perf_counter() - t)
        print(f"\n| input ({n} JointState messages) | read s | messages/s | vs one .mcap | info s |")
        print("|---|---|---|---|---|")
        base = best["mcap (one file)"]
        for name in written:
            print(f"| {name} | {best[name]:.3f} | {n / best[name]:,.0f} | {best[name] / base:.2f}× | "
                  f"{info_best[name]:.3f} |")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
