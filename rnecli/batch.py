"""Many trajectory files at once: the ``torques`` pipeline over each, on local worker processes or
on an existing Dask distributed cluster.

The unit of work is :func:`run_one` ``(job, input_path) -> FileResult``: a top-level function of
picklable arguments, so the same call runs in-process, in a
:class:`concurrent.futures.ProcessPoolExecutor` and as a Dask task. It calls
:func:`rnecli.run.run_torques` and turns bad input (:class:`~rnecli.errors.InputError`) into an
error in its result, so one broken file never stops the others.

Inputs and outputs are local paths or fsspec URLs (``s3://bucket/logs/a.csv``...). A URL input is
copied to a local temporary file on the worker, computed, and the output is uploaded whole
(``put`` of a finished file: object stores make it appear at once). fsspec comes with the
``dask`` extra; plain paths need nothing beyond rnecli.

Output naming: ``<output dir>/<input base name><extension>``; two inputs that would write the
same output (``a/run.csv`` and ``b/run.csv``, or ``run.csv`` and ``run.mcap``) are refused up
front rather than silently overwriting each other.
"""

from __future__ import annotations

import glob as _glob
import json
import math
import os
import re
import sys
import threading
import time as _time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path, PurePosixPath
from typing import Callable, Iterable, Iterator, Sequence

from . import defaults
from .errors import ClusterError, InputError, OutputError, output_error
from .pipeline import TorqueOptions
from .processes import die_with_parent, start_method
from .provenance import batch_record, has_sidecar
from .session import AnalysisOptions, analysis_hooks

#: Trajectory files a folder input contributes (matched case-insensitively).
BATCH_SUFFIXES = (".csv", ".mcap", ".parquet", ".feather", ".arrow", ".db3", ".bag")  # columnar: rnecli.io.parquet
REPORT_NAME = "report.json"
CONNECT_TIMEOUT_S = defaults.SCHEDULER_TIMEOUT  # s, to reach a Dask scheduler

OK, FAILED, SKIPPED = "ok", "failed", "skipped"

_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*://")


def is_url(path) -> bool:
    """An fsspec URL (``s3://...``, ``gs://...``, ``file://...``), as opposed to a local path."""
    return bool(_URL.match(str(path)))


def _fsspec():
    try:
        import fsspec
    except ImportError:  # pragma: no cover - fsspec is installed with the dask extra
        raise InputError(None, None, "URL inputs/outputs need fsspec: pip install 'rnecli[dask]'") from None
    return fsspec


def _url_fs(url):
    """(filesystem, path without protocol) for an fsspec URL."""
    return _fsspec().core.url_to_fs(str(url))


# ---------------------------------------------------------------------------------------------
# Inputs and outputs
# ---------------------------------------------------------------------------------------------

def _has_magic(pattern: str) -> bool:
    return any(c in pattern for c in "*?[")


def _suffix_list() -> str:
    """'.csv, .mcap, … or .arrow', for messages."""
    return f"{', '.join(BATCH_SUFFIXES[:-1])} or {BATCH_SUFFIXES[-1]}"


def _is_batch_file(name: str) -> bool:
    return not name.startswith(".") and name.lower().endswith(BATCH_SUFFIXES)


def _is_rosbag2(path: str) -> bool:
    """A local rosbag2 folder (it holds metadata.yaml): one input, however many files it is split into."""
    return os.path.isdir(path) and os.path.isfile(os.path.join(path, "metadata.yaml"))


def expand_inputs(inputs: Iterable[str]) -> list[str]:
    """Files, folders (their ``*.csv`` / ``*.mcap`` / ``*.db3`` / ``*.bag`` and rosbag2 folders, not
    recursive, hidden files left out) and glob patterns (``**`` recurses; the files they match, and
    the folders they match as folders) to a list of files: a rosbag2 folder (it holds
    ``metadata.yaml``) is one input, not a folder of files; in argument order, each folder or pattern's matches
    sorted by name, each file once (the first time it is named). A file named explicitly is
    taken whatever its extension (its reader then says what it expected).

    An argument that names nothing (no such file or folder, a pattern that matches no file) is an
    :class:`InputError`: a typo must not turn into a silently smaller batch.
    """
    found: list[str] = []
    seen: set[str] = set()

    def add(path: str, key: str):
        if key not in seen:
            seen.add(key)
            found.append(path)

    for item in inputs:
        item = str(item)
        matched_any = False
        if is_url(item):
            fs, path = _url_fs(item)
            if _has_magic(path):
                candidates = sorted(fs.glob(path))
            else:
                candidates = [path] if fs.exists(path) else []
            pattern = _has_magic(path)
            for candidate in candidates:
                if fs.isdir(candidate):
                    for child in sorted(fs.ls(candidate, detail=False)):
                        if _is_batch_file(PurePosixPath(child).name) and fs.isfile(child):
                            url = fs.unstrip_protocol(child)
                            add(url, url)
                    matched_any = True
                elif fs.isfile(candidate) and (not pattern or _is_batch_file(PurePosixPath(candidate).name)):
                    url = fs.unstrip_protocol(candidate)
                    add(url, url)
                    matched_any = True
        else:
            pattern = not os.path.exists(item) and _has_magic(item)
            if pattern:
                candidates = sorted(_glob.glob(item, recursive=True))
            else:
                candidates = [item] if os.path.exists(item) else []
            for candidate in candidates:
                if _is_rosbag2(candidate):
                    add(candidate, os.path.realpath(candidate))
                    matched_any = True
                elif os.path.isdir(candidate):
                    for child in sorted(os.listdir(candidate)):
                        full = os.path.join(candidate, child)
                        if (_is_batch_file(child) and os.path.isfile(full)) or (not child.startswith(".")
                                                                                and _is_rosbag2(full)):
                            add(full, os.path.realpath(full))
                    matched_any = True
                elif os.path.isfile(candidate) and (not pattern or _is_batch_file(os.path.basename(candidate))):
                    add(candidate, os.path.realpath(candidate))
                    matched_any = True
        if not matched_any:
            what = (f"pattern matches no {_suffix_list()} file or rosbag2 folder" if _has_magic(item)
                    else "no such file or folder")
            raise InputError(item, None, what)
    if not found:
        raise InputError(None, "INPUTS", f"no {_suffix_list()} files or rosbag2 folders found")
    return found


