"""SHA-256 of the outputs of a fixed set of rnecli runs: the proof that a refactoring changed no result.

    python scripts/output_hashes.py                      # print the hashes
    python scripts/output_hashes.py --record FILE.json   # keep them
    python scripts/output_hashes.py --check FILE.json    # compare, exit 1 on any difference

The runs: every README command on the bundled sample data; every sample robot through ``torques``
CSV → CSV and CSV → MCAP → CSV with ``--wrenches --components``; ``retime``; ``batch``; ``--report``;
``--fit-friction``; ``--rerun`` (its content as ``rerun rrd print`` shows it). Each output file, and each
run's standard output and standard error, is hashed after removing what legitimately differs between
two runs of the same code (elapsed times, recording ids, creation times, absolute temporary paths).
The ``rnecli`` used is the console script beside this Python interpreter, running the installed package or,
with ``--code DIR``, the package of another checkout (``git worktree add ../before HEAD~3``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_data"
BIN = Path(sys.executable).parent

# (name, arguments); "{out}" is the run's output folder, "{s}" the sample_data folder.
README_RUNS = [
    ("readme-main", "torques {s}/arm7.urdf {s}/arm7_trajectory.csv -o {out}/arm7_torques.csv"),
    ("readme-info", "info {s}/torso_two_arms.urdf"),
    ("readme-wrench", "torques {s}/arm7.urdf {s}/arm7_trajectory.csv -o {out}/out.csv "
                      "--wrench arm7_tcp 0 0 20 0 0 0 --wrenches --derive savgol --window 15"),
    ("readme-puma-stdout", "torques {s}/puma560.toml {s}/puma560_trajectory.csv -o - --no-friction"),
    ("readme-retime", "retime {s}/arm7.urdf {s}/arm7_path.csv -o {out}/arm7_retimed.csv --acceleration-limit 10"),
    ("readme-torques-retime", "torques {s}/arm7.urdf {s}/arm7_path.csv --retime --acceleration-limit 10 "
                              "-o {out}/arm7_path_torques.csv"),
    ("readme-rerun", "torques {s}/arm7.urdf {s}/arm7_trajectory_full.csv -o {out}/arm7.csv --rerun {out}/arm7.rrd"),
    ("readme-report", "torques {s}/arm7.urdf {s}/arm7_trajectory_full.csv -o {out}/out.csv --fail-on-limit "
                      "--effort-margin 0.9 --report {out}/report.json"),
    ("readme-components-friction", "torques {s}/arm7.urdf {s}/arm7_trajectory_full.csv -o {out}/out.csv "
                                   "--components --fit-friction {out}/friction.toml"),
]

ROBOTS = [
    ("arm7", "arm7.urdf", "arm7_trajectory_full.csv"),
    ("gantry", "gantry_prismatic.urdf", "gantry_trajectory.csv"),
    ("planar", "planar_2link.urdf", "planar_2link_trajectory.csv"),
    ("puma-dh", "puma560.toml", "puma560_trajectory.csv"),
    ("puma-urdf", "puma560.urdf", "puma560_trajectory.csv"),
    ("torso", "torso_two_arms.urdf", "torso_trajectory.csv"),
]


def runs() -> list[tuple[str, str]]:
    out = list(README_RUNS)
    for name, robot, trajectory in ROBOTS:
        out.append((f"{name}-info", f"info {{s}}/{robot}"))
        out.append((f"{name}-csv", f"torques {{s}}/{robot} {{s}}/{trajectory} -o {{out}}/{name}.csv "
                                   "--wrenches --components --report {out}/report.json --table-format markdown"))
        out.append((f"{name}-mcap", f"torques {{s}}/{robot} {{s}}/{trajectory} -o {{out}}/{name}.mcap "
                                    "--wrenches --components"))
        out.append((f"{name}-mcap-json", f"torques {{s}}/{robot} {{s}}/{trajectory} -o {{out}}/{name}.mcap "
                                         "--format json --no-friction"))
        out.append((f"{name}-mcap-in", f"torques {{s}}/{robot} {{prev}}/{name}.mcap -o {{out}}/{name}.csv "
                                       "--topic /rnecli/joint_states --wrenches --components "
                                       "--report {out}/report.json"))
    out.append(("arm7-mcap-copy", "torques {s}/arm7.urdf {s}/arm7_trajectory.csv -o {out}/arm7.mcap "
                                  "--wrenches --output-topic /torques"))
    out.append(("arm7-degrees", "torques {s}/arm7.urdf {s}/arm7_trajectory.csv -o {out}/deg.csv --degrees "
                                "--derive spline --gravity 0 0 -9.80665 --no-friction"))
    out.append(("arm7-retime-rerun", "retime {s}/arm7.urdf {s}/arm7_path.csv -o {out}/r.csv "
                                     "--acceleration-limit 50 --rerun {out}/r.rrd"))
    out.append(("puma-retime", "retime {s}/puma560.urdf {s}/puma560_trajectory.csv -o {out}/r.csv "
                               "--acceleration-limit 5 --velocity-scale 0.5"))
    out.append(("batch", "batch {s}/arm7.urdf {s}/arm7_trajectory.csv {s}/arm7_trajectory_full.csv "
                         "{prev}/arm7.mcap -d {out}/batch -j 2 --components"))
    out.append(("batch-mcap", "batch {s}/arm7.urdf {s}/arm7_trajectory.csv -d {out}/batch --output-format mcap"))
    out.append(("bad-input", "torques {s}/arm7.urdf {s}/gantry_trajectory.csv -o {out}/bad.csv"))
    out.append(("help-torques", "torques --help"))
    out.append(("help-batch", "batch --help"))
    out.append(("help-retime", "retime --help"))
    out.append(("help-main", "--help"))
    return out


_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}", re.I)
_ELAPSED = re.compile(r"(\d+(\.\d+)?) ?(s|ms)\b(?=[^\n]*(in|elapsed|took|files/s))|\b\d+(\.\d+)? files/s")


def _mask_text(text: str, tmp: str) -> str:
    text = text.replace(tmp, "<TMP>").replace(str(ROOT), "<ROOT>")  # the same in any checkout
    text = _UUID.sub("<UUID>", text)
    # "2501 samples in 0.41 s" and the like: the figure is a clock reading, not a result.
    text = re.sub(r"\bin \d+(\.\d+)? ?s\b", "in <T> s", text)
    text = re.sub(r"\d+(\.\d+)? files/s", "<R> files/s", text)
    text = re.sub(r"(elapsed|wall|took)[^\n]*", r"\1 <T>", text)
    return text


def _mask_json(value):
    if isinstance(value, dict):
        return {k: ("<T>" if k.startswith("elapsed") or k in ("wall_s", "created", "finished", "started", "worker",
                                                              "files_per_second") else _mask_json(v))
                for k, v in value.items()}
    if isinstance(value, list):
        return [_mask_json(v) for v in value]
    return value


def _rrd_text(path: Path, tmp: str) -> bytes:
    rerun = shutil.which("rerun", path=str(BIN)) or shutil.which("rerun")
    if rerun is None:
        raise SystemExit("output_hashes: the rerun command (rerun-sdk) is needed to read .rrd files")
    text = subprocess.run([rerun, "rrd", "print", "-vvv", str(path)], capture_output=True, text=True,
                          check=True).stdout
    text = _mask_text(text, tmp)
    # Recording, chunk and row ids and the log-time stamps of the wall clock are fresh in every run.
    text = re.sub(r"\b(chunk|row)_[0-9A-Za-z]+", r"\1_<ID>", text)
    text = re.sub(r"\b[0-9A-Fa-f]{32}\b", "<ID>", text)
    text = re.sub(r"\b1[78]\d{17}\b", "<NOW>", text)
    text = re.sub(r"\brec_[0-9a-f]+", "rec_<ID>", text)
    text = re.sub(r"\b(view|container)/[0-9a-f]+…", r"\1/<UUID>", text)  # ids cut short by the table
    text = re.sub(r"\[(\d+, ){15}\d+\]", "<UUID>", text)  # blueprint ids as 16 bytes
    text = re.sub(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?", "<NOW>", text)
    text = re.sub(r"[ ─╌═┆│┌┐└┘├┤╞╡┬┴╪]+", " ", text)  # table borders: their width follows the masked ids
    # rerun's batcher flushes chunks on a timer, so their order in the file is not a result: sort them.
    blocks = re.split(r"(?m)^(?=\S)", text)
    return "".join([blocks[0], *sorted(blocks[1:])]).encode()


def _file_digest(path: Path, tmp: str) -> str:
    data = path.read_bytes()
    if path.suffix == ".rrd":
        data = _rrd_text(path, tmp)
    elif path.name.endswith(".json"):
        data = _mask_text(json.dumps(_mask_json(json.loads(data)), sort_keys=True), tmp).encode()
    elif path.suffix in (".toml", ".txt", ".md"):
        data = _mask_text(data.decode(), tmp).encode()
    return hashlib.sha256(data).hexdigest()


def compute(code: Path | None = None) -> dict:
    """``code``: a checkout whose ``rnecli`` package is run instead of the installed one."""
    rnecli = BIN / "rnecli"
    hashes: dict = {}
    env = dict(os.environ, COLUMNS="100", NO_COLOR="1")
    if code is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(code.resolve()), env.get("PYTHONPATH", "")])
    with tempfile.TemporaryDirectory(prefix="rnecli-hashes-") as top:
        prev = Path(top) / "prev"
        prev.mkdir()
        for name, template in runs():
            out = Path(top) / name
            out.mkdir()
            argv = template.format(s=SAMPLE, out=out, prev=prev).split()
            done = subprocess.run([str(rnecli), *argv], capture_output=True, env=env, cwd=out)
            hashes[f"{name}:status"] = done.returncode
            hashes[f"{name}:stdout"] = hashlib.sha256(_mask_text(done.stdout.decode(), top).encode()).hexdigest()
            hashes[f"{name}:stderr"] = hashlib.sha256(_mask_text(done.stderr.decode(), top).encode()).hexdigest()
            for path in sorted(p for p in out.rglob("*") if p.is_file()):
                hashes[f"{name}:{path.relative_to(out)}"] = _file_digest(path, top)
                if path.suffix == ".mcap" and path.parent == out:
                    shutil.copy(path, prev / path.name)
    return hashes


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--record", metavar="FILE.json")
    group.add_argument("--check", metavar="FILE.json")
    parser.add_argument("--code", type=Path, metavar="DIR",
                        help="run the rnecli package of this checkout (e.g. a git worktree of the commit before a "
                             "change) instead of the installed one")
    args = parser.parse_args()
    hashes = compute(args.code)
    if args.record:
        Path(args.record).write_text(json.dumps(hashes, indent=1, sort_keys=True) + "\n")
        print(f"{len(hashes)} hashes recorded in {args.record}")
        return 0
    if args.check:
        expected = json.loads(Path(args.check).read_text())
        differ = sorted(k for k in set(expected) | set(hashes) if expected.get(k) != hashes.get(k))
        for key in differ:
            print(f"differs: {key}: {expected.get(key)} → {hashes.get(key)}")
        print(f"{len(hashes)} hashes, {len(differ)} differ")
        return 1 if differ else 0
    for key, value in sorted(hashes.items()):
        print(f"{value}  {key}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
