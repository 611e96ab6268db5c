"""The robot in a recording: its static geometry, then its pose (and optionally its joint reaction
wrenches) over time.

A URDF is loaded by rerun's own URDF support (``log_file_from_path``, static): its visual geometry
sits at ``/<robot>/visual_geometries/<link>/…``, attached to frames named after the links, with the
URDF's joints as static parent→child transforms on ``/tf_static``. Each moving joint (mimic joints
included, moved with their masters) then gets a time series of parent-link→child-link transforms on
``/transforms/<joint>``, computed by ``rerun.urdf.UrdfJoint.compute_transform_columns`` from q, so
the geometry animates. A DH robot, or a URDF that rerun's parser rejects, gets generated geometry
instead: lines from every body frame to its child joints and fixed frames
(``/<robot>/links/<link>``), with the same frame naming and the transforms computed by
:func:`rnecli.dynamics.joint_transforms`.

Wrenches (optional): the joint reaction force and moment as arrows at each joint origin in the child
link frame, ``/wrenches/<joint>/force`` and ``/wrenches/<joint>/moment``, scaled so that the robot's
weight draws 0.5 m long (m per N, m per N·m).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Callable

import numpy as np

from ..dynamics import ExternalWrench, expand_mimic, inverse_dynamics, joint_transforms
from ..model import RobotModel
from ..pipeline import TorqueChunk, TorqueOptions
from .sdk import first_line, time_index

WRENCH_COLORS = {"force": (230, 80, 40), "moment": (60, 120, 230)}  # RGB of the reaction wrench arrows


def missing_meshes(urdf_path, package_paths=()) -> list[str]:
    """Warnings for the URDF's visual mesh files that cannot be found (the viewer draws nothing
    for them). Relative names are resolved against the URDF's folder, ``file://`` as absolute paths,
    ``package://<pkg>/…`` through ``package_paths`` (--package-path), ``ROS_PACKAGE_PATH`` and
    ``AMENT_PREFIX_PATH`` (:mod:`rnecli.loaders.packages`); a warning for a ``package://`` name says
    where it looked."""
    from ..loaders.packages import resolve_uri, search_places

    try:
        root = ET.parse(urdf_path).getroot()
    except (ET.ParseError, OSError):
        return []
    folder = Path(urdf_path).resolve().parent
    out = []
    for link in root.iter("link"):
        for mesh in link.findall("visual/geometry/mesh"):
            name = mesh.get("filename", "")
            if not name:
                continue
            found = resolve_uri(name, folder, package_paths)
            if found is None or not found.is_file():
                where = f" (looked in: {search_places(package_paths)})" if name.startswith("package://") else ""
                out.append(f"{urdf_path}: link '{link.get('name')}': mesh file '{name}' not found{where}; "
                           "the recording shows that visual without it")
    return out


class RobotScene:
    """The robot of one recording (module docstring): ``log_static()`` once, then ``log_poses`` for
    the samples to draw. ``rr``: the rerun module; ``rec``: the recording stream; ``options``: the
    run's torque options (gravity sets the arrow scale; gravity and loads give the wrenches when the
    run did not compute them). After ``log_static``, ``geometry`` is ``"urdf"`` or ``"generated"``."""

    def __init__(self, rr, rec, model: RobotModel, robot_path: Path, options: TorqueOptions, *,
                 wrenches: bool, warn: Callable[[str], None]):
        self._rr = rr
        self.rec = rec
        self.model = model
        self.robot_path = robot_path
        self.options = options
        self.wrenches = wrenches
        self.warn = warn
        self.geometry = "none"  # "urdf" | "generated"
        self._urdf_joints: list = []
        self._joint_entities = [rr.escape_entity_path_part(n) for n in model.joint_names]
        self._independent_entities = [rr.escape_entity_path_part(n) for n in model.independent_names]
        W = model.total_mass * float(np.linalg.norm(options.gravity))
        #: arrow scale, m per N (force) and m per N·m (moment): the robot's weight draws 0.5 m long.
        self.force_scale = 0.5 / W if W > 0 else 0.01
        self.moment_scale = self.force_scale

    # ----- static content ---------------------------------------------------------------------
    def log_static(self) -> None:
        """The robot's geometry (URDF visuals, or generated lines) and the wrench arrows' frames."""
        rr = self._rr
        model = self.model
        tree = None
        if self.robot_path.suffix.lower() == ".urdf":
            from rerun.urdf import UrdfTree
            try:
                tree = UrdfTree.from_file_path(str(self.robot_path))
            except Exception as error:  # rerun's parser is stricter than ours
                self.warn(f"{self.robot_path}: rerun cannot load this URDF ({first_line(error)}); the recording "
                          "draws simple link geometry from the model instead of the URDF visuals")
        if tree is not None:
            for warning in missing_meshes(self.robot_path):
                self.warn(warning)
            self.rec.log_file_from_path(str(self.robot_path), static=True)
            self.geometry = "urdf"
            self._urdf_joints = []
            for name in model.joint_names:
                joint = tree.get_joint_by_name(name)
                if joint is None:
                    self.warn(f"{self.robot_path}: joint '{name}' is not in rerun's reading of the URDF; "
                              "it does not move in the recording")
                self._urdf_joints.append(joint)
        else:
            self._log_generated_geometry()
            self.geometry = "generated"
        if model.floating:  # the base wrench arrows, in the base frame
            for kind, color in WRENCH_COLORS.items():
                self.rec.log(f"/wrenches/floating_base/{kind}", rr.CoordinateFrame(model.base_link),
                             rr.Arrows3D.from_fields(colors=[color]), static=True)
        if self.wrenches:
            for i, entity in zip(model.independent, self._independent_entities):
                frame = model.link_names[i]
                for kind, color in WRENCH_COLORS.items():
                    self.rec.log(f"/wrenches/{entity}/{kind}", rr.CoordinateFrame(frame),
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
        for _, f in fixed:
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

    # ----- over time ------------------------------------------------------------------------------
    def log_poses(self, chunk: TorqueChunk, rows: np.ndarray) -> None:
        """The robot's pose (and wrench arrows) at the samples ``rows`` of a result chunk."""
        rr = self._rr
        model = self.model
        trajectory = chunk.trajectory
        t = trajectory.time[rows]
        q_full = expand_mimic(model, trajectory.position[rows])
        index = time_index(rr, t)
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
        if model.floating:
            self._log_base(chunk, rows, index)
        if self.wrenches:
            self._log_wrenches(chunk, rows, index)

    def _log_base(self, chunk: TorqueChunk, rows: np.ndarray, index: list) -> None:
        """A floating base: the base link's pose in the world (``/transforms/floating_base``, parent frame
        ``world``), so the robot moves through space, and the base wrench as arrows in the base frame
        (``/wrenches/floating_base/force|moment``)."""
        rr = self._rr
        trajectory = chunk.trajectory
        if trajectory.base_orientation is None or trajectory.base_position is None:
            return
        quaternion = trajectory.base_orientation[rows]
        self.rec.send_columns(
            "/transforms/floating_base", indexes=index,
            columns=rr.Transform3D.columns(translation=trajectory.base_position[rows],
                                           quaternion=quaternion, parent_frame=["world"] * rows.size,
                                           child_frame=[self.model.base_link] * rows.size))
        result = chunk.result
        if result.base_force is None or result.base_moment is None:
            return
        zeros = np.zeros((rows.size, 3))
        for kind, values, scale in (("force", result.base_force, self.force_scale),
                                    ("moment", result.base_moment, self.moment_scale)):
            self.rec.send_columns(f"/wrenches/floating_base/{kind}", indexes=index,
                                  columns=rr.Arrows3D.columns(vectors=values[rows] * scale, origins=zeros))

    def _log_wrenches(self, chunk: TorqueChunk, rows: np.ndarray, index: list) -> None:
        rr = self._rr
        trajectory = chunk.trajectory
        result = chunk.result
        if result.joint_force is not None and result.joint_moment is not None:
            force, moment = result.joint_force[rows], result.joint_moment[rows]
        else:  # the run did not ask for wrenches: compute them at the drawn samples only
            velocity, acceleration = trajectory.velocity, trajectory.acceleration
            assert velocity is not None and acceleration is not None  # a result chunk has its derivatives
            base = None
            if self.model.floating:  # the base's motion at the drawn samples
                from ..pipeline import base_motion

                base = base_motion(_rows_of(trajectory, rows))
            loads = list(self.options.external_wrenches) + [
                ExternalWrench(link, v[rows, :3], v[rows, 3:]) for link, v in trajectory.loads.items()]
            extra = inverse_dynamics(self.model, trajectory.position[rows], velocity[rows], acceleration[rows],
                                     gravity=self.options.gravity, external_wrenches=loads,
                                     friction=False, wrenches=True, base=base)
            force, moment = extra.joint_force, extra.joint_moment
        zeros = np.zeros((rows.size, 3))
        for k, joint in enumerate(self._independent_entities):
            for kind, values, scale in (("force", force, self.force_scale),
                                        ("moment", moment, self.moment_scale)):
                self.rec.send_columns(
                    f"/wrenches/{joint}/{kind}", indexes=index,
                    columns=rr.Arrows3D.columns(vectors=values[:, k] * scale, origins=zeros))


def _rows_of(trajectory, rows: np.ndarray):
    """The samples ``rows`` of a trajectory's floating-base series (what :func:`base_motion` reads)."""
    from ..trajectory import BASE_FIELDS

    return trajectory.replace(**{name: None if getattr(trajectory, name) is None else getattr(trajectory, name)[rows]
                                 for name in BASE_FIELDS})
