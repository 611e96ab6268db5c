"""Whole jobs, file to file: what ``rnecli torques`` and ``rnecli retime`` do, as library calls.

``run_torques`` loads the robot, streams the trajectory file through the pipeline and writes the
results atomically; it returns a :class:`RunSummary`. The CLI (and batch mode) call this.
``run_retime`` reads a path of waypoints, retimes it (:mod:`rnecli.retime`) and writes the
trajectory with its metadata; ``retime_path`` is its first half, for ``torques --retime``.
Every result records its provenance through :mod:`rnecli.provenance`.
"""

from __future__ import annotations

import dataclasses
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterable, Protocol, Sequence

import numpy as np

from .chunking import chunk_rows as automatic_chunk_rows
from .defaults import TF_MAX_RATE
from .errors import InputError
from .io import open_result_writer, read_trajectory_chunks
from .io.atomic import OutputTransaction, check_writable
from .loaders import load_robot
from .model import RobotModel
from .pipeline import TorqueChunk, TorqueOptions, compute_torques, to_model_units, torque_chunks
from .provenance import BackgroundSha256, RunInfo, retime_record, run_info, write_metadata_sidecar
from .resources import resume_garbage_collection
from .rotations import UNIT_WARNING
from .streaming import Peak
from .transforms import WORLD_FRAME, TfSampler, output_tree
from .trajectory import concatenate, match_joints

if TYPE_CHECKING:  # imported where used: a torques run without --retime does not need rnecli.retime (~5 ms)
    from .retime import RetimeOptions, RetimeResult


@dataclass
class RunSummary:
    """Per-run figures: sample count, duration (s) and per-joint peak |τ| with its time."""

    output: str
    samples: int
    duration: float
    joint_names: tuple
    peak_abs_effort: np.ndarray
    peak_time: np.ndarray
    info: RunInfo
    elapsed: float
    warnings: list = field(default_factory=list)  # what the reader dropped or noticed (one line each)


class ChunkObserver(Protocol):
    """Something that watches a run: a report accumulator, a recording, a progress bar."""

    def on_chunk(self, chunk: TorqueChunk) -> None: ...

    def finish(self, summary: "RunSummary") -> None: ...


@dataclass(frozen=True)
class ExtraSeries:
    """An extra per-joint output series ``<name>/<joint>`` computed from each result chunk,
    e.g. a torque component or a residual: ``compute(model, chunk, options) -> (T, dof)``.
    ``when(chunk) -> bool``, if given, decides from the first result chunk whether the series is
    written at all (e.g. residuals only when the input carries measured effort)."""

    name: str
    compute: Callable
    when: Callable | None = None


@dataclass(frozen=True)
class ExtraColumns:
    """Single output columns computed from each result chunk (a floating base's only, today: CSV
    ``scalars``), e.g. the centre of mass: ``compute(model, chunk, options) -> {column: (T,)}``."""

    columns: tuple
    compute: Callable


def derivative_label(chunk: TorqueChunk, given_velocity: bool, given_acceleration: bool, options: TorqueOptions) -> str:
    savgol = f" (window {options.window}, order {options.order})" if options.derive == "savgol" else ""
    method = options.derive + savgol
    if given_velocity and given_acceleration:
        return "given in the input"
    if given_velocity:
        return f"velocity given; acceleration by {method}"
    if given_acceleration:
        return f"velocity by {method}; acceleration given"
    return method


def result_mapping(chunk: TorqueChunk) -> dict:
    """A result chunk as the writers take it."""
    t = chunk.trajectory
    out = {"time": t.time, "position": t.position, "velocity": t.velocity, "acceleration": t.acceleration,
           "effort": chunk.result.tau}
    if chunk.result.joint_force is not None:
        out["force"] = chunk.result.joint_force
        out["moment"] = chunk.result.joint_moment
    if t.time_ns is not None:
        out["time_ns"] = t.time_ns
    if t.effort is not None:
        out["measured_effort"] = t.effort
    result = chunk.result
    if result.base_force is not None and result.base_moment is not None:  # a floating base's wrench
        out["base_force"], out["base_moment"] = result.base_force, result.base_moment
        out.update(base_wrench_columns(result.base_force, result.base_moment))
    return out


#: A first chunk this long (samples) marks a run of many chunks: :func:`run_torques` then lets the
#: allocator keep freed chunk memory (:func:`rnecli.resources.keep_freed_memory`).
LONG_RUN_SAMPLES = 16384
#: The output columns of a floating base's generalised force (N; N·m about the base origin; base frame).
BASE_WRENCH_COLUMNS = tuple(f"base/{kind}/{axis}" for kind in ("force", "moment") for axis in "xyz")


