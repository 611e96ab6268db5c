"""What a result was computed from and how: the run's provenance, built in one place.

Every output that records its origin (a CSV's ``.meta.json`` sidecar, an MCAP's ``rnecli`` metadata
record, a Rerun recording's summary, batch's ``report.json``, ``retime``'s sidecar) takes it from here,
so they cannot disagree. Names of files are base names (a result moved with its inputs still reads
right); the robot file is identified by its SHA-256 as well.

A torque run's record also holds what reproduces it (issue 16): the full paths and SHA-256 of the
robot, trajectory and params files, ``--degrees``, ``--default-position``, the limit margins and the
command line (``argv``, when run from the command line). A trajectory read from standard input has
no path and no hash (``"-"``, null).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import __version__


def file_sha256(path) -> str:
    """SHA-256 (hex) of a file's bytes, read in 64 KiB blocks into one buffer (the same memory for a
    file of any size: it runs beside a streaming run, whose memory must not grow with the file)."""
    digest = hashlib.sha256()
    buffer = bytearray(1 << 16)
    view = memoryview(buffer)
    with open(path, "rb") as handle:
        while True:
            n = handle.readinto(buffer)
            if not n:
                break
            digest.update(view[:n])
    return digest.hexdigest()


def base_name(path) -> str | None:
    """The file name of ``path`` (None stays None)."""
    return None if path is None else Path(str(path)).name


def wrench_records(wrenches: Sequence) -> list[dict]:
    """Constant external loads (:class:`~rnecli.dynamics.ExternalWrench`) as JSON-ready dicts."""
    return [{"link": w.link, "force": [float(v) for v in np.ravel(w.force)],
             "moment": [float(v) for v in np.ravel(w.moment)]} for w in wrenches]


@dataclass
class RunInfo:
    """What a result file was computed from and how (written as the output's metadata)."""

    tool: str
    version: str
    robot: str
    robot_sha256: str
    trajectory: str
    gravity: list
    friction: bool
    derivatives: str
    params: str | None = None
    external_wrenches: list = field(default_factory=list)
    coulomb_velocity: float | None = None  # rad/s (m/s) of the smooth Coulomb model; None: sign(q̇)
    # What reproduces the run (the fields above name it): full paths and hashes of every input,
    # the options that change a result but are not above, and the command line.
    robot_path: str | None = None
    trajectory_path: str | None = None
    trajectory_sha256: str | None = None
    params_path: str | None = None
    params_sha256: str | None = None
    degrees: bool = False
    default_position: dict = field(default_factory=dict)
    margins: dict | None = None
    argv: list | None = None
    window: dict | None = None  # --start/--end/--every, when they left samples out

    def as_dict(self) -> dict:
        record = asdict(self)
        if record["coulomb_velocity"] is None:
            del record["coulomb_velocity"]
        return record


def full_path(path) -> str | None:
    """The absolute path of an input file (None stays None; ``-``, standard input, stays ``-``)."""
    if path is None or str(path) == "-":
        return None if path is None else "-"
    return str(Path(str(path)).absolute())


def input_sha256(path) -> str | None:
    """SHA-256 of an input file, or None when it is no regular file (standard input, a FIFO)."""
    if path is None or str(path) == "-" or not Path(str(path)).is_file():
        return None
    return file_sha256(path)


class BackgroundSha256:
    """SHA-256 of an input file computed on a thread while the run reads the same file (hashlib
    releases the GIL on large blocks): a 1 GiB trajectory's hash then costs the run next to
    nothing. :meth:`result` waits for it (None for standard input or a FIFO, as :func:`input_sha256`)."""

    def __init__(self, path):
        import threading

        self._value: str | None = None
        self._error: BaseException | None = None
        self._thread = None
        if path is not None and str(path) != "-" and Path(str(path)).is_file():
            self._thread = threading.Thread(target=self._run, args=(path,), daemon=True)
            self._thread.start()

    def _run(self, path) -> None:
        try:
            self._value = file_sha256(path)
        except OSError as error:  # unreadable: the reader reports it (with its own message)
            self._error = error

    def result(self) -> str | None:
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        return self._value


def command_line(args: Sequence[str] | None = None) -> list[str]:
    """The command line as run: ``rnecli`` and ``args`` (what followed the program name), or
    ``sys.argv[1:]`` when ``args`` is None."""
    import sys

    return ["rnecli", *(list(sys.argv[1:]) if args is None else [str(a) for a in args])]


def run_info(robot_path, trajectory_name: str, options, derivatives: str, *, params=None,
             trajectory_path=None, trajectory_sha256: BackgroundSha256 | None = None) -> RunInfo:
    """The provenance of one torque run; ``options`` is the run's :class:`~rnecli.pipeline.TorqueOptions`.
    ``trajectory_path``: the file read (its full path and hash are recorded; None: not a file);
    ``trajectory_sha256``: its hash being computed already (waited for here)."""
    info = RunInfo(tool="rnecli", version=__version__, robot=Path(str(robot_path)).name,
                   robot_sha256=file_sha256(robot_path), trajectory=str(trajectory_name),
                   gravity=[float(g) for g in options.gravity], friction=options.friction,
                   derivatives=derivatives, params=base_name(params),
                   external_wrenches=wrench_records(options.external_wrenches),
                   robot_path=full_path(robot_path), trajectory_path=full_path(trajectory_path),
                   trajectory_sha256=(trajectory_sha256.result() if trajectory_sha256 is not None
                                      else input_sha256(trajectory_path)), params_path=full_path(params),
                   params_sha256=input_sha256(params), degrees=bool(options.degrees),
                   default_position={k: float(v) for k, v in dict(options.default_position).items()})
    if options.coulomb_velocity > 0:  # recorded only when used: older records stay as they were
        info.coulomb_velocity = float(options.coulomb_velocity)
    return info


def retime_record(robot_path, path_name: str, options, settings, *, duration: float, grid_size: int,
                  return_code: str, params=None, path_file=None, record: dict | None = None) -> dict:
    """The provenance of a retimed trajectory (``rnecli retime``'s metadata): the robot, the path,
    the torque model (``options``, a :class:`~rnecli.pipeline.TorqueOptions`), toppra's outcome and
    the retiming ``settings`` (a :class:`~rnecli.retime.RetimeOptions`), in this order; then what
    reproduces it (full paths and hashes, ``path_file`` being the path file read) and ``record``
    (e.g. ``argv``)."""
    return {"tool": "rnecli", "version": __version__, "command": "retime", "robot": base_name(robot_path),
            "robot_sha256": file_sha256(robot_path), "path": str(path_name), "params": base_name(params),
            "gravity": [float(g) for g in options.gravity], "friction": options.friction,
            "duration": duration, "grid_size": grid_size, "toppra_return_code": return_code, **settings.record(),
            "robot_path": full_path(robot_path), "params_path": full_path(params),
            "params_sha256": input_sha256(params), "degrees": bool(options.degrees),
            "default_position": {k: float(v) for k, v in dict(options.default_position).items()},
            "external_wrenches": wrench_records(options.external_wrenches),
            "path_path": full_path(path_file), "path_sha256": input_sha256(path_file), **(record or {})}


def batch_record(robot, params, output_dir, extension: str, options) -> dict:
    """The head of a batch's ``report.json``: what every file of it was computed with. ``robot``,
    ``params`` and ``output_dir`` as given (paths or URLs); ``options``: the batch's
    :class:`~rnecli.pipeline.TorqueOptions`."""
    return {"tool": "rnecli batch", "version": __version__, "robot": robot, "params": params,
            "output_dir": output_dir, "extension": extension, "options": options_record(options)}


def options_record(options) -> dict:
    """Every field of a :class:`~rnecli.pipeline.TorqueOptions` that changes a result, JSON-ready."""
    return {"gravity": [float(g) for g in options.gravity], "friction": options.friction,
            "wrenches": options.wrenches, "derive": options.derive, "window": options.window,
            "order": options.order, "degrees": options.degrees,
            "default_position": dict(options.default_position),
            "external_wrenches": wrench_records(options.external_wrenches),
            **({"coulomb_velocity": float(options.coulomb_velocity)}
               if options.coulomb_velocity > 0 else {})}


def metadata_sidecar_path(output_path) -> Path:
    """A CSV result's metadata goes beside it: ``out.csv`` → ``out.csv.meta.json``."""
    return Path(str(output_path) + ".meta.json")


def has_sidecar(output_path) -> bool:
    """Whether ``output_path`` gets a metadata sidecar: CSV files do (MCAP keeps its metadata inside;
    standard output has nowhere beside it)."""
    return str(output_path) != "-" and Path(str(output_path)).suffix.lower() == ".csv"


def write_metadata_sidecar(output_path, record: dict[str, Any]) -> None:
    """Write ``record`` as ``OUTPUT.meta.json`` (atomically) when the output is a CSV file."""
    from .io.atomic import AtomicOutput

    if not has_sidecar(output_path):
        return
    with AtomicOutput(metadata_sidecar_path(output_path)) as handle:
        handle.write((json.dumps(record, indent=2) + "\n").encode())
