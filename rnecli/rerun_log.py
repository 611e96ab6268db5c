"""Rerun recordings of a torque run: the robot moving, and its joint series over time.

:class:`RerunRecorder` is a run observer (see :class:`rnecli.run.ChunkObserver`): ``run_torques``
hands it every result chunk as it is computed (``on_chunk``), then the run summary (``finish``),
so a recording streams in bounded memory like the rest of the pipeline. rerun-sdk is imported only
when a recorder is made.

What a recording holds, on one ``time`` timeline (s, relative to the trajectory's own clock):

* The robot. A URDF is loaded by rerun's own URDF support (``log_file_from_path``, static): its
  visual geometry sits at ``/<robot>/visual_geometries/<link>/…``, attached to frames named after
  the links, with the URDF's joints as static parent→child transforms on ``/tf_static``. Each
  moving joint (mimic joints included, moved with their masters) then gets a time series of
  parent-link→child-link transforms on ``/transforms/<joint>``, computed by
  ``rerun.urdf.UrdfJoint.compute_transform_columns`` from q, so the geometry animates. A DH robot,
  or a URDF that rerun's parser rejects, gets generated geometry instead: lines from every body
  frame to its child joints and fixed frames (``/<robot>/links/<link>``), with the same frame
  naming and the transforms computed by :func:`rnecli.dynamics.joint_transforms`. Geometry is
  logged at most ``max_rate`` times per second of trajectory time.
* Per-joint scalar series, named like the CSV output's columns: ``/position/<joint>``,
  ``/velocity/<joint>``, ``/acceleration/<joint>``, ``/effort/<joint>`` (computed), and when the
  input had measured efforts ``/measured_effort/<joint>`` and ``/residual/<joint>`` (measured −
  computed); ``/friction/<joint>`` (the friction part of the effort) when friction is on;
  ``/effort_limit/<joint>/upper`` and ``/lower`` (±limit, a constant series) when the joint has a
  finite limit. Every ``decimate``-th sample is logged (1 = all).
* Optionally (``wrenches=True``) the joint reaction force and moment, as arrows at each joint
  origin in the child link frame: ``/wrenches/<joint>/force`` and ``/wrenches/<joint>/moment``.
* ``/summary``: a static Markdown document (robot, gravity, friction, derivative method, peaks).
* A default layout (blueprint, sent with the first chunk): the robot and the summary; one effort plot
  per joint (computed, measured, friction, limits together); one plot per quantity with every joint.

The file is written atomically: rerun writes a temporary file beside the target, renamed over it
by ``finish``; ``abort`` (or leaving a ``with`` block by an exception) removes it.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Callable

import numpy as np

from .dynamics import expand_mimic, inverse_dynamics, joint_friction, joint_transforms
from .errors import InputError
from .model import RobotModel
from .pipeline import TorqueChunk, TorqueOptions

#: rerun-sdk's API changes between releases; this module is written against the one below and later.
MIN_RERUN_VERSION = "0.32"

TIMELINE = "time"
LARGE_FILE_BYTES = 1_000_000_000  # above this, the report suggests --rerun-decimate
VIEWER_PORT = 9876  # rerun's default gRPC port: an already running viewer is reused
#: Legend names are the joint's name, qualified where one plot shows several series of a joint.
SERIES_QUALIFIER = {"effort": " computed", "measured_effort": " measured", "residual": " residual",
                    "friction": " friction"}
WRENCH_COLORS = {"force": (230, 80, 40), "moment": (60, 120, 230)}  # RGB of the reaction wrench arrows


class ViewerUnavailableError(RuntimeError):
    """``spawn=True`` but no Rerun viewer can be started here (no executable, or no display)."""


def _warn_stderr(message: str) -> None:
    print(f"rnecli: warning: {message}", file=sys.stderr)


def viewer_executable() -> str | None:
    """The Rerun viewer executable: ``rerun`` on PATH, else the one the rerun-sdk wheel ships."""
    found = shutil.which("rerun")
    if found:
        return found
    import importlib.util
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        candidate = Path(spec.origin).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if candidate.is_file():
            return str(candidate)
    return None


def viewer_problem() -> str | None:
    """Why a viewer window cannot be opened here, or ``None`` when it can."""
    if viewer_executable() is None:
        return "no Rerun viewer executable found (install it with: pip install rerun-sdk)"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display to open a window on (neither DISPLAY nor WAYLAND_DISPLAY is set)"
    return None


def missing_meshes(urdf_path) -> list[str]:
    """Warnings for the URDF's visual mesh files that cannot be found (the viewer draws nothing
    for them). Relative names are resolved against the URDF's folder, ``file://`` as absolute paths,
    ``package://<pkg>/…`` through ``ROS_PACKAGE_PATH`` (the same places rerun's loader looks)."""
    try:
        root = ET.parse(urdf_path).getroot()
    except (ET.ParseError, OSError):
        return []
    folder = Path(urdf_path).resolve().parent
    packages = [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    out = []
    for link in root.iter("link"):
        for mesh in link.findall("visual/geometry/mesh"):
            name = mesh.get("filename", "")
            candidates: list[Path] = []
            if name.startswith("package://"):
                package, _, rest = name[len("package://"):].partition("/")
                candidates = [p / package / rest for p in packages] + [p / rest for p in packages
                                                                        if p.name == package]
            elif name.startswith("file://"):
                candidates = [Path(name[len("file://"):])]
            elif name:
                candidates = [folder / name]
            if not any(c.is_file() for c in candidates):
                out.append(f"{urdf_path}: link '{link.get('name')}': mesh file '{name}' not found; "
                           "the recording shows that visual without it")
    return out


def _first_line(error) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def _port_open(port: int, host: str = "127.0.0.1") -> bool:
    import socket
    try:
        with socket.create_connection((host, port), timeout=1.0):
            return True
    except OSError:
        return False


def time_buckets(time: np.ndarray, t0: float, rate: float) -> np.ndarray:
    """Index of the 1/rate-long time slot of each sample, counted from ``t0`` (int64)."""
    return np.floor((np.asarray(time) - t0) * rate + 1e-9).astype(np.int64)


class RerunRecorder:
    """A Rerun recording of a torque run (see the module docstring for what it holds).

    ``model``: the robot as computed; ``robot_path``: its file (a ``.urdf`` is drawn from its visual
    geometry). ``path``: the ``.rrd`` file to write (or ``None``); ``spawn``: also stream to a newly
    started viewer (raises :class:`ViewerUnavailableError` when none can start). ``options``: the
    run's torque options (gravity, friction, external wrenches are needed for the friction series
    and the reaction wrenches). ``max_rate`` (Hz of trajectory time): geometry frames at most this
    often; ``decimate``: log every N-th sample of the scalar series. ``warn`` receives warnings.

    Use as a context manager around the run so that a failed run leaves no partial file::

        with RerunRecorder(model, "arm.urdf", path="arm.rrd") as recorder:
            run_torques("arm.urdf", "motion.csv", "out.csv", options, model=model, observers=[recorder])
    """

    def __init__(self, model: RobotModel, robot_path, *, path=None, spawn: bool = False,
                 options: TorqueOptions = TorqueOptions(), wrenches: bool = False, max_rate: float = 100.0,
                 decimate: int = 1, warn: Callable[[str], None] = _warn_stderr,
                 application_id: str = "rnecli"):
        if path is None and not spawn:
            raise ValueError("RerunRecorder: give a path, spawn=True, or both")
        if not (max_rate > 0 and math.isfinite(max_rate)):
            raise ValueError(f"RerunRecorder: max_rate must be a positive number of Hz, got {max_rate}")
        if int(decimate) < 1:
            raise ValueError(f"RerunRecorder: decimate must be ≥ 1, got {decimate}")
        if spawn:
            problem = viewer_problem()
            if problem:
                raise ViewerUnavailableError(f"cannot start the Rerun viewer: {problem}; "
                                             "write a file with --rerun FILE.rrd and open it where a "
                                             "display is available (rerun FILE.rrd)")
        import rerun as rr  # heavy: only when a recording is asked for

        self._rr = rr
        self.model = model
        self.robot_path = Path(str(robot_path))
        self.path = None if path is None else Path(str(path))
        self.options = options
        self.wrenches = wrenches
        self.max_rate = float(max_rate)
        self.decimate = int(decimate)
        self.warn = warn
        self.temporary: Path | None = None
        self.geometry_frames = 0
        self.series_samples = 0
        self._samples_seen = 0
        self._t0: float | None = None
        self._last_bucket = -1
        self._measured = False
        self._closed = False
        self.geometry = "none"  # "urdf" | "generated"
        self._joint_entities = [rr.escape_entity_path_part(n) for n in model.joint_names]
        self._independent_names = model.independent_names
        self._independent_entities = [rr.escape_entity_path_part(n) for n in model.independent_names]
        self._series_named: set[str] = set()
        W = model.total_mass * float(np.linalg.norm(options.gravity))
        #: arrow scale, m per N (force) and m per N·m (moment): the robot's weight draws 0.5 m long.
        self.force_scale = 0.5 / W if W > 0 else 0.01
        self.moment_scale = self.force_scale

        self.rec = rr.RecordingStream(application_id)
        sinks = []
        if self.path is not None:
            target = self.path
            folder = target.parent if str(target.parent) else Path(".")
            if not folder.is_dir():
                raise InputError(str(target), None, f"cannot write: folder '{folder}' does not exist")
            fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".partial", dir=folder)
            os.close(fd)
            self.temporary = Path(name)
            sinks.append(rr.FileSink(str(self.temporary)))
        try:
            if spawn:
                try:
                    rr.spawn(port=VIEWER_PORT, connect=False, executable_path=viewer_executable(),
                             recording=self.rec)
                except RuntimeError as error:
                    raise ViewerUnavailableError(f"cannot start the Rerun viewer: {_first_line(error)}") from None
                if not _port_open(VIEWER_PORT):
                    raise ViewerUnavailableError(
                        "cannot start the Rerun viewer: it exited before accepting connections (its own "
                        "messages above say why); write a file with --rerun FILE.rrd instead")
                sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"))
            self.rec.set_sinks(*sinks)
            self._log_static()
        except BaseException:
            self.abort()
            raise

    # ----- context manager: no partial file on error -----------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None or not self._closed:
            self.abort()
        return False

    def abort(self) -> None:
        """Stop recording and remove the temporary file (nothing is left at ``path``)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.rec.disconnect()
        finally:
            if self.temporary is not None:
                self.temporary.unlink(missing_ok=True)

    # ----- static content ---------------------------------------------------------------------
    def _time(self, seconds: np.ndarray):
        # Rounded to the nearest ns here: rerun would truncate float seconds (2.002 s → 2.001999999 s).
        ns = np.rint(np.asarray(seconds, dtype=np.float64) * 1e9).astype(np.int64)
        return [self._rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))]

    def _log_static(self) -> None:
        rr = self._rr
        model = self.model
        self.tree = None
        if self.robot_path.suffix.lower() == ".urdf":
            from rerun.urdf import UrdfTree
            try:
                self.tree = UrdfTree.from_file_path(str(self.robot_path))
            except Exception as error:  # rerun's parser is stricter than ours
                self.warn(f"{self.robot_path}: rerun cannot load this URDF ({_first_line(error)}); the recording "
                          "draws simple link geometry from the model instead of the URDF visuals")
        if self.tree is not None:
            for warning in missing_meshes(self.robot_path):
                self.warn(warning)
            self.rec.log_file_from_path(str(self.robot_path), static=True)
            self.geometry = "urdf"
            self._urdf_joints = []
            for i, name in enumerate(model.joint_names):
                joint = self.tree.get_joint_by_name(name)
                if joint is None:
                    self.warn(f"{self.robot_path}: joint '{name}' is not in rerun's reading of the URDF; "
                              "it does not move in the recording")
                self._urdf_joints.append(joint)
        else:
            self._log_generated_geometry()
            self.geometry = "generated"
        if self.wrenches:
            for i, joint in zip(model.independent, self._independent_entities):
                frame = model.link_names[i]
                for kind, color in WRENCH_COLORS.items():
                    self.rec.log(f"/wrenches/{joint}/{kind}", rr.CoordinateFrame(frame),
                                 rr.Arrows3D.from_fields(colors=[color]), static=True)

    def _log_generated_geometry(self) -> None:
        """Lines between frames for a robot without usable visuals (DH, or a rejected URDF)."""
        rr = self._rr
        model = self.model
        root = "/" + rr.escape_entity_path_part(model.name)
        self.rec.log(root, rr.CoordinateFrame(model.base_link), static=True)
        # Fixed frames: each link's pose in its body's frame, as static named transforms.
        body_frame = {-1: model.base_link, **{i: link for i, link in enumerate(model.link_names)}}
        fixed = [(name, f) for name, f in model.frames.items() if name != body_frame[f.body]]
        for name, f in fixed:
            self.rec.log(f"{root}/fixed_frames/{rr.escape_entity_path_part(name)}",
                         rr.Transform3D(translation=f.translation, mat3x3=f.rotation,
                                        parent_frame=body_frame[f.body], child_frame=name), static=True)
        segments: dict[int, list[np.ndarray]] = {b: [] for b in range(-1, model.n_joints)}
        for j in range(model.n_joints):
            segments[int(model.parent[j])].append(np.asarray(model.joint_translation[j]))
        for name, f in fixed:
            segments[f.body].append(np.asarray(f.translation))
        lengths = [np.linalg.norm(p) for ps in segments.values() for p in ps]
        longest = max([x for x in lengths if x > 0], default=0.1)
        radius = max(0.04 * longest, 1e-3)
        for body, ends in segments.items():
            link = body_frame[body]
            entity = f"{root}/links/{rr.escape_entity_path_part(link)}"
            self.rec.log(entity, rr.CoordinateFrame(link), static=True)
            strips = [np.array([np.zeros(3), p]) for p in ends if np.linalg.norm(p) > 0]
            archetypes = [rr.Points3D(np.zeros((1, 3)), radii=1.5 * radius)]
            if strips:
                archetypes.append(rr.LineStrips3D(strips, radii=radius))
            self.rec.log(entity, *archetypes, static=True)

    def blueprint(self, *, measured: bool):
        """The default layout: the robot and the summary on the left; on the right, tabs of
        per-quantity plots (every joint in one plot) and one effort plot per joint (computed,
        measured, friction and limits together)."""
        import rerun.blueprint as rrb

        quantities = ["effort", "position", "velocity", "acceleration"]
        if measured:
            quantities[1:1] = ["measured_effort", "residual"]
        if self.options.friction:
            quantities.append("friction")
        per_joint = []
        for joint in self._independent_entities:
            contents = [f"/effort/{joint}", f"/effort_limit/{joint}/**"]
            if measured:
                contents.append(f"/measured_effort/{joint}")
            if self.options.friction:
                contents.append(f"/friction/{joint}")
            per_joint.append(rrb.TimeSeriesView(origin="/", contents=contents, name=joint))
        tabs = [rrb.Grid(*per_joint, name="effort by joint")]
        tabs += [rrb.TimeSeriesView(origin=f"/{q}", name=q.replace("_", " ")) for q in quantities]
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(rrb.Spatial3DView(origin="/", name="robot"),
                             rrb.TextDocumentView(origin="/summary", name="summary"), row_shares=[3, 1]),
                rrb.Tabs(*tabs),
                column_shares=[2, 3]),
            collapse_panels=False)

    def _send_blueprint(self, *, measured: bool) -> None:
        self.rec.send_blueprint(self.blueprint(measured=measured), make_active=True, make_default=True)

    def _name_series(self, entity: str, label: str) -> None:
        if entity not in self._series_named:
            self._series_named.add(entity)
            self.rec.log(entity, self._rr.SeriesLines(names=label), static=True)

    # ----- streaming ----------------------------------------------------------------------------
    def on_chunk(self, chunk: TorqueChunk) -> None:
        trajectory = chunk.trajectory
        time = np.asarray(trajectory.time, dtype=np.float64)
        T = time.shape[0]
        if T == 0:
            return
        if self._t0 is None:
            self._t0 = float(time[0])
            self._send_blueprint(measured=trajectory.effort is not None)
        # Scalar series: every decimate-th sample of the whole run.
        index = self._samples_seen + np.arange(T)
        keep = np.flatnonzero(index % self.decimate == 0)
        self._samples_seen += T
        if keep.size:
            self._log_series(chunk, keep)
            self.series_samples += int(keep.size)
        # Geometry: the first sample of each 1/max_rate slot of trajectory time.
        buckets = time_buckets(time, self._t0, self.max_rate)
        fresh = np.flatnonzero((buckets > self._last_bucket)
                               & np.concatenate([[True], buckets[1:] != buckets[:-1]]))
        if fresh.size:
            self._last_bucket = int(buckets[fresh[-1]])
            self._log_geometry(chunk, fresh)
            self.geometry_frames += int(fresh.size)

    def _send_scalars(self, entity: str, label: str, t: np.ndarray, values: np.ndarray) -> None:
        rr = self._rr
        self._name_series(entity, label)
        self.rec.send_columns(entity, indexes=self._time(t),
                              columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=np.float64)))

    def _log_series(self, chunk: TorqueChunk, keep: np.ndarray) -> None:
        model = self.model
        trajectory = chunk.trajectory
        t = trajectory.time[keep]
        series = {"position": trajectory.position, "velocity": trajectory.velocity,
                  "acceleration": trajectory.acceleration, "effort": chunk.result.tau}
        if trajectory.effort is not None:
            self._measured = True
            series["measured_effort"] = trajectory.effort
            series["residual"] = trajectory.effort - chunk.result.tau
        if self.options.friction:
            series["friction"] = joint_friction(model, trajectory.velocity[keep])
        for quantity, values in series.items():
            if values is None:
                continue
            if quantity != "friction":
                values = values[keep]
            qualifier = SERIES_QUALIFIER.get(quantity, "")
            for k, (name, joint) in enumerate(zip(self._independent_names, self._independent_entities)):
                self._send_scalars(f"/{quantity}/{joint}", name + qualifier, t, values[:, k])
        # Effort limits as constant series: a point at each end of every chunk's logged span.
        limits = model.effort_limit[model.independent]
        ends = t[[0, -1]] if t.size > 1 else t
        for k, (name, joint) in enumerate(zip(self._independent_names, self._independent_entities)):
            if math.isfinite(limits[k]):
                for side, sign in (("upper", 1.0), ("lower", -1.0)):
                    self._send_scalars(f"/effort_limit/{joint}/{side}", f"{name} {side} limit", ends,
                                       np.full(ends.shape, sign * limits[k]))

    def _log_geometry(self, chunk: TorqueChunk, rows: np.ndarray) -> None:
        rr = self._rr
        model = self.model
        trajectory = chunk.trajectory
        t = trajectory.time[rows]
        q_full = expand_mimic(model, trajectory.position[rows])
        index = self._time(t)
        if self.geometry == "urdf":
            for i, joint in enumerate(self._urdf_joints):
                if joint is None:
                    continue
                columns = joint.compute_transform_columns(q_full[:, i].tolist(), clamp=False)
                self.rec.send_columns(f"/transforms/{self._joint_entities[i]}", indexes=index, columns=columns)
        else:
            rotation, translation = joint_transforms(model, q_full)
            parents = [model.base_link if p < 0 else model.link_names[p] for p in model.parent]
            for i in range(model.n_joints):
                self.rec.send_columns(
                    f"/transforms/{self._joint_entities[i]}", indexes=index,
                    columns=rr.Transform3D.columns(translation=translation[:, i], mat3x3=rotation[:, i],
                                                   parent_frame=[parents[i]] * rows.size,
                                                   child_frame=[model.link_names[i]] * rows.size))
        if self.wrenches:
            result = chunk.result
            if result.joint_force is not None:
                force, moment = result.joint_force[rows], result.joint_moment[rows]
            else:  # the run did not ask for wrenches: compute them at the geometry samples only
                extra = inverse_dynamics(model, trajectory.position[rows], trajectory.velocity[rows],
                                         trajectory.acceleration[rows], gravity=self.options.gravity,
                                         external_wrenches=self.options.external_wrenches,
                                         friction=False, wrenches=True)
                force, moment = extra.joint_force, extra.joint_moment
            zeros = np.zeros((rows.size, 3))
            for k, joint in enumerate(self._independent_entities):
                for kind, values, scale in (("force", force, self.force_scale),
                                            ("moment", moment, self.moment_scale)):
                    self.rec.send_columns(
                        f"/wrenches/{joint}/{kind}", indexes=index,
                        columns=rr.Arrows3D.columns(vectors=values[:, k] * scale, origins=zeros))

    # ----- the end --------------------------------------------------------------------------------
    def summary_markdown(self, summary) -> str:
        model = self.model
        info = summary.info
        lines = [f"# rnecli torques: {info.robot if info else self.robot_path.name}", "",
                 f"- robot: `{self.robot_path.name}` ({model.name}), {model.dof} degrees of freedom, "
                 f"total mass {model.total_mass:.6g} kg",
                 f"- trajectory: `{info.trajectory}`, {summary.samples} samples over {summary.duration:.6g} s",
                 f"- gravity: ({', '.join(f'{g:g}' for g in info.gravity)}) m/s²",
                 f"- friction: {'on (viscous + Coulomb)' if info.friction else 'off'}",
                 f"- derivatives: {info.derivatives}"]
        if info.params:
            lines.append(f"- parameter file: `{info.params}`")
        for w in info.external_wrenches:
            lines.append(f"- external wrench on `{w['link']}`: force {w['force']} N, moment {w['moment']} N·m")
        lines += ["", "| joint | peak abs effort | at t (s) | effort limit | peak / limit |", "|---|---|---|---|---|"]
        limits = model.effort_limit[model.independent]
        prismatic = model.is_prismatic[model.independent]
        for k, name in enumerate(summary.joint_names):
            unit = "N" if prismatic[k] else "N·m"
            limit = limits[k]
            ratio = f"{summary.peak_abs_effort[k] / limit:.1%}" if math.isfinite(limit) and limit > 0 else "-"
            lines.append(f"| {name} | {summary.peak_abs_effort[k]:.6g} {unit} | {summary.peak_time[k]:.6g} | "
                         f"{'-' if not math.isfinite(limit) else f'{limit:g} {unit}'} | {ratio} |")
        geometry = {"urdf": "URDF visual geometry (rerun's URDF loader)",
                    "generated": "generated link lines (no usable URDF visuals)"}[self.geometry]
        lines += ["", "## In this recording", "",
                  f"- robot drawn with {geometry}; {self.geometry_frames} poses, at most {self.max_rate:g} per s",
                  f"- scalar series: {self.series_samples} samples each"
                  + (f" (every {self.decimate}th sample)" if self.decimate > 1 else ""),
                  "- `/residual/<joint>` = measured − computed effort" if self._measured else
                  "- no measured efforts in the input"]
        if self.wrenches:
            lines.append(f"- joint reaction wrenches as arrows in the child link frame: force "
                         f"{self.force_scale:.4g} m/N, moment {self.moment_scale:.4g} m/(N·m)")
        return "\n".join(lines) + "\n"

    def finish(self, summary) -> None:
        """Write the summary document, close the recording and move the file into place."""
        rr = self._rr
        self.rec.log("/summary", rr.TextDocument(self.summary_markdown(summary), media_type=rr.MediaType.MARKDOWN),
                     static=True)
        try:
            self.rec.flush()
        except RuntimeError as error:  # the viewer went away (a file sink alone does not fail here)
            self.abort()
            raise ViewerUnavailableError(f"the Rerun viewer did not take the recording: {_first_line(error)}"
                                         ) from None
        self.rec.disconnect()
        self._closed = True
        if self.temporary is not None:
            os.chmod(self.temporary, 0o666 & ~_umask())
            os.replace(self.temporary, self.path)
            self.temporary = None

    def record(self, chunk: TorqueChunk, *, trajectory_name: str, derivatives: str = "given in the input",
               elapsed: float = 0.0) -> None:
        """Record one in-memory result (e.g. a retimed trajectory and its torques) and finish:
        for commands that do not stream through ``run_torques``."""
        from .provenance import run_info
        from .streaming import Peak
        from .run import RunSummary

        self.on_chunk(chunk)
        model, options = self.model, self.options
        time = chunk.trajectory.time
        peak = Peak(model.dof)
        peak.update(np.abs(chunk.result.tau), time)
        info = run_info(self.robot_path, str(trajectory_name), options, derivatives)
        self.finish(RunSummary(output=str(self.path), samples=int(time.size), duration=float(time[-1] - time[0]),
                               joint_names=model.independent_names, peak_abs_effort=peak.value,
                               peak_time=peak.time, info=info, elapsed=elapsed))

    def description(self) -> str:
        """One line for the command's report on stderr."""
        size = self.path.stat().st_size if self.path is not None and self.path.is_file() else None
        where = (f"wrote {self.path} ({size / 1e6:.3g} MB)" if size is not None else
                 f"wrote {self.path}" if self.path is not None else "streamed to the viewer")
        hint = ("; a smaller file: --rerun-decimate N" if size is not None and size > LARGE_FILE_BYTES
                and self.decimate == 1 else "")
        return (f"rerun: {where}: {self.geometry_frames} robot poses, {self.series_samples} samples per series"
                + (f"; open it with: rerun {self.path}" if self.path is not None else "") + hint)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