def base_wrench_columns(force, moment) -> dict:
    """``base/force/x`` … ``base/moment/z`` (T,) columns of a base wrench."""
    values = np.concatenate([force, moment], axis=1)
    return {name: values[:, k] for k, name in enumerate(BASE_WRENCH_COLUMNS)}


def run_torques(robot_path, trajectory_path, output_path, options: TorqueOptions = TorqueOptions(), *,
                params=None, model: RobotModel | None = None, chunks: Iterable | None = None,
                extra_series: Sequence[ExtraSeries] = (), observers: Sequence[ChunkObserver] = (),
                writer_options: dict | None = None, read_options: dict | None = None,
                tf: bool | None = None, tf_max_rate: float = TF_MAX_RATE,
                record: dict | None = None, window=None,
                extra_columns: Sequence["ExtraColumns"] = (), tf_world_frame: str | None = None) -> RunSummary:
    """Compute torques for a trajectory file and write them to ``output_path`` (``-`` = stdout CSV).

    ``chunks``: trajectory chunks to use instead of reading ``trajectory_path`` (e.g. a retimed path;
    ``trajectory_path`` then only names the source). ``extra_series`` add output columns;
    ``observers`` see every result chunk, then the summary. ``writer_options``/``read_options`` go
    to the format's writer/reader. ``tf``: an MCAP output also gets the robot's link poses on
    ``/tf`` (at most ``tf_max_rate`` per s), ``/tf_static`` and ``/robot_description``
    (:mod:`rnecli.transforms`); None = for URDF robots; ``tf_world_frame``: a floating base's parent
    frame on ``/tf`` (default: the frame of the input's base topic, else the URDF floating joint's
    world link, else ``world``). Raises
    :class:`InputError` on bad input; nothing is left at ``output_path`` then. ``output_path=None``:
    a check-only run, nothing is written (the observers, e.g. a report, still see every chunk).
    ``record``: more provenance (:class:`RunInfo` fields such as ``margins`` and ``argv``) for the
    metadata. ``window``: a
    :class:`~rnecli.window.SampleWindow` (time window and decimation), applied to the samples as
    read, before derivatives.
    """
    started = _time.perf_counter()
    # The trajectory's hash (provenance) on a thread, beside the reading; waited for when the
    # metadata is needed: at the writer's opening for MCAP and Parquet/Feather (the metadata is inside the file), else
    # at the end (a CSV result's metadata is its sidecar, written last).
    trajectory_hash = BackgroundSha256(trajectory_path)
    hash_at_open = output_path is not None and str(output_path) != "-" and \
        Path(str(output_path)).suffix.lower() in (".mcap", ".parquet", ".feather", ".arrow")  # metadata inside
    if options.threads > 1:  # before the file's data fill this process (see start_workers)
        from .dynamics import start_workers

        start_workers(options.threads)
    model = model or load_robot(robot_path, params)
    if chunks is None:
        read_options = dict(read_options or {})
        if read_options.get("chunk_rows") is None:  # the default: scaled to the run's width (memory)
            read_options["chunk_rows"] = default_chunk_rows(model, options, read_options)
        # Only the model's joints are read: other columns of the file are ignored unparsed.
        chunks = read_trajectory_chunks(trajectory_path, joint_names=model.independent_names,
                                        hold=tuple(options.default_position), **read_options)
    if window is not None and window.selects:
        chunks = window.apply(chunks, source=trajectory_path)
    chunks = iter(chunks)
    # Peek at the first chunk: what the input carries decides the output's columns and metadata.
    first = next(chunks, None)
    if first is None:
        raise InputError(str(trajectory_path), None, "no samples")
    if first.n_samples >= LONG_RUN_SAMPLES:  # a long run: chunk after chunk of the same arrays
        from .resources import keep_freed_memory

        keep_freed_memory()
    given_velocity, given_acceleration = first.velocity is not None, first.acceleration is not None
    shadowed = [name for name in options.default_position if name in first.joint_names]

    def all_chunks():
        yield first
        yield from chunks

    peak = Peak(model.dof, value=0.0, time=0.0)  # |τ| ≥ 0: an all-zero joint peaks at 0 "at" t = 0
    deviation = 0.0  # the largest |‖q‖ − 1| of a base orientation that the reader normalised
    samples = 0
    t0 = t_end = None
    info = None
    writer = None
    # A batch passes the link-pose choices with the writer's options (its one channel for format options).
    writer_options = dict(writer_options or {})
    tf = writer_options.pop("tf", tf)
    tf_max_rate = writer_options.pop("tf_max_rate", tf_max_rate)
    # The base's parent on /tf: --world-frame, else the frame the input's base pose is in (MCAP/bag topics).
    found_world = first.metadata.get("world_frame")
    tf_world_frame = writer_options.pop("tf_world_frame", tf_world_frame) or (
        found_world if found_world not in model.frames else None)
    # /tf: the link tree from the robot's root; a floating base's pose in the world before it.
    tree = output_tree(model, robot_path, output_path, tf, max_rate=tf_max_rate, world_frame=tf_world_frame)
    sampler = TfSampler(tree) if tree is not None else None
    # The result and its sidecar are committed together (into the caller's transaction, if any).
    transaction = OutputTransaction()
    transaction.__enter__()
    # Overflow in the kernel is not a warning with a kernel line number: every chunk's result is
    # checked below, and a non-finite one is an error naming the sample (one finiteness rule).
    errstate = np.errstate(over="ignore", invalid="ignore", divide="ignore")
    errstate.__enter__()
    try:
        if output_path is not None:
            check_writable(output_path)
        for chunk in torque_chunks(model, all_chunks(), options):
            check_finite_result(chunk, samples, trajectory_path)
            if writer is None:
                extra_series = tuple(e for e in extra_series if e.when is None or e.when(chunk))
                info = run_info(robot_path, Path(str(trajectory_path)).name, options,
                                derivative_label(chunk, given_velocity, given_acceleration, options), params=params,
                                trajectory_path=trajectory_path,
                                trajectory_sha256=trajectory_hash if hash_at_open else BackgroundSha256(None))
                if record:
                    info = dataclasses.replace(info, **record)
                floating = {"scalars": BASE_WRENCH_COLUMNS + tuple(c for e in extra_columns for c in e.columns),
                            "base_frame": model.base_link,
                            # the frame of the MCAP output's CoM and momentum messages: /tf's world frame
                            "world_frame": (tree.base_edge[0] if tree is not None and tree.base_edge
                                            else tf_world_frame or WORLD_FRAME)} if model.floating else {}
                opened = NoOutput() if output_path is None else open_result_writer(output_path, model.independent_names,
                                            quantities=("position", "velocity", "acceleration", "effort"),
                                            extra=tuple(e.name for e in extra_series),
                                            wrenches=options.wrenches, metadata=info.as_dict(),
                                            frames={model.joint_names[i]: model.link_names[i]
                                                    for i in model.independent},
                                            **({"tf": tree.tf_tree()} if tree is not None else {}),
                                            **floating, **(writer_options or {}))
                opened.__enter__()
                writer = opened  # only a writer that opened is closed (and its temporary removed) on error
            mapping = result_mapping(chunk)
            for extra in extra_series:
                mapping[extra.name] = extra.compute(model, chunk, options)
            for columns in extra_columns:
                mapping.update(columns.compute(model, chunk, options))
            deviation = max(deviation, chunk.trajectory.metadata.get("quaternion_deviation", 0.0))
            if sampler is not None:  # the link poses of the samples that get a /tf message
                mapping["tf"] = sampler.sample(chunk.trajectory.time, chunk.trajectory.position,
                                               chunk.trajectory.base_position, chunk.trajectory.base_orientation)
            writer.write(mapping)
            if samples == 0:  # the first chunk: the run's imports are done (nothing if the collector was not paused)
                resume_garbage_collection()
            peak.update(np.abs(chunk.result.tau), chunk.trajectory.time)
            samples += chunk.trajectory.n_samples
            t0 = chunk.trajectory.time[0] if t0 is None else t0
            t_end = chunk.trajectory.time[-1]
            for observer in observers:
                observer.on_chunk(chunk)
        # The first chunk exists (checked above), so the writer opened and the figures are set.
        assert writer is not None and info is not None and t0 is not None and t_end is not None
        opened_writer, writer = writer, None
        opened_writer.__exit__(None, None, None)
        if not hash_at_open:
            info = dataclasses.replace(info, trajectory_sha256=trajectory_hash.result())
        if output_path is not None:
            write_metadata_sidecar(output_path, info.as_dict())
    except BaseException as error:
        errstate.__exit__(None, None, None)
        try:
            if writer is not None:
                writer.__exit__(type(error), error, error.__traceback__)
        finally:
            transaction.__exit__(type(error), error, error.__traceback__)
        raise
    errstate.__exit__(None, None, None)
    transaction.__exit__(None, None, None)
    summary = RunSummary(output="" if output_path is None else str(output_path), samples=samples,
                         duration=float(t_end - t0),
                         joint_names=model.independent_names, peak_abs_effort=peak.value, peak_time=peak.time,
                         info=info, elapsed=_time.perf_counter() - started)
    read_stats = first.metadata.get("read_stats")
    if read_stats is not None:
        summary.warnings.extend(read_stats.warnings())
    auxiliary_stats = first.metadata.get("auxiliary_stats")  # MCAP base/wrench topics: samples dropped
    if auxiliary_stats is not None:
        summary.warnings.extend(auxiliary_stats.warnings())
    summary.warnings.extend(f"--default-position {name}: the trajectory has joint '{name}' too; it was held at "
                            f"{options.default_position[name]:g} as asked, the file's values were not used"
                            for name in shadowed)
    if deviation > UNIT_WARNING:
        summary.warnings.append(f"{trajectory_path}: base/orientation: quaternions off unit norm by up to "
                                f"{deviation:.3g} were normalised")
    for observer in observers:
        observer.finish(summary)
    return summary


