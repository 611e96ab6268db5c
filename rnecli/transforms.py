"""Link poses as a TF tree: what an MCAP result publishes on ``/tf`` and ``/tf_static``.

The tree is the robot description's own: one transform per URDF joint, from its parent link's
frame to its child link's frame (``robot_state_publisher``'s tree), so that a viewer loading the
URDF from ``/robot_description`` finds every link it draws. Moving joints' transforms change with
q (``/tf``); fixed joints' are constant (``/tf_static``). A DH robot has no URDF: its tree is the
model's own (each body's frame in its parent body's frame; ``link0`` is the base).

The poses are rnecli's forward kinematics (:func:`rnecli.dynamics.joint_transforms`, the
placements that :func:`rnecli.dynamics.body_poses` composes), re-expressed between link frames:
a link L sits in its body's frame at the constant pose F_L (identity for the body's own link,
the composed fixed-joint origins for a merged link, :class:`rnecli.model.Frame`), so the
transform from parent link P to child link C is

    T_P→C = F_P⁻¹ · J_i(q_i)   (C the child of moving joint i, J_i its placement in the parent body)
    T_P→C = F_P⁻¹ · F_C        (a fixed joint: P and C on the same body)

and composing them from the base gives the world pose body_poses gives. Units: m; rotations as
unit quaternions (x, y, z, w); times as the trajectory's (s), ``/tf`` at most ``max_rate`` per s.

A floating base (``model.floating``) adds one moving transform before the joints': the base link's
pose in the world frame, from the trajectory's ``base/position`` and ``base/orientation`` (the pose
of the base axes in gravity's frame, the same numbers), so that a viewer shows the robot moving
through space. The world frame is named ``world_frame`` (``--world-frame``, or the frame the input's
base topic gives the pose in, see :func:`rnecli.run.run_torques`), else the parent link of the
URDF's own ``floating`` joint (a viewer then finds that link too), else :data:`WORLD_FRAME`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .defaults import TF_MAX_RATE
from .dynamics import expand_mimic, joint_transforms
from .model import RobotModel

if TYPE_CHECKING:
    from .io.tf import TfTree

#: The parent frame of a floating base's /tf transform when neither --world-frame nor the URDF names one.
WORLD_FRAME = "world"


def robot_description(robot_path) -> str | None:
    """The URDF text of a robot file, for ``/robot_description`` (None for other descriptions)."""
    if robot_path is None or Path(str(robot_path)).suffix.lower() != ".urdf":
        return None
    # The text as it is, byte for byte (no newline translation): what a viewer loads is the user's file.
    return Path(str(robot_path)).read_bytes().decode("utf-8")


def urdf_parents(text: str) -> dict[str, str]:
    """Each child link's parent link, from the URDF's ``<joint>`` elements (the text was already
    checked by the loader; anything unreadable gives an empty map, i.e. the model's own tree)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return {}
    out = {}
    for joint in root.iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None and parent.get("link") and child.get("link"):
            out[str(child.get("link"))] = str(parent.get("link"))
    return out


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w), w ≥ 0, of rotation matrices (..., 3, 3), vectorised.

    Shepperd's method: of 4w², 4x², 4y², 4z² (each 1 ± the diagonal entries) take the largest, the
    best-conditioned square root, and get the other three from the off-diagonal sums and
    differences divided by it; so no division is by a small number for any rotation."""
    R = np.asarray(R, float)
    r00, r11, r22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    squares = np.stack([1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22, 1 + r00 + r11 + r22], -1)
    k = np.argmax(squares, axis=-1)
    # The largest of |x|, |y|, |z|, |w| (≥ 1/2: the four squares sum to 4).
    big = 0.5 * np.sqrt(np.maximum(np.take_along_axis(squares, k[..., None], -1)[..., 0], 0.0))
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s01, s02, s12 = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1]
    # 4·(big component)·(each component), per choice k of the big one (x, y, z, w largest): each
    # component picked element-wise from its four candidates (np.choose copies, no arithmetic),
    # instead of stacking the whole (..., 4, 4) table and taking a row of it: the same numbers, with
    # a fifth of the memory traffic (the /tf of every sample of a long log goes through here).
    squared = 4 * big**2
    chosen = np.stack([np.choose(k, (squared, s01, s02, d21)), np.choose(k, (s01, squared, s12, d02)),
                       np.choose(k, (s02, s12, squared, d10)), np.choose(k, (d21, d02, d10, squared))], -1)
    q = chosen / (4 * big)[..., None]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (x, y, z, w) (..., 4)."""
    x, y, z, w = np.moveaxis(np.asarray(q, float), -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


class LinkTree:
    """The TF tree of a model (module doc): which link pairs each transform joins, the constant
    ones' values, and the moving ones' values along a trajectory."""

    def __init__(self, model: RobotModel, description: str | None = None, *, max_rate: float = TF_MAX_RATE,
                 world_frame: str | None = None):
        if not (max_rate > 0 and np.isfinite(max_rate)):
            raise ValueError(f"LinkTree: max_rate must be a positive number of Hz, got {max_rate}")
        self.model = model
        self.description = description
        self.max_rate = float(max_rate)
        body_link = {-1: model.base_link, **{i: name for i, name in enumerate(model.link_names)}}
        parents = urdf_parents(description) if description else {}
        own = set(model.link_names)

        def parent_of(link: str) -> str:
            # The URDF's parent link when it lies on the expected body; else the body's own link.
            frame = model.frames[link]
            body = model.parent[model.link_names.index(link)] if link in own else frame.body
            parent = parents.get(link)
            if parent is None or parent not in model.frames or model.frames[parent].body != body:
                parent = body_link[int(body)]
            return parent

        self.moving = [(parent_of(link), link) for link in model.link_names]
        self._body_links = set(body_link.values())
        self.fixed = [(parent_of(link), link) for link in model.frames if link != model.base_link and link not in own]
        #: A floating base's transform, (world frame, base link), or None (module doc).
        self.base_edge: tuple[str, str] | None = None
        if model.floating:
            world = world_frame or parents.get(model.base_link) or WORLD_FRAME
            if world in model.frames:
                raise ValueError(f"LinkTree: the world frame '{world}' is a link of the robot")
            self.base_edge = (world, model.base_link)

    def _inverse_parent(self, parent: str):
        frame = self.model.frames[parent]
        return frame.rotation.T, -frame.rotation.T @ frame.translation

    def static_values(self) -> np.ndarray:
        """(F, 7): translation (m) and quaternion (x, y, z, w) of each fixed joint's transform."""
        out = np.empty((len(self.fixed), 7))
        for k, (parent, child) in enumerate(self.fixed):
            Rinv, pinv = self._inverse_parent(parent)
            frame = self.model.frames[child]
            out[k, :3] = Rinv @ frame.translation + pinv
            out[k, 3:] = rotation_to_quaternion(Rinv @ frame.rotation)
        return out

    def moving_transforms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (T, n, 3, 3) and translations (T, n, 3) m of each moving joint's transform at
        independent-joint positions ``q`` (T, dof)."""
        rotation, translation = joint_transforms(self.model, expand_mimic(self.model, q))
        for i, (parent, _) in enumerate(self.moving):
            if parent in self._body_links:
                continue  # the parent body's own frame: F_P = identity
            Rinv, pinv = self._inverse_parent(parent)
            rotation[:, i] = Rinv @ rotation[:, i]
            translation[:, i] = translation[:, i] @ Rinv.T + pinv
        return rotation, translation

    def moving_values(self, q: np.ndarray, base_position: np.ndarray | None = None,
                      base_orientation: np.ndarray | None = None) -> np.ndarray:
        """(T, E, 7): translation (m) and quaternion (x, y, z, w) of each moving transform, in the
        order of :meth:`tf_tree`'s ``dynamic``: a floating base's first (its world ``base_position``
        (T, 3) m and ``base_orientation`` (T, 4) x y z w, required then), then each moving joint's."""
        rotation, translation = self.moving_transforms(q)
        values = np.concatenate([translation, rotation_to_quaternion(rotation)], axis=-1)
        if self.base_edge is None:
            return values
        if base_position is None or base_orientation is None:
            raise ValueError("LinkTree.moving_values: a floating base needs base_position and base_orientation")
        # (3.77): the base's pose is the trajectory's own numbers (unit quaternions, as the reader
        # normalised them), not recomputed from a rotation matrix, so it is the input's to the last bit.
        base = np.concatenate([np.asarray(base_position, float), np.asarray(base_orientation, float)], axis=-1)
        return np.concatenate([base[:, None, :], values], axis=1)

    def tf_tree(self) -> TfTree:
        """What the MCAP writer needs: the frame pairs, the static values, the URDF text."""
        from .io.tf import TfTree  # (the MCAP writer's encoding: imported only by a run that writes /tf)

        static = tuple((p, c, v) for (p, c), v in zip(self.fixed, self.static_values()))
        base = (self.base_edge,) if self.base_edge is not None else ()
        return TfTree(dynamic=base + tuple(self.moving), static=static, robot_description=self.description,
                      max_rate=self.max_rate)


class TfSampler:
    """Picks the samples that get a ``/tf`` message: the first of each 1/max_rate slot of
    trajectory time, counted from the first sample of the run, across chunks (as the Rerun
    recording's poses are picked), and computes their transforms."""

    def __init__(self, tree: LinkTree):
        self.tree = tree
        self._t0: float | None = None
        self._last_slot = -1

    def sample(self, time: np.ndarray, q: np.ndarray, base_position: np.ndarray | None = None,
               base_orientation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(rows (m,), values (m, E, 7)) for a chunk's ``time`` (T,) s and ``q`` (T, dof) (and a
        floating base's pose, (T, 3) m and (T, 4), see :meth:`LinkTree.moving_values`)."""
        time = np.asarray(time, float)
        if len(time) == 0:
            edges = len(self.tree.moving) + (self.tree.base_edge is not None)
            return np.empty(0, np.int64), np.empty((0, edges, 7))
        if self._t0 is None:
            self._t0 = float(time[0])
        # 1e-9: a sample exactly on a slot boundary (t = k/rate, up to rounding) opens that slot.
        slots = np.floor((time - self._t0) * self.tree.max_rate + 1e-9).astype(np.int64)
        first = np.concatenate([[True], slots[1:] != slots[:-1]])
        rows = np.flatnonzero(first & (slots > self._last_slot))
        if rows.size:
            self._last_slot = int(slots[rows[-1]])
        def picked(values):
            return None if values is None else np.asarray(values, float)[rows]
        return rows, self.tree.moving_values(np.asarray(q, float)[rows], picked(base_position),
                                             picked(base_orientation))


def output_tree(model: RobotModel, robot_path, output_path, enabled: bool | None = None, *,
                max_rate: float = TF_MAX_RATE, world_frame: str | None = None) -> LinkTree | None:
    """The TF tree an output gets, or None: only MCAP outputs carry one; ``enabled`` None means
    "when the robot is a URDF" (a viewer draws the robot from ``/robot_description``), True
    always (a DH robot: its frames only), False never. ``world_frame``: a floating base's parent
    frame (see the module doc)."""
    from .io import result_format

    if enabled is False or output_path is None or str(output_path) == "-" or result_format(output_path) != ".mcap":
        return None
    description = robot_description(robot_path)
    if enabled is None and description is None:
        return None
    return LinkTree(model, description, max_rate=max_rate, world_frame=world_frame)