def _base_name(path: str) -> str:
    if is_url(path):
        return PurePosixPath(str(path)).name
    path = os.path.normpath(path)  # a rosbag2 folder given as 'run1/'
    name = os.path.basename(path)
    return os.path.basename(os.path.dirname(os.path.abspath(path))) if name == "metadata.yaml" else name


def output_path_for(input_path: str, output_dir: str, extension: str) -> str:
    """``<output_dir>/<input base name without suffix><extension>`` (a URL if ``output_dir`` is one)."""
    stem = _base_name(input_path)
    stem = stem[: -len(Path(stem).suffix)] if Path(stem).suffix else stem
    name = stem + extension
    if is_url(output_dir):
        return str(output_dir).rstrip("/") + "/" + name
    return os.path.join(str(output_dir), name)


def _same_file_key(path: str) -> str:
    return str(path) if is_url(path) else os.path.realpath(path)


def plan_outputs(inputs: Sequence[str], output_dir: str, extension: str) -> list[str]:
    """The output path of each input; refuses two inputs sharing an output, or an output that
    would overwrite an input."""
    outputs = [output_path_for(p, output_dir, extension) for p in inputs]
    by_output: dict[str, str] = {}
    input_keys = {_same_file_key(p): p for p in inputs}
    for source, target in zip(inputs, outputs):
        key = _same_file_key(target)
        if key in by_output:
            raise InputError(source, None, f"would write the same output '{target}' as '{by_output[key]}' "
                             "(inputs in a batch need distinct base names)")
        if key in input_keys:
            raise InputError(input_keys[key], None, f"is also the output of '{source}' "
                             "(choose an --output-dir that holds no inputs)")
        by_output[key] = source
    return outputs


def sidecar_path(output_path: str) -> str | None:
    """The metadata file a result carries beside it (CSV results only; see :mod:`rnecli.provenance`),
    as a string: an fsspec URL stays one (a :class:`~pathlib.Path` would fold its ``//``)."""
    return str(output_path) + ".meta.json" if has_sidecar(output_path) else None


def _mtime(path: str) -> float | None:
    """Modification time (s since the epoch), or None if there is no such file."""
    if is_url(path):
        fs, p = _url_fs(path)
        try:
            info = fs.info(p)
        except FileNotFoundError:
            return None
        try:
            return fs.modified(p).timestamp()
        except (NotImplementedError, AttributeError):
            value = info.get("mtime") or info.get("LastModified") or info.get("created")
            return None if value is None else (value.timestamp() if hasattr(value, "timestamp") else float(value))
    try:
        return os.stat(path).st_mtime
    except FileNotFoundError:
        return None


def is_up_to_date(job: "BatchJob", input_path: str, output_path: str) -> bool:
    """``--skip-existing``: the output (and its metadata sidecar, written last) exists and is newer
    than the input, the robot file and the params file."""
    out_time = _mtime(output_path)
    if out_time is None:
        return False
    sidecar = sidecar_path(output_path)
    if sidecar is not None:
        side_time = _mtime(sidecar)
        if side_time is None:
            return False
        out_time = min(out_time, side_time)
    sources = [input_path, job.robot] + ([job.params] if job.params else [])
    for source in sources:
        t = _mtime(source)
        if t is None or t >= out_time:
            return False
    return True


