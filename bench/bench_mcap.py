"""MCAP → MCAP end to end: `rnecli torques` against the per-message mcap-ros2-support baseline.

Builds a ROS 2 JointState MCAP for sample_data/arm7.urdf (1 kHz, position + velocity + measured
effort, the shape joint_state_broadcaster records), then times

* ours: ``rnecli torques arm7.urdf in.mcap -o out.mcap -q`` in a fresh process (imports included),
  and its peak RSS;
* the baseline: decode every message with mcap-ros2-support's DecoderFactory into Python objects,
  match names, stack arrays, run our ``inverse_dynamics`` once on the whole arrays, and write every
  result message (effort = τ, and the measured effort) with mcap-ros2-support's Writer.

Prints medians and the ratio. Usage::

    python bench/bench_mcap.py                 # 100,000 messages, 3 repeats
    python bench/bench_mcap.py --messages 1000000 --repeats 1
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

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
ROBOT = ROOT / "sample_data" / "arm7.urdf"
JOINTS = [f"arm7_joint{i}" for i in range(1, 8)]
BASE_NS = 1_700_000_000_000_000_000


def build_input(path: Path, messages: int, rate: float = 1000.0) -> None:
    """A JointState MCAP written with the mcap library (payloads byte-identical to mcap-ros2-support's)."""
    from mcap.writer import Writer

    from rnecli.io.jointstate import JOINT_STATE, JOINT_STATE_MSGDEF, encode_joint_states

    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="ros2", library="bench")
        schema = writer.register_schema(JOINT_STATE, "ros2msg", JOINT_STATE_MSGDEF.encode())
        channel = writer.register_channel("/joint_states", "cdr", schema)
        block = 100_000
        for start in range(0, messages, block):
            n = min(block, messages - start)
            t = (start + np.arange(n)) / rate
            phase = np.arange(7)[None, :]
            q = 0.8 * np.sin(0.5 * t[:, None] + phase)
            qd = 0.4 * np.cos(0.5 * t[:, None] + phase)
            tau = np.sin(t[:, None] + phase)
            stamps = BASE_NS + np.round(t * 1e9).astype(np.int64)
            payloads = encode_joint_states(stamps, JOINTS, q, qd, tau)
            for i in range(n):
                writer.add_message(channel, int(stamps[i]), payloads[i].tobytes(), int(stamps[i]), start + i)
        writer.finish()