class NoOutput:
    """The writer of a check-only run (no ``-o``): takes every result chunk and writes nothing."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def write(self, mapping) -> None:
        pass
def check_finite_result(chunk: TorqueChunk, first_sample: int, source) -> None:
    """Raise :class:`InputError` unless every torque of ``chunk`` is finite: inputs whose magnitudes
    overflow float64 in the dynamics (positions of 1e200, times of 1e308) give inf/NaN, which must
    never be written and reported as a result. Cheap: one ``isfinite`` pass over τ per chunk.
    ``first_sample``: the chunk's first sample's index in the run (a CSV row is that + 2).

    The error names the input value to blame when there is one (a huge time or position, maybe a
    neighbour of the bad sample: derivatives spread it), else the bad sample and its derivatives."""
    tau = chunk.result.tau
    finite = np.isfinite(tau)
    if finite.all():
        return
    t = chunk.trajectory
    csv = str(source).lower().endswith(".csv")

    def where(k):
        sample = first_sample + k
        return f"row {sample + 2}" if csv else f"sample {sample + 1} (t = {float(t.time[k]):.9g} s)"

    def huge(values):
        return ~np.isfinite(values) | (np.abs(values) > 1e100)

    for name, values in (("time", t.time), ("position", t.position), ("velocity", t.velocity),
                         ("acceleration", t.acceleration)):
        if values is None:
            continue
        bad = np.argwhere(huge(np.asarray(values, float).reshape(len(t.time), -1)))
        if bad.size:
            k, j = (int(v) for v in bad[0])
            column = name if name == "time" else f"{name}/{t.joint_names[j]}"
            value = float(np.asarray(values).reshape(len(t.time), -1)[k, j])
            raise InputError(str(source), f"{where(k)}, column '{column}'",
                             f"{value:.6g} is too large: the torques overflow float64 (not finite); "
                             "expected values in a physical range")
    k = int(np.flatnonzero(~finite.all(axis=1))[0])
    raise InputError(str(source), where(k), "the torques are not finite (the inputs' magnitudes overflow "
                     "float64); expected values in a physical range")


# ----- retime: a path of waypoints to a trajectory ------------------------------------------------

#: The derivative label of a retimed trajectory's torques (its q̇ and q̈ are the retiming's own).
RETIMED = "retimed (toppra)"


def retimed_chunk(result: RetimeResult):
    """The retimed trajectory as ``torques`` reads it back from a ``retime`` output file: with the
    efforts the retiming computed as its effort columns, so ``torques --retime`` writes what
    ``retime`` then ``torques`` does (their residual, measured − computed, is 0 with the same model)."""
    return result.trajectory.replace(effort=result.effort)


def retimed_options(options: TorqueOptions) -> TorqueOptions:
    """The torque options for a retimed trajectory: it is already in model units (radians), with
    every independent joint (those held by ``default_position`` included), and its exact q̇, q̈."""
    return dataclasses.replace(options, degrees=False, default_position={})


def retime_path(model: RobotModel, path_file, options: TorqueOptions = TorqueOptions(),
                settings: RetimeOptions | None = None, *, read_options: dict | None = None) -> RetimeResult:
    """Read the waypoints in ``path_file`` (positions, matched to the model's joints by name; a time
    column is not used), convert them to model units as ``options`` say (``degrees``,
    ``default_position``) and retime them under the model's limits with ``options``' torque model
    (gravity, loads, friction) and ``settings``. Raises :class:`InputError` for bad input and
    :class:`~rnecli.errors.InfeasibleError` when no trajectory satisfies the limits. ``settings``:
    the default :class:`~rnecli.retime.RetimeOptions` when None."""
    from .retime import RetimeOptions, retime

    settings = settings if settings is not None else RetimeOptions()
    if model.floating:  # a path of joint waypoints says nothing of how the base moves
        raise InputError(model.source, "floating base", "retiming a path needs a fixed-base robot (a path has no "
                         "base motion; drop --floating-base, or make the URDF's floating joint fixed)")
    # joint_names/hold let a per-message format (MCAP) know which joints to look for; CSV ignores them.
    chunks = list(read_trajectory_chunks(path_file, require_time=False, joint_names=model.independent_names,
                                         hold=tuple(options.default_position), **(read_options or {})))
    if not chunks:
        raise InputError(str(path_file), None, "no waypoints (expected at least two rows after the header)")
    path = match_joints(concatenate(chunks), model.independent_names, default_position=options.default_position)
    path = to_model_units(model, path, options.degrees)
    return retime(model, path.position, velocity_scale=settings.velocity_scale,
                  acceleration_limit=settings.acceleration_limit, effort_scale=settings.effort_scale,
                  use_torque=settings.torque_limits, gravity=options.gravity,
                  external_wrenches=options.external_wrenches, friction=options.friction, dt=settings.dt,
                  start_velocity=settings.start_velocity, end_velocity=settings.end_velocity, source=str(path_file))


@dataclass
class RetimeRun:
    """A retimed path written to ``output``: the retiming's result (duration, limits' utilisation,
    samples) and the metadata recorded with it."""

    output: str
    result: RetimeResult
    info: dict
    model: RobotModel
    options: TorqueOptions

    def torques(self) -> TorqueChunk:
        """The retimed trajectory with the torques it needs, as one in-memory chunk (e.g. for a recording)."""
        return compute_torques(self.model, self.result.trajectory, retimed_options(self.options))


def run_retime(robot_path, path_file, output_path, options: TorqueOptions = TorqueOptions(),
               settings: RetimeOptions | None = None, *, params=None, model: RobotModel | None = None,
               record: dict | None = None) -> RetimeRun:
    """Retime the path in ``path_file`` (see :func:`retime_path`) and write the trajectory to
    ``output_path`` (by extension: CSV with a ``.meta.json`` sidecar, or MCAP JointState messages
    whose effort is the torques the motion needs; ``-`` = CSV on standard output), atomically.
    Nothing is written when the path cannot be retimed. ``settings``: the default
    :class:`~rnecli.retime.RetimeOptions` when None."""
    from .retime import RetimeOptions

    settings = settings if settings is not None else RetimeOptions()
    model = model or load_robot(robot_path, params)
    result = retime_path(model, path_file, options, settings)
    info = retime_record(robot_path, Path(str(path_file)).name, options, settings, duration=result.duration,
                         grid_size=result.grid_size, return_code=result.return_code, params=params,
                         path_file=path_file, record=record)
    t = result.trajectory
    with OutputTransaction():  # the trajectory and its sidecar together, or neither
        tree = output_tree(model, robot_path, output_path)
        # 'effort': the torques/forces the motion needs (the model's, viscous friction included as set),
        # as effort/<joint> columns in CSV and JointState effort in MCAP.
        with open_result_writer(output_path, model.independent_names,
                                quantities=("position", "velocity", "acceleration", "effort"), metadata=info,
                                **({"tf": tree.tf_tree()} if tree is not None else {})) as writer:
            mapping: dict = {"time": t.time, "position": t.position, "velocity": t.velocity,
                             "acceleration": t.acceleration, "effort": result.effort}
            if tree is not None:
                mapping["tf"] = TfSampler(tree).sample(t.time, t.position)
            writer.write(mapping)
        write_metadata_sidecar(output_path, info)
    return RetimeRun(output=str(output_path), result=result, info=info, model=model, options=options)


def default_chunk_rows(model: RobotModel, options: TorqueOptions, read_options: dict | None = None) -> int:
    """Samples per chunk when none is asked (:func:`rnecli.chunking.chunk_rows`): fewer for wide runs
    (many bodies, a floating base, joint reaction wrenches, load topics) so that a chunk's memory stays
    within :data:`rnecli.defaults.CHUNK_BYTES`."""
    read_options = read_options or {}
    loads = len(read_options.get("wrench_topics") or ()) + len(read_options.get("exerted_topics") or ())
    return automatic_chunk_rows(model, wrenches=options.wrenches, loads=loads)