# ---------------------------------------------------------------------------------------------
# The unit of work
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BatchJob:
    """Everything a worker needs besides the input path; picklable (plain data only).

    ``read_options``: reader options per input format, keyed by suffix (``{".mcap": {"topics":
    ("/joint_states",)}}``): a batch may mix formats, and each file's reader gets its own
    format's options. ``writer_options``: the output format's writer options. Both go to
    :func:`rnecli.run.run_torques` unchanged: that is where other features' format options
    (MCAP topics, time source...) flow in. ``analysis``: what each file's report computes
    (:class:`rnecli.session.AnalysisOptions`: the torque components, the limit margins).
    ``record``: more provenance for every result's metadata (the margins, the batch's command line).
    """

    robot: str
    output_dir: str
    extension: str = ".csv"
    options: TorqueOptions = TorqueOptions()
    params: str | None = None
    read_options: dict = field(default_factory=dict)
    writer_options: dict = field(default_factory=dict)
    analysis: AnalysisOptions = AnalysisOptions()
    record: dict = field(default_factory=dict)
    floating_base: bool = False  # --floating-base: the robot's root link is free
    centroidal: bool = False  # --centroidal: CoM and centroidal momentum columns (floating base)

    def output_for(self, input_path: str) -> str:
        return output_path_for(input_path, self.output_dir, self.extension)


@dataclass
class FileResult:
    """How one input went. ``status``: ``ok`` | ``failed`` | ``skipped``; ``error`` is the
    one-line message of a failure (``internal`` tells a bug from bad input). Peaks are per joint
    (N·m or N), at ``peak_time`` (s). ``violations``: limits exceeded, each ``{joint, quantity
    (effort | velocity | position), value (the worst), limit, threshold (margin × limit),
    first_time_s}``; ``analysis``: the file's whole run report
    (:meth:`rnecli.analysis.Report.to_dict`, schema ``rnecli.report/1``). ``warnings``: what the
    reader noticed or dropped, one line each. ``worker``: ``host:pid`` that ran it."""

    input: str
    output: str | None
    status: str
    error: str | None = None
    internal: bool = False
    samples: int = 0
    duration: float = 0.0
    elapsed: float = 0.0
    joint_names: list = field(default_factory=list)
    peak_abs_effort: list = field(default_factory=list)
    peak_time: list = field(default_factory=list)
    effort_limit: list = field(default_factory=list)
    violations: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    worker: str = ""
    analysis: dict | None = None

    def to_dict(self) -> dict:
        out = asdict(self)
        # JSON has no infinity: an unlimited joint's limit is null.
        out["effort_limit"] = [None if not math.isfinite(v) else v for v in self.effort_limit]
        return out


_MODEL_CACHE: dict = {}


def _model_for(robot: str, params: str | None, floating: bool = False):
    """The robot model, loaded once per worker process (keyed by path and modification time);
    ``floating``: with its root link free (--floating-base), made once too (its kernel compiles once)."""
    from .loaders import load_robot

    key = (robot, params, _mtime(robot), None if params is None else _mtime(params), floating)
    model = _MODEL_CACHE.get(key)
    if model is None:
        _MODEL_CACHE.clear()
        model = load_robot(robot, params)
        if floating:
            from .floating import floating_model

            model = floating_model(model, robot)
        _MODEL_CACHE[key] = model
    return model


def load_model(robot: str, params: str | None = None):
    """The robot model for a batch's up-front checks (the robot file or params may be URLs)."""
    if not is_url(robot) and not (params and is_url(params)):
        return _model_for(robot, params)
    import tempfile

    from .loaders import load_robot

    with tempfile.TemporaryDirectory(prefix="rnecli-batch-") as tmp:
        local_robot = _fetch(robot, _subdir(tmp, "robot")) if is_url(robot) else robot
        local_params = _fetch(params, _subdir(tmp, "params")) if params and is_url(params) else params
        try:
            return load_robot(local_robot, local_params)
        except InputError as error:
            names = {local_robot: robot, local_params: params}
            raise InputError(names.get(error.source, error.source), error.location, error.message) from None


def worker_name() -> str:
    import socket
    return f"{socket.gethostname()}:{os.getpid()}"


def run_one(job: BatchJob, input_path: str) -> FileResult:
    """Run the torque pipeline on one input; bad input becomes ``status="failed"`` with the
    one-line error. Unexpected exceptions are caught too (``internal=True``, with the traceback)
    so a batch always finishes; ``KeyboardInterrupt`` / ``SystemExit`` propagate."""
    from .io.atomic import OutputTransaction

    output_path = job.output_for(input_path)
    started = _time.perf_counter()
    try:
        # A file's result and sidecar are committed together when it finishes (independently of
        # the batch: a finished file stays finished), fsync-ed, since --skip-existing trusts them.
        with OutputTransaction(independent=True, durable=True):
            if is_url(input_path) or is_url(output_path) or is_url(job.robot) or (job.params and is_url(job.params)):
                result = _run_staged(job, input_path, output_path)
            else:
                result = _run_local(job, input_path, output_path)
    except (InputError, OutputError) as error:
        result = FileResult(input=str(input_path), output=None, status=FAILED, error=str(error))
    except (OSError, MemoryError) as error:  # the one mapping of operating-system errors (see rnecli.errors)
        line = str(output_error(getattr(error, "filename", None) or output_path, error))
        result = FileResult(input=str(input_path), output=None, status=FAILED, error=line)
    except Exception as error:  # a bug: keep going, but say so loudly
        text = "".join(traceback.format_exception_only(type(error), error)).strip()
        result = FileResult(input=str(input_path), output=None, status=FAILED, internal=True,
                            error=f"internal error: {text}\n{traceback.format_exc()}")
    result.elapsed = _time.perf_counter() - started
    result.worker = worker_name()
    return result