def child_env() -> dict:
    """The environment of rnecli's processes: this checkout first on the path, and bytecode kept.
    Why the latter: an installed rnecli has its bytecode (pip compiles it; an editable install
    writes it on first import); with PYTHONDONTWRITEBYTECODE set, every run would compile rnecli's
    sources again, which no user's run does."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def run_ours(source: Path, output: Path) -> tuple[float, float, float]:
    """(seconds, CPU seconds, peak RSS MiB) of one `rnecli torques` process, started as the console script runs
    (``python -m rnecli.cli``: its environment set-up and its orderly exit included); the RSS is the
    child's own, from ``wait4``."""
    env = child_env()
    command = [sys.executable, "-m", "rnecli.cli", "torques", str(ROBOT), str(source), "-o", str(output), "-q"]
    with tempfile.TemporaryFile() as errors:  # a file, not a pipe: wait4 cannot block on a full pipe
        started = time.perf_counter()
        process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=errors)
        _, status, usage = os.wait4(process.pid, 0)
        elapsed = time.perf_counter() - started
        process.returncode = status  # reaped here, not by Popen
        if status != 0:
            errors.seek(0)
            raise SystemExit(errors.read().decode() or f"rnecli exited with wait status {status}")
    return elapsed, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def run_baseline(source: Path, output: Path) -> tuple[float, float]:
    """(seconds, CPU seconds) of the per-message mcap-ros2-support way (see module doc), in this process."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2.writer import Writer

    from rnecli.dynamics import inverse_dynamics
    from rnecli.io.jointstate import JOINT_STATE, JOINT_STATE_MSGDEF
    from rnecli.loaders import load_robot
    from rnecli.trajectory import second_derivative_from_velocity

    started, cpu = time.perf_counter(), time.process_time()
    model = load_robot(ROBOT)
    stamps, q, qd, effort = [], [], [], []
    with open(source, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, _, _message, value in reader.iter_decoded_messages(topics=["/joint_states"]):
            index = [value.name.index(j) for j in JOINTS]  # match by name in every message
            stamps.append(value.header.stamp.sec * 10**9 + value.header.stamp.nanosec)
            q.append([value.position[k] for k in index])
            qd.append([value.velocity[k] for k in index])
            effort.append([value.effort[k] for k in index])
    stamps = np.array(stamps)
    q, qd, effort = np.array(q), np.array(qd), np.array(effort)
    time_s = (stamps - stamps[0]) / 1e9
    qdd = second_derivative_from_velocity(time_s, qd)
    tau = inverse_dynamics(model, q, qd, qdd).tau
    with open(output, "wb") as handle:
        writer = Writer(handle)
        schema = writer.register_msgdef(JOINT_STATE, JOINT_STATE_MSGDEF)
        for i in range(len(stamps)):
            header = {"stamp": {"sec": int(stamps[i]) // 10**9, "nanosec": int(stamps[i]) % 10**9}, "frame_id": ""}
            for topic, values in (("/rnecli/joint_states", tau[i]), ("/rnecli/measured_effort", effort[i])):
                writer.write_message(topic, schema, {"header": header, "name": JOINTS, "position": q[i].tolist(),
                                                     "velocity": qd[i].tolist(), "effort": values.tolist()},
                                     log_time=int(stamps[i]), publish_time=int(stamps[i]))
        writer.finish()
    return time.perf_counter() - started, time.process_time() - cpu


def check_same(ours: Path, baseline: Path, limit: int = 50_000) -> float:
    """Largest |τ_ours − τ_baseline| (N·m) over the first ``limit`` messages (both read with
    mcap-ros2-support; decoding them all would take as long as the baseline itself)."""
    from itertools import islice

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    def efforts(path):
        with open(path, "rb") as handle:
            reader = make_reader(handle, decoder_factories=[DecoderFactory()])
            messages = reader.iter_decoded_messages(topics=["/rnecli/joint_states"])
            return np.array([v.effort for *_, v in islice(messages, limit)])
    a, b = efforts(ours), efforts(baseline)
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.max(np.abs(a - b)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--messages", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-baseline", action="store_true", help="time only rnecli")
    parser.add_argument("--folder", type=Path, default=None,
                        help="where to put the files (default: a temporary folder)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as temporary:
        folder = args.folder or Path(temporary)
        folder.mkdir(parents=True, exist_ok=True)
        source = folder / f"joint_states_{args.messages}.mcap"
        started = time.perf_counter()
        build_input(source, args.messages)
        print(f"input: {args.messages} JointState messages, {source.stat().st_size / 2**20:.1f} MiB "
              f"(built in {time.perf_counter() - started:.1f} s)")
        # A second run, as a user's is: the robot model comes from rnecli's model cache (one `info` fills it).
        subprocess.run([sys.executable, "-m", "rnecli.cli", "info", str(ROBOT)], check=True, capture_output=True,
                       env=child_env())
        # Interleaved with the baseline's runs (below), so that both see the same machine load.
        ours, base = [], []
        for _ in range(args.repeats):
            ours.append(run_ours(source, folder / "ours.mcap"))
            if not args.no_baseline:
                base.append(run_baseline(source, folder / "baseline.mcap"))
        ours_time = statistics.median(t for t, _, _ in ours)
        ours_cpu = statistics.median(c for _, c, _ in ours)
        peak = max(m for _, _, m in ours)
        print(f"rnecli torques MCAP→MCAP: median {ours_time:.3f} s over {args.repeats} "
              f"({1e6 * ours_time / args.messages:.2f} µs/message), CPU {ours_cpu:.3f} s, peak RSS {peak:.0f} MiB")
        from rnecli.loaders import load_robot
        from rnecli.run import run_torques
        model = load_robot(ROBOT)
        inside = []
        for _ in range(args.repeats):
            started = time.perf_counter()
            run_torques(ROBOT, source, folder / "ours_inprocess.mcap", model=model)
            inside.append(time.perf_counter() - started)
        print("  of which run_torques in process (no start-up, robot loaded): "
              f"median {statistics.median(inside):.3f} s "
              f"({1e6 * statistics.median(inside) / args.messages:.2f} µs/message)")
        if args.no_baseline:
            return
        base_time = statistics.median(t for t, _ in base)
        base_cpu = statistics.median(c for _, c in base)
        print(f"baseline (mcap-ros2-support per message): median {base_time:.3f} s "
              f"({1e6 * base_time / args.messages:.2f} µs/message), CPU {base_cpu:.3f} s")
        difference = check_same(folder / "ours.mcap", folder / "baseline.mcap")
        # The CPU ratio too: on a busy machine the wall times include waiting for a core.
        print(f"speed-up: {base_time / ours_time:.1f}× (CPU time: {base_cpu / ours_cpu:.1f}×); "
              f"max |τ difference| {difference:.3g} N·m; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