def _run_local(job: BatchJob, input_path: str, output_path: str, *, robot=None, params=None,
               shown_input=None, shown_output=None, names: dict | None = None) -> FileResult:
    from .run import run_torques

    robot = robot or job.robot
    params = params if params is not None else job.params
    model = _model_for(robot, params, job.floating_base)
    # The analysis as `torques` attaches it, so that batch outputs are identical to `torques` outputs.
    extra_series, report = analysis_hooks(model, job.analysis)
    from .floating import floating_extra_columns

    extra_columns = floating_extra_columns(model, centroidal=job.centroidal, components=job.analysis.components)
    counting = [_CountSamples(_SAMPLE_COUNTER)] if _SAMPLE_COUNTER is not None else []
    summary = run_torques(robot, input_path, output_path, job.options, params=params, model=model,
                          extra_series=extra_series, observers=[report, *counting], extra_columns=extra_columns,
                          read_options=dict(job.read_options.get(_format_key(input_path), {})) or None,
                          writer_options=dict(job.writer_options) or None,
                          record={"margins": {"effort": job.analysis.effort_margin,
                                              "velocity": job.analysis.velocity_margin},
                                  **job.record, **(names or {})})
    peaks = [float(v) for v in summary.peak_abs_effort]
    limits = model.effort_limit[model.independent]
    analysis = report.report.to_dict()
    violations = [{key: v[key] for key in ("joint", "quantity", "value", "limit", "threshold", "first_time_s")}
                  for v in analysis["violations"]]
    return FileResult(input=shown_input or str(input_path), output=shown_output or str(output_path), status=OK,
                      samples=int(summary.samples), duration=float(summary.duration),
                      joint_names=list(summary.joint_names), peak_abs_effort=peaks,
                      peak_time=[float(v) for v in summary.peak_time],
                      effort_limit=[float(v) for v in limits], violations=violations,
                      warnings=list(getattr(summary, "warnings", ()) or ()), analysis=analysis)


def _fetch(url: str, directory: str) -> str:
    """A local copy of a URL's file, in ``directory``, under its own base name."""
    fs, path = _url_fs(url)
    local = os.path.join(directory, PurePosixPath(path).name)
    try:
        fs.get_file(path, local)
    except FileNotFoundError:
        raise InputError(url, None, "no such file") from None
    return local


def _subdir(parent: str, name: str) -> str:
    path = os.path.join(parent, name)
    os.makedirs(path, exist_ok=True)
    return path


def _run_staged(job: BatchJob, input_path: str, output_path: str) -> FileResult:
    """Run with URL inputs/outputs: copy inputs to a local folder, run, upload finished files."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="rnecli-batch-") as tmp:
        inputs_dir = os.path.join(tmp, "in")
        outputs_dir = os.path.join(tmp, "out")
        os.mkdir(inputs_dir)
        os.mkdir(outputs_dir)
        robot = _fetch(job.robot, _subdir(tmp, "robot")) if is_url(job.robot) else job.robot
        params = None
        if job.params:
            params = _fetch(job.params, _subdir(tmp, "params")) if is_url(job.params) else job.params
        local_in = _fetch(input_path, inputs_dir) if is_url(input_path) else input_path
        local_out = os.path.join(outputs_dir, _base_name(output_path)) if is_url(output_path) else output_path
        from .io.atomic import OutputTransaction

        try:
            # The metadata names the inputs as given (URLs), not the temporary copies (their hashes are the same).
            given = {"robot_path": job.robot if is_url(job.robot) else None,
                     "trajectory_path": str(input_path) if is_url(input_path) else None,
                     "params_path": job.params if job.params and is_url(job.params) else None}
            with OutputTransaction(independent=True):  # the local result is in place before it is uploaded
                result = _run_local(job, local_in, local_out, robot=robot, params=params,
                                    shown_input=str(input_path), shown_output=str(output_path),
                                    names={k: v for k, v in given.items() if v is not None})
        except InputError as error:
            # Name the files as the user gave them, not the temporary copies.
            names: dict[str | None, str | None] = {local_in: str(input_path), robot: job.robot,
                                                   local_out: str(output_path)}
            if params:
                names[params] = job.params
            raise InputError(names.get(error.source, error.source), error.location, error.message) from None
        if is_url(output_path):
            fs, remote = _url_fs(output_path)
            fs.put_file(local_out, remote)
            side = sidecar_path(local_out)
            if side is not None and os.path.exists(side):
                fs.put_file(side, sidecar_path(remote))
        return result


# ---------------------------------------------------------------------------------------------
# Running many: in-process, local processes, Dask
# ---------------------------------------------------------------------------------------------

#: samples computed so far by this process's runs, for the parent's progress line: a shared
#: ``multiprocessing.Value`` (set in every local worker by :func:`_init_worker`) or None.
_SAMPLE_COUNTER = None


class _CountSamples:
    """Run observer: adds every chunk's samples to the shared counter (progress within files)."""

    def __init__(self, counter):
        self.counter = counter

    def on_chunk(self, chunk) -> None:
        with self.counter.get_lock():
            self.counter.value += chunk.trajectory.n_samples

    def finish(self, summary) -> None:
        pass


def _init_worker(counter=None):
    """Local worker processes: Ctrl-C is the parent's to handle (it stops the workers and cleans
    up after them), and one thread each: the pool already has one process per core, and
    pyarrow's thread pools on top of it only oversubscribe the cores. ``counter``: the shared
    sample counter of the parent's progress line."""
    global _SAMPLE_COUNTER
    _SAMPLE_COUNTER = counter
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the parent may treat SIGTERM as Ctrl-C; a worker just stops
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
    # A parent killed outright (SIGKILL: no cleanup) must not leave its workers computing and writing
    # results; their temporaries (named with their pid) are removed by the next run on the same outputs.
    die_with_parent(signal.SIGTERM)
    import pyarrow
    pyarrow.set_cpu_count(1)
    pyarrow.set_io_thread_count(1)


def remove_partials(outputs: Iterable[str]) -> list[str]:
    """Delete the temporary files (``.<name>.*.partial``, see :mod:`rnecli.io.atomic`) that killed
    writers of these outputs (and of their metadata sidecars) left behind; returns what was removed."""
    removed = []
    for output in outputs:
        if is_url(output):
            continue  # remote outputs are uploaded whole; their temporaries live in the worker's temp folder
        directory = os.path.dirname(output) or "."
        for target in filter(None, (output, sidecar_path(output))):
            pattern = os.path.join(_glob.escape(directory), "." + _glob.escape(os.path.basename(target)) + ".*.partial")
            for leftover in _glob.glob(pattern):
                try:
                    os.unlink(leftover)
                    removed.append(leftover)
                except FileNotFoundError:
                    pass
    return removed


def remove_unfinished(job: "BatchJob", inputs: Iterable[str], since: float) -> list[str]:
    """After an interruption: results of these (unfinished) inputs that this run wrote (modified
    at or after ``since``, s since the epoch) — a result renamed into place whose metadata
    sidecar never followed, say — are removed with their sidecars, so that the results left
    are exactly the finished ones. Older files (a previous run's) are kept."""
    removed = []
    for path in inputs:
        output = job.output_for(path)
        if is_url(output):
            continue
        for target in filter(None, (output, sidecar_path(output))):
            t = _mtime(target)
            if t is not None and t >= since:
                try:
                    os.unlink(target)
                    removed.append(target)
                except FileNotFoundError:
                    pass
    return removed


def sample_counter():
    """A shared sample counter for :func:`run_batch` (``sample_counter``) and :class:`Progress`.
    Made in a spawn context: its lock can then go to workers of any start method (a fork-context
    lock cannot be pickled for forkserver workers, and the start method depends on whether threads
    run when the pool starts, see :func:`rnecli.processes.start_method`)."""
    import multiprocessing

    return multiprocessing.get_context("spawn").Value("q", 0)


def _results_in_process(job: BatchJob, inputs: Sequence[str], counter=None) -> Iterator[FileResult]:
    global _SAMPLE_COUNTER
    previous, _SAMPLE_COUNTER = _SAMPLE_COUNTER, counter
    try:
        for path in inputs:
            yield run_one(job, path)
    finally:
        _SAMPLE_COUNTER = previous


def _results_local(job: BatchJob, inputs: Sequence[str], workers: int, counter=None) -> Iterator[FileResult]:
    """Results in completion order from ``workers`` local processes. On interruption (Ctrl-C) the
    pending files are cancelled, the workers terminated and their partial files removed."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    method = start_method()
    context = multiprocessing.get_context(method)
    if method == "forkserver":  # workers forked from a server that has imported the pipeline once
        context.set_forkserver_preload(["rnecli.batch", "rnecli.run", "rnecli.analysis", "rnecli.loaders",
                                        "rnecli.io.csv", "pyarrow.csv"])
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_init_worker,
                                   initargs=(counter,))
    futures = {}
    clean = False
    try:
        futures = {executor.submit(run_one, job, path): path for path in inputs}
        for future in as_completed(futures):
            try:
                yield future.result()
            except BrokenProcessPool:
                yield FileResult(input=futures[future], output=None, status=FAILED, internal=True,
                                 error="internal error: a worker process died (killed, or out of memory?)")
        clean = True
    finally:
        if clean:
            executor.shutdown(wait=True)
        else:
            _stop_executor(executor, futures)
            remove_partials(job.output_for(p) for p in inputs)


def _stop_executor(executor, futures) -> None:
    """Terminate the workers now (running files die mid-write; the caller removes their
    temporaries). Futures are not cancelled first: the pool marks them all broken itself, and a
    cancelled one would trip it up (CPython 3.11 raises InvalidStateError in its manager thread)."""
    processes = list((getattr(executor, "_processes", None) or {}).values())
    terminate = getattr(executor, "terminate_workers", None)  # Python ≥ 3.14
    if terminate is not None:
        terminate()
    else:
        for process in processes:
            if process.is_alive():
                process.terminate()
    for process in processes:
        process.join(timeout=10)
    executor.shutdown(wait=True)


def _absolute(path):
    return path if path is None or is_url(path) else os.path.abspath(path)


def _absolute_job(job: BatchJob) -> BatchJob:
    from dataclasses import replace
    return replace(job, robot=_absolute(job.robot), params=_absolute(job.params), output_dir=_absolute(job.output_dir))


def _probe_tcp(address: str, timeout: float, where: str) -> None:
    """A plain TCP connection first, for a ``tcp://host:port`` address: a refused or unroutable
    one is said at once (Dask retries it until its timeout, then words it vaguely)."""
    import socket
    from urllib.parse import urlsplit

    if not str(address).startswith("tcp://"):
        return
    try:
        parts = urlsplit(str(address))
        host, port = parts.hostname, parts.port
    except ValueError:
        return
    if not host or not port:
        return
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except socket.timeout:
        raise ClusterError(f"cannot reach the {where}: no connection in {timeout:g} s "
                           "(--scheduler-timeout sets the wait)") from None
    except OSError as error:
        raise ClusterError(f"cannot reach the {where}: {error.strerror or error}") from None


def connect_scheduler(address: str, timeout: float = CONNECT_TIMEOUT_S):
    """A ``distributed.Client`` on the scheduler at ``address``, or :class:`ClusterError` within
    ``timeout`` seconds (plus a fraction of a second) whatever the address does: refuses the
    connection, accepts it and says nothing (a silent listener), or answers in another protocol
    (an HTTP server: Dask's framing then reads a length of exabytes). Dask's own timeouts are set
    to ``timeout`` too, but the handshake can outlast them, so the connection is made in a helper
    thread and abandoned (a daemon thread: it cannot hold the exit) when the deadline passes."""
    import threading

    import dask
    from distributed import Client

    where = f"Dask scheduler at {address}"
    _probe_tcp(address, timeout, where)
    outcome: dict = {}
    settings = {"distributed.comm.timeouts.connect": f"{timeout}s"}

    def connect():
        try:
            with dask.config.set(settings):
                outcome["client"] = Client(address, timeout=timeout)
        except BaseException as error:  # noqa: BLE001 - reported below, in the caller's thread
            outcome["error"] = error

    thread = threading.Thread(target=connect, name="rnecli-dask-connect", daemon=True)
    thread.start()
    thread.join(timeout + 1.0)
    if "client" in outcome:
        return outcome["client"]
    error = outcome.get("error")
    if error is None or isinstance(error, (TimeoutError, OSError)) and "timeout" in str(error).lower().replace(" ", ""):
        raise ClusterError(f"cannot reach the {where}: no answer in {timeout:g} s (is it a Dask scheduler? "
                           "--scheduler-timeout sets the wait)")
    if isinstance(error, MemoryError):  # a length read from a peer that is no Dask scheduler
        raise ClusterError(f"cannot reach the {where}: it does not speak the Dask protocol") from None
    if isinstance(error, ValueError):  # a malformed address
        raise ClusterError(f"cannot reach the {where}: {error}") from None
    text = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    raise ClusterError(f"cannot reach the {where}: {text}") from None


def _results_dask(job: BatchJob, inputs: Sequence[str], scheduler,
                  timeout: float = CONNECT_TIMEOUT_S) -> Iterator[FileResult]:
    """Results in completion order from a Dask distributed cluster (``scheduler``: an address
    such as ``tcp://host:8786``, or a ``distributed.Client``). On interruption the pending tasks
    are cancelled; a task already running finishes its (atomic) output."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError(None, "--scheduler", "needs Dask distributed: pip install 'rnecli[dask]'") from None
    own_client = not isinstance(scheduler, Client)
    client = connect_scheduler(scheduler, timeout) if own_client else scheduler
    # Workers have their own working folder: local paths go to them absolute.
    remote_job = _absolute_job(job)
    futures = []
    try:
        futures = [client.submit(run_one, remote_job, _absolute(path), pure=False,
                                 key=f"rnecli-batch-{i}-{os.getpid()}-{_time.time_ns()}")
                   for i, path in enumerate(inputs)]
        by_key = {f.key: p for f, p in zip(futures, inputs)}
        for future in as_completed(futures):
            try:
                result = future.result()
                result.input = by_key[future.key]  # as given here
            except Exception as error:  # a worker lost, an import error on the worker...
                text = "".join(traceback.format_exception_only(type(error), error)).strip()
                result = FileResult(input=by_key[future.key], output=None, status=FAILED, internal=True,
                                    error=f"internal error on the cluster: {text}")
            yield result
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            client.cancel(pending)
        if own_client:
            client.close()


# ---------------------------------------------------------------------------------------------
# The whole batch
# ---------------------------------------------------------------------------------------------

@dataclass
class BatchOutcome:
    """Every input's result, in input order, and the run's figures."""

    results: list
    elapsed: float
    interrupted: bool = False
    report_path: str | None = None

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.results)

    @property
    def failed(self) -> int:
        return self.count(FAILED)

    @property
    def internal_errors(self) -> int:
        return sum(r.internal for r in self.results)


class Progress:
    """``files done / total`` with throughput (files computed per second, skipped ones not counted)
    and an estimate of the time left, on one rewritten line of a terminal.

    With ``samples`` (a shared counter the runs add every chunk's samples to, see
    :func:`run_batch`'s ``sample_counter``) the line also shows the samples computed, within
    files still running, and their rate, redrawn every ``interval`` s by a thread; ``total_samples``
    (an estimate, see :func:`rnecli.analysis.estimate_samples`) adds the time left by samples."""

    def __init__(self, total: int, stream=None, enabled: bool | None = None, *, samples=None,
                 total_samples: int | None = None, interval: float = 0.5):
        self.total = total
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.done = self.failed = self.skipped = 0
        self.started = _time.perf_counter()
        self.samples = samples
        self.total_samples = total_samples
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        if self.enabled and samples is not None:
            from . import console

            console.attach_progress(self)
            self._thread = threading.Thread(target=self._tick, args=(interval,), daemon=True)
            self._thread.start()

    def _tick(self, interval: float) -> None:
        while not self._stop.wait(interval):
            self.redraw()

    def update(self, result: FileResult) -> None:
        self.done += 1
        self.failed += result.status == FAILED
        self.skipped += result.status == SKIPPED
        if result.status == SKIPPED:
            self.started = _time.perf_counter()  # the rate counts computed files only
        self.redraw()

    def text(self) -> str:
        computed = self.done - self.skipped
        elapsed = max(_time.perf_counter() - self.started, 1e-9)
        rate = computed / elapsed
        left = f", {(self.total - self.done) / rate:.0f} s left" if rate > 0 else ""
        extra = "".join(f", {n} {what}" for n, what in ((self.failed, "failed"), (self.skipped, "skipped")) if n)
        samples = ""
        if self.samples is not None:
            done = int(self.samples.value)
            sample_rate = done / elapsed
            of = f"/{_count(self.total_samples)}" if self.total_samples else ""
            samples = f", {_count(done)}{of} samples, {_count(sample_rate)} samples/s"
            if self.total_samples and sample_rate > 0:
                left = f", {max(0.0, self.total_samples - done) / sample_rate:.0f} s left"
        return f"rnecli batch: {self.done}/{self.total} files{extra}{samples}, {rate:.3g} files/s{left}   "

    def redraw(self) -> None:
        if not self.enabled:
            return
        with self._lock:
            self.stream.write("\r" + self.text())
            self.stream.flush()

    def clear(self) -> None:
        """Blank the line (for a message printed meanwhile, see :mod:`rnecli.console`)."""
        with self._lock:
            self.stream.write("\r" + " " * len(self.text()) + "\r")
            self.stream.flush()

    def close(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
            from . import console

            console.detach_progress(self)
        if self.enabled and (self.done or self.samples is not None):
            self.stream.write("\n")
            self.stream.flush()


def _count(n: float) -> str:
    for scale, unit in ((1e9, " G"), (1e6, " M"), (1e3, " k")):
        if abs(n) >= scale:
            return f"{n / scale:.3g}{unit}"
    return f"{n:.0f}"


def run_batch(job: BatchJob, inputs: Sequence[str], *, workers: int | None = None, scheduler=None,
              skip_existing: bool = False, on_result: Callable[[FileResult], None] | None = None,
              report: bool = True, sample_counter=None, scheduler_timeout: float = CONNECT_TIMEOUT_S) -> BatchOutcome:
    """Run ``job`` over ``inputs`` (already expanded, see :func:`expand_inputs`).

    ``scheduler``: a Dask scheduler address or client (else local processes: ``workers``, default
    the number of cores; 1 runs in this process); ``scheduler_timeout``: seconds to reach it
    (:class:`~rnecli.errors.ClusterError` after that). ``skip_existing``: leave inputs whose output
    is up to date (:func:`is_up_to_date`). Writes ``<output dir>/report.json`` (atomically, also
    after an interruption, listing what finished) unless ``report=False``; a
    ``KeyboardInterrupt`` is re-raised after that. ``sample_counter``: a ``multiprocessing.Value``
    ('q') that every local run (in this process or a worker) adds its chunks' samples to, for
    progress within files (not on a Dask cluster).
    """
    started = _time.perf_counter()
    started_wall = _time.time()
    inputs = list(inputs)
    outputs = plan_outputs(inputs, job.output_dir, job.extension)
    make_output_dir(job.output_dir)
    results: dict[str, FileResult] = {}
    todo = []
    for path, out in zip(inputs, outputs):
        if skip_existing and is_up_to_date(job, path, out):
            results[path] = FileResult(input=path, output=out, status=SKIPPED)
            if on_result:
                on_result(results[path])
        else:
            todo.append(path)
    workers = workers or os.cpu_count() or 1
    stream: Iterator[FileResult]
    if not todo:
        stream = iter(())
    elif scheduler is not None:
        stream = _results_dask(job, todo, scheduler, scheduler_timeout)
    elif workers == 1 or len(todo) == 1:
        stream = _results_in_process(job, todo, sample_counter)
    else:
        stream = _results_local(job, todo, min(workers, len(todo)), sample_counter)
    interrupted = finished = False
    try:
        for result in stream:
            results[result.input] = result
            if on_result:
                on_result(result)
        finished = True
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        # Stop the workers (and clean up after them) now, not when the generator is collected.
        close = getattr(stream, "close", None)
        if close is not None:
            close()
        if interrupted:
            remove_unfinished(job, [p for p in todo if p not in results], since=started_wall)
        ordered = [results[p] for p in inputs if p in results]
        outcome = BatchOutcome(results=ordered, elapsed=_time.perf_counter() - started, interrupted=interrupted)
        if report and (finished or interrupted):  # not when the batch could not run at all
            outcome.report_path = write_report(job, outcome, total=len(inputs))
    return outcome


def make_output_dir(output_dir: str) -> None:
    if is_url(output_dir):
        fs, path = _url_fs(output_dir)
        fs.makedirs(path, exist_ok=True)
        return
    from .errors import os_reason
    from .io.atomic import check_writable

    if os.path.exists(output_dir) and not os.path.isdir(output_dir):
        raise InputError(output_dir, None, "is not a folder (expected the output folder, -d)")
    try:
        os.makedirs(output_dir, exist_ok=True)
    except NotADirectoryError:
        raise InputError(output_dir, None, "a part of the path is not a folder") from None
    except OSError as error:
        raise OutputError(output_dir, os_reason(error), verb="cannot create the output folder") from None
    check_writable(os.path.join(output_dir, REPORT_NAME))  # a read-only folder: refused before any work


def report_dict(job: BatchJob, outcome: BatchOutcome, total: int) -> dict:
    return {
        **batch_record(job.robot, job.params, job.output_dir, job.extension, job.options),
        "interrupted": outcome.interrupted,
        "elapsed_s": outcome.elapsed,
        "counts": {"total": total, "ok": outcome.count(OK), "failed": outcome.failed,
                   "skipped": outcome.count(SKIPPED), "not_run": total - len(outcome.results)},
        "files": [r.to_dict() for r in outcome.results],
    }


def write_report(job: BatchJob, outcome: BatchOutcome, total: int) -> str:
    """``<output dir>/report.json``, written atomically (a URL output dir gets it uploaded)."""
    text = (json.dumps(report_dict(job, outcome, total), indent=1, allow_nan=False) + "\n").encode()
    if is_url(job.output_dir):
        path = str(job.output_dir).rstrip("/") + "/" + REPORT_NAME
        fs, remote = _url_fs(path)
        fs.pipe_file(remote, text)
        return path
    from .io.atomic import AtomicOutput

    path = os.path.join(job.output_dir, REPORT_NAME)
    # On its own (not with a transaction): it is written also on the way out of an interrupted batch.
    with AtomicOutput(path, independent=True, durable=True) as handle:
        handle.write(text)
    return path


def format_table(results: Sequence[FileResult]) -> list[str]:
    """One line per file: status, samples, duration, the largest peak |τ| (and its share of the
    joint's effort limit), the joints over their limit, or the error."""
    rows = [("file", "status", "samples", "duration s", "largest peak |effort|", "over limit / error")]
    for r in results:
        name = _base_name(r.input)
        if r.status == OK:
            peak_cell, over = "-", "-"
            if r.peak_abs_effort:
                ratios = {i: p / lim for i, (p, lim) in
                          enumerate(zip(r.peak_abs_effort, r.effort_limit or [math.inf] * len(r.peak_abs_effort)))
                          if lim and math.isfinite(lim) and lim > 0}  # joints with an effort limit
                if ratios:
                    k = max(ratios, key=lambda i: ratios[i])  # the first of equal ratios, as max() keeps it
                    peak_cell = f"{r.joint_names[k]} {r.peak_abs_effort[k]:.4g} ({100 * ratios[k]:.0f}% of limit)"
                else:
                    k = max(range(len(r.peak_abs_effort)), key=lambda i: r.peak_abs_effort[i])
                    peak_cell = f"{r.joint_names[k]} {r.peak_abs_effort[k]:.4g}"
            if r.violations:
                over = ", ".join(f"{v['joint']} {v['quantity']}" for v in r.violations)
            rows.append((name, r.status, str(r.samples), f"{r.duration:.4g}", peak_cell, over))
        elif r.status == SKIPPED:
            rows.append((name, r.status, "-", "-", "-", "up to date"))
        else:
            rows.append((name, r.status, "-", "-", "-", (r.error or "").splitlines()[0] if r.error else ""))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]) - 1)]
    lines = []
    for row in rows:
        lines.append("  ".join(cell.ljust(w) for cell, w in zip(row[:-1], widths)) + "  " + row[-1])
    return lines


def _format_key(input_path) -> str:
    """The key of ``BatchJob.read_options`` for an input: its suffix, or ``rosbag2`` for a rosbag2
    folder (or its metadata.yaml)."""
    path = str(input_path)
    if not is_url(path) and (os.path.isdir(path) or os.path.basename(path) == "metadata.yaml"):
        return "rosbag2"
    return Path(path).suffix.lower()
