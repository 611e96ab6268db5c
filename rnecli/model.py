"""The robot model: an immutable fixed-base kinematic tree of rigid bodies, as plain numpy arrays.

No I/O and no dynamics here. Loaders (:mod:`rnecli.loaders`) describe a robot as links and joints
(:class:`LinkSpec`, :class:`JointSpec`, any joint type including fixed) and call :func:`build_model`,
which merges fixed joints and returns a :class:`RobotModel`. What a joint type means — its motion, its
units — is its kind's entry in :mod:`rnecli.joints`.

Conventions (SI units, radians):

* Body ``i`` is the rigid body moved by moving joint ``i`` (its child link plus every link attached
  to it through fixed joints). Body frame ``i`` is the child link's frame: it sits on the joint axis
  at the joint origin and moves with the joint.
* The pose of body ``i`` in its parent body ``parent[i]`` (``-1`` is the fixed base) is
  ``placement(q_i) = (joint_rotation[i], joint_translation[i]) · motion(q_i)`` with
  ``motion = rotation by q_i about axis[i]`` (revolute) or ``translation by q_i·axis[i]`` (prismatic):
  :meth:`rnecli.joints.JointKind.placement` of ``kinds[i]``.
  ``joint_rotation[i]`` has the joint frame's axes as columns, in parent-body coordinates;
  ``joint_translation[i]`` is the joint origin in parent-body coordinates (m).
* Inertial data of body ``i`` is in body frame ``i``: ``com`` (m), ``inertia`` about the CoM (kg·m²).
* Joint arrays are indexed in the robot file's actuated-joint order; ``forward_order`` is a
  parent-before-child ordering of the same indices for the recursions.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping, Sequence

import numpy as np

from . import joints
from .errors import InputError, UnsupportedModelError

#: URDF joint types rnecli moves (from the registry :data:`rnecli.joints.KINDS`). ``continuous`` is a
#: revolute joint without position limits.
MOVING_KINDS = joints.MOVING_TYPES
UNSUPPORTED_KINDS = joints.UNSUPPORTED_TYPES


@dataclass(frozen=True)
class Frame:
    """A link frame rigidly attached to a body: ``body`` (-1 = base), and its pose in that body frame."""

    body: int
    rotation: np.ndarray  # (3, 3): the link frame's axes as columns, in body coordinates
    translation: np.ndarray  # (3,) m, the link frame's origin in body coordinates


@dataclass(frozen=True)
class RobotModel:
    """A fixed-base kinematic tree with ``n`` moving joints (see the module docstring for frames)."""

    name: str
    base_link: str
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]  # the URDF type of each joint: "revolute" | "continuous" | "prismatic"
    link_names: tuple[str, ...]  # child link of each moving joint (the body's own frame)
    parent: np.ndarray  # (n,) int, parent body index, -1 = base
    joint_rotation: np.ndarray  # (n, 3, 3)
    joint_translation: np.ndarray  # (n, 3) m
    axis: np.ndarray  # (n, 3) unit vector in the joint frame
    mass: np.ndarray  # (n,) kg
    com: np.ndarray  # (n, 3) m, in body frame
    inertia: np.ndarray  # (n, 3, 3) kg·m² about the CoM, body frame
    damping: np.ndarray  # (n,) viscous b_i: N·m·s/rad or N·s/m
    friction: np.ndarray  # (n,) Coulomb: N·m or N
    armature: np.ndarray  # (n,) reflected rotor inertia: kg·m² or kg
    lower: np.ndarray  # (n,) position limit, rad or m (-inf if none)
    upper: np.ndarray  # (n,) position limit, rad or m (+inf if none)
    velocity_limit: np.ndarray  # (n,) rad/s or m/s (inf if none)
    effort_limit: np.ndarray  # (n,) N·m or N (inf if none)
    mimic_master: np.ndarray  # (n,) int, index of the master joint, -1 = independent
    mimic_multiplier: np.ndarray  # (n,)
    mimic_offset: np.ndarray  # (n,) rad or m
    frames: Mapping[str, Frame]  # every link of the description, by name
    base_mass: float = 0.0  # kg, links fixed to the base (they never move unless ``floating``)
    warnings: tuple[str, ...] = ()
    source: str | None = None  # the file this came from, for messages
    acceleration_limit: np.ndarray | None = None  # (n,) rad/s² or m/s² (inf if none)
    forward_order: tuple[int, ...] = field(default=())
    #: True: the base (``base_link`` and the links fixed to it) is a free body whose motion is given,
    #: joined to the world by a :data:`rnecli.joints.FREE_FLYER` joint (docs/method.md, "A floating base")
    floating: bool = False
    base_com: np.ndarray | None = None  # (3,) m, CoM of the links fixed to the base, base frame
    base_inertia: np.ndarray | None = None  # (3, 3) kg·m² about ``base_com``, base frame

    def __post_init__(self):
        n = len(self.joint_names)
        for name, shape in (("base_com", (3,)), ("base_inertia", (3, 3))):
            value = np.zeros(shape) if getattr(self, name) is None else np.array(getattr(self, name), float)
            if value.shape != shape:
                raise ValueError(f"RobotModel.{name}: expected shape {shape}, got {value.shape}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if not self.forward_order:
            object.__setattr__(self, "forward_order", _topological_order(np.asarray(self.parent)))
        if self.acceleration_limit is None:
            object.__setattr__(self, "acceleration_limit", np.full(n, np.inf))
        shapes = {
            "parent": (n,), "joint_rotation": (n, 3, 3), "joint_translation": (n, 3), "axis": (n, 3),
            "mass": (n,), "com": (n, 3), "inertia": (n, 3, 3), "damping": (n,), "friction": (n,),
            "armature": (n,), "lower": (n,), "upper": (n,), "velocity_limit": (n,),
            "effort_limit": (n,), "mimic_master": (n,), "mimic_multiplier": (n,),
            "mimic_offset": (n,), "acceleration_limit": (n,),
        }
        for name, shape in shapes.items():
            dtype = np.intp if name in ("parent", "mimic_master") else np.float64
            array = np.array(getattr(self, name), dtype=dtype)
            if array.shape != shape:
                raise ValueError(f"RobotModel.{name}: expected shape {shape}, got {array.shape}")
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if len(self.joint_kinds) != n or len(self.link_names) != n:
            raise ValueError("RobotModel: joint_kinds and link_names need one entry per joint")
        object.__setattr__(self, "frames", MappingProxyType(dict(self.frames)))

    # ----- derived views -------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Number of moving joints, mimic joints included."""
        return len(self.joint_names)

    @property
    def kinds(self) -> tuple[joints.JointKind, ...]:
        """Each joint's kind (:mod:`rnecli.joints`): its motion, and how the dynamics treats it."""
        return tuple(joints.of_type(k) for k in self.joint_kinds)

    @property
    def is_prismatic(self) -> np.ndarray:
        """(n,) bool: the joint's coordinate is a length (m; its generalised force in N), else an angle."""
        return np.array([kind.linear for kind in self.kinds], dtype=bool)

    @property
    def independent(self) -> np.ndarray:
        """Indices of the independent (non-mimic) joints, in model order: the trajectory's joints."""
        return np.flatnonzero(self.mimic_master < 0)

    @property
    def independent_names(self) -> tuple[str, ...]:
        return tuple(self.joint_names[i] for i in self.independent)

    @property
    def dof(self) -> int:
        """Degrees of freedom: the number of independent joints."""
        return int(self.independent.size)

    @property
    def total_mass(self) -> float:
        """kg, every link including those fixed to the base."""
        return float(self.mass.sum() + self.base_mass)

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise InputError(self.source, f"joint '{name}'", "no such moving joint in the model "
                             f"(joints: {', '.join(self.joint_names)})") from None

    def frame(self, link: str) -> Frame:
        try:
            return self.frames[link]
        except KeyError:
            raise InputError(self.source, f"link '{link}'", "no such link in the model "
                             f"(links: {', '.join(self.frames)})") from None

    def with_floating_base(self) -> "RobotModel":
        """The same robot with its base link free (6 DOF, motion given by the trajectory)."""
        return self if self.floating else dataclasses.replace(self, floating=True)

    def replace(self, **changes) -> "RobotModel":
        """A copy with some fields changed (the model itself is immutable)."""
        return dataclasses.replace(self, **changes)


def _topological_order(parent: np.ndarray) -> tuple[int, ...]:
    """Joint indices ordered parent before child, stable with respect to index order."""
    # Depths by memoised upward walks, iteratively: a 1000-joint chain must not recurse (nor cost n²).
    n = parent.size
    depth = np.full(n, -1, dtype=int)
    for i in range(n):
        path = []
        j = i
        while j >= 0 and depth[j] < 0:
            path.append(j)
            if len(path) > n:
                raise ValueError("RobotModel.parent has a cycle")
            j = int(parent[j])
        d = -1 if j < 0 else int(depth[j])
        for k in reversed(path):
            d += 1
            depth[k] = d
    return tuple(int(i) for i in np.argsort(depth, kind="stable"))


# ----- building a model from a link/joint description ------------------------------------------


@dataclass
class LinkSpec:
    """A link as a robot file states it; inertial data in the link's own frame."""

    name: str
    mass: float = 0.0  # kg
    com: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)  # m
    inertia: np.ndarray | None = None  # (3, 3) kg·m² about the CoM, link axes (None = zero)
    inertia_rotation: np.ndarray | None = None  # (3, 3) axes of the inertial frame in the link frame


@dataclass
class JointSpec:
    """A joint as a robot file states it. ``origin_rotation``/``origin_translation``: the child link
    frame (at q = 0) in the parent link frame."""

    name: str
    kind: str  # a URDF type: revolute | continuous | prismatic | fixed (| floating | planar: rejected)
    parent: str
    child: str
    origin_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    origin_translation: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)
    axis: Sequence[float] | np.ndarray = (1.0, 0.0, 0.0)
    damping: float = 0.0
    friction: float = 0.0
    armature: float = 0.0
    lower: float = -np.inf
    upper: float = np.inf
    velocity: float = np.inf
    effort: float = np.inf
    acceleration: float = np.inf  # rad/s² or m/s²: from DH/params files only (URDF has none)
    mimic: tuple[str, float, float] | None = None  # (master joint name, multiplier, offset)


def _spatial_inertia_in(rotation, translation, mass, com, inertia_com):
    """Express a link's (mass, CoM, inertia about CoM) in another frame (R, p): CoM' = R c + p, I' = R I Rᵀ."""
    return mass, rotation @ np.asarray(com, float) + translation, rotation @ inertia_com @ rotation.T


def combine_inertias(parts):
    """Combine rigid bodies (mass, com, inertia about own CoM), all in one frame, into one body.

    Parallel-axis theorem: I_about_C = Σ I_k + m_k (|d_k|² 1 − d_k d_kᵀ), d_k = c_k − C.
    """
    total = sum(m for m, _, _ in parts)
    if total <= 0.0:
        return 0.0, np.zeros(3), sum((inertia for _, _, inertia in parts), np.zeros((3, 3)))
    center = sum(m * np.asarray(c) for m, c, _ in parts) / total
    inertia = np.zeros((3, 3))
    for m, c, inertia_k in parts:
        d = np.asarray(c) - center
        inertia += inertia_k + m * (d @ d * np.eye(3) - np.outer(d, d))
    return total, center, inertia


def inertia_warnings(name: str, mass: float, inertia: np.ndarray) -> list[str]:
    """Physical-consistency warnings for one link's inertial data."""
    out = []
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-12 * max(1.0, np.abs(inertia).max())):
        out.append(f"link '{name}': inertia tensor is not symmetric")
    if mass < 0.0:
        # Merged into a heavier body it would hide behind a positive total: say so per link.
        out.append(f"link '{name}': negative mass {mass:g} kg")
    if mass <= 0.0:
        return out
    eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    scale = max(eig.max(), 1e-300)
    if eig.min() <= 0.0:
        out.append(f"link '{name}': inertia tensor is not positive definite "
                   f"(principal moments {', '.join(f'{e:.6g}' for e in eig)} kg·m²)")
    elif any(eig[i] + eig[j] < eig[k] * (1 - 1e-9) - 1e-12 * scale
             for i, j, k in ((0, 1, 2), (0, 2, 1), (1, 2, 0))):
        out.append(f"link '{name}': principal moments {', '.join(f'{e:.6g}' for e in eig)} kg·m² "
                   "violate the triangle inequality (no real body has them)")
    return out


@dataclass
class RobotDescription:
    """A robot as its file states it: links and joints (fixed ones included), before merging.
    Parameter overrides and payloads (:mod:`rnecli.loaders.params`) edit this, not the model."""

    name: str
    links: list[LinkSpec]
    joints: list[JointSpec]
    source: str | None = None


def build_model(description: RobotDescription) -> RobotModel:
    """Merge fixed joints and build a :class:`RobotModel` from a link/joint description.

    Moving joints keep the order of ``joints``. Each link fixed to a moving body has its inertia
    lumped into that body (parallel-axis theorem) and its frame kept in ``RobotModel.frames``.
    Raises :class:`InputError` on a description that is not a single fixed-base tree.
    """
    source = description.source
    description, floating = _free_base(description)
    child_joint, base = _check_tree(description)
    moving = [j for j in description.joints if j.kind in MOVING_KINDS]
    index_of = {j.name: i for i, j in enumerate(moving)}
    warnings: list[str] = []
    frames = _link_frames(description, child_joint, base, index_of)
    parent, joint_rotation, joint_translation, axis = _joint_placements(moving, frames, warnings, description.source)
    mass, com, inertia, base_mass, base_com, base_inertia = _merged_inertias(description.links, moving, frames,
                                                                             warnings)
    mimic_master, mimic_multiplier, mimic_offset = _mimic_map(moving, index_of, source)
    _limit_warnings(moving, warnings)
    check_physical_ranges(moving, warnings, source)
    lower, upper = _position_limits(moving)
    return RobotModel(
        name=description.name, base_link=base, source=source,
        joint_names=tuple(j.name for j in moving), joint_kinds=tuple(j.kind for j in moving),
        link_names=tuple(j.child for j in moving), parent=parent,
        joint_rotation=joint_rotation, joint_translation=joint_translation, axis=axis,
        mass=mass, com=com, inertia=inertia,
        damping=_column(moving, "damping"), friction=_column(moving, "friction"),
        armature=_column(moving, "armature"), lower=lower, upper=upper,
        velocity_limit=_column(moving, "velocity"), effort_limit=_column(moving, "effort"),
        acceleration_limit=_column(moving, "acceleration"),
        mimic_master=mimic_master, mimic_multiplier=mimic_multiplier, mimic_offset=mimic_offset,
        frames=frames, base_mass=base_mass, warnings=tuple(warnings),
        floating=floating, base_com=base_com, base_inertia=base_inertia,
    )


def _free_base(description: RobotDescription) -> tuple[RobotDescription, bool]:
    """A URDF ``floating`` joint from the root (world) link frees its child: the description without
    the world link and that joint, and True. Elsewhere a floating joint is an error (a tree joint of
    six coordinates inside the robot is not modelled)."""
    floating = [j for j in description.joints if j.kind == "floating"]
    if not floating:
        return description, False
    source = description.source
    children = {j.child for j in description.joints}
    roots = [link.name for link in description.links if link.name not in children]
    joint = floating[0]
    if len(floating) > 1 or len(roots) != 1 or joint.parent != roots[0]:
        raise UnsupportedModelError(source, f"joint '{joint.name}'",
                                    "a floating joint is supported only from the root (world) link to "
                                    "the robot's base, once (make the others fixed or remove them)")
    others = [j.name for j in description.joints if j.parent == roots[0] and j is not joint]
    if others:
        raise UnsupportedModelError(source, f"link '{roots[0]}'",
                                    f"the world link of floating joint '{joint.name}' also carries joint(s) "
                                    f"{', '.join(repr(o) for o in others)}: only the robot may hang from it")
    links = [link for link in description.links if link.name != roots[0]]
    kept = [j for j in description.joints if j is not joint]
    return dataclasses.replace(description, links=links, joints=kept), True


def _column(moving: list[JointSpec], name: str) -> np.ndarray:
    """(n,) float: the joint attribute ``name`` of each moving joint."""
    return np.array([getattr(j, name) for j in moving], float)


def _check_tree(description: RobotDescription) -> tuple[dict[str, JointSpec], str]:
    """Names defined once, joint types known, links defined, each link the child of at most one joint,
    one root. Returns the joint of each child link, and the root (base) link."""
    source = description.source
    link_by_name: dict[str, LinkSpec] = {}
    for link in description.links:
        if link.name in link_by_name:
            raise InputError(source, f"link '{link.name}'", "defined twice")
        link_by_name[link.name] = link
    names = set()
    child_joint: dict[str, JointSpec] = {}
    for joint in description.joints:
        if joint.name in names:
            raise InputError(source, f"joint '{joint.name}'", "defined twice")
        names.add(joint.name)
        if joint.kind in UNSUPPORTED_KINDS:
            raise UnsupportedModelError(source, f"joint '{joint.name}'",
                                        f"{joint.kind} joints are not supported yet (make the joint fixed "
                                        "or remove it; a floating joint is supported from the root link only)")
        if joint.kind not in MOVING_KINDS + ("fixed",):
            raise InputError(source, f"joint '{joint.name}'", f"unknown joint type '{joint.kind}' "
                             f"(expected {', '.join(MOVING_KINDS)} or fixed)")
        for role, link_name in (("parent", joint.parent), ("child", joint.child)):
            if link_name not in link_by_name:
                raise InputError(source, f"joint '{joint.name}'", f"{role} link '{link_name}' is not defined")
        if joint.child in child_joint:
            raise InputError(source, f"link '{joint.child}'",
                             f"is the child of two joints ('{child_joint[joint.child].name}' and "
                             f"'{joint.name}'): not a tree")
        child_joint[joint.child] = joint
    roots = [link.name for link in description.links if link.name not in child_joint]
    if len(roots) != 1:
        raise InputError(source, "links", f"expected exactly one root link, found {len(roots)}"
                         + (f" ({', '.join(roots)})" if roots else " (the joints form a cycle)"))
    return child_joint, roots[0]


def _link_frames(description: RobotDescription, child_joint: dict[str, JointSpec], base: str,
                 index_of: dict[str, int]) -> dict[str, Frame]:
    """Each link's body and pose in that body's frame, found by walking up through fixed joints: a
    moving joint's child is its body's own frame; a fixed joint composes its origin onto its parent's."""
    source = description.source
    placement: dict[str, Frame] = {base: Frame(-1, np.eye(3), np.zeros(3))}

    def frame_of(link_name: str) -> Frame:
        # Iterative: walk up through fixed joints to a placed link, then place the links on the way
        # down (1500 fixed joints listed child-first would exceed Python's recursion limit).
        chain: list[tuple[str, JointSpec]] = []
        while link_name not in placement:
            if len(chain) > len(description.joints):
                raise InputError(source, f"link '{link_name}'", "the joints form a cycle")
            joint = child_joint[link_name]
            chain.append((link_name, joint))
            if joint.kind != "fixed":
                break
            link_name = joint.parent
        for name, joint in reversed(chain):
            if joint.kind != "fixed":
                frame = Frame(index_of[joint.name], np.eye(3), np.zeros(3))
            else:
                up = placement[joint.parent]
                rotation = up.rotation @ np.asarray(joint.origin_rotation, float)
                translation = up.rotation @ np.asarray(joint.origin_translation, float) + up.translation
                frame = Frame(up.body, rotation, translation)
            placement[name] = frame
        return placement[chain[0][0]] if chain else placement[link_name]

    for link in description.links:
        frame_of(link.name)
    return placement


def _joint_placements(moving: list[JointSpec], frames: dict[str, Frame], warnings: list[str], source=None):
    """Each moving joint's parent body, joint frame in that body (origins composed through the fixed
    joints above it) and unit axis; a zero-length axis is an error (:class:`InputError`)."""
    n = len(moving)
    parent = np.full(n, -1, dtype=np.intp)
    joint_rotation = np.zeros((n, 3, 3))
    joint_translation = np.zeros((n, 3))
    axis = np.zeros((n, 3))
    for i, joint in enumerate(moving):
        up = frames[joint.parent]
        parent[i] = up.body
        joint_rotation[i] = up.rotation @ np.asarray(joint.origin_rotation, float)
        joint_translation[i] = up.rotation @ np.asarray(joint.origin_translation, float) + up.translation
        a = np.asarray(joint.axis, float)
        norm = np.linalg.norm(a)
        if not np.isfinite(norm) or norm < 1e-12:
            # Not a warning: the joint's frame (axis along z) is undefined, so every torque of the
            # model would be NaN. One finiteness rule: a model that can only give NaN is refused.
            raise InputError(source, f"joint '{joint.name}'",
                             f"zero-length axis {tuple(float(v) for v in a)}: the joint moves nothing and its "
                             "torque is undefined (expected a non-zero axis, or make the joint fixed)")
        else:
            axis[i] = a / norm
    return parent, joint_rotation, joint_translation, axis


def _merged_inertias(links: list[LinkSpec], moving: list[JointSpec], frames: dict[str, Frame],
                     warnings: list[str]):
    """Each body's mass, CoM and inertia about the CoM (body frame): its links' inertial data combined
    by the parallel-axis theorem; links on the base add to ``base_mass`` only. Every link's data is
    checked (:func:`inertia_warnings`) and a body without positive mass is warned about."""
    n = len(moving)
    parts: list[list] = [[] for _ in range(n)]
    base_parts: list = []
    base_mass = 0.0
    for link in links:
        frame = frames[link.name]
        inertia = np.zeros((3, 3)) if link.inertia is None else np.asarray(link.inertia, float)
        if link.inertia_rotation is not None:
            inertia = link.inertia_rotation @ inertia @ link.inertia_rotation.T
        if link.mass != 0.0 or np.any(inertia != 0.0):
            warnings.extend(inertia_warnings(link.name, link.mass, inertia))
        if frame.body < 0:
            base_mass += link.mass
            base_parts.append(_spatial_inertia_in(frame.rotation, frame.translation, link.mass, link.com, inertia))
            continue
        parts[frame.body].append(_spatial_inertia_in(frame.rotation, frame.translation,
                                                     link.mass, link.com, inertia))
    mass = np.zeros(n)
    com = np.zeros((n, 3))
    inertia = np.zeros((n, 3, 3))
    for i in range(n):
        mass[i], com[i], inertia[i] = combine_inertias(parts[i]) if parts[i] else (0.0, np.zeros(3), np.zeros((3, 3)))
        if mass[i] <= 0.0:
            merged = [link.name for link in links if frames[link.name].body == i and link.name != moving[i].child]
            also = f", with fixed link(s) {', '.join(repr(m) for m in merged)} merged in" if merged else ""
            warnings.append(f"joint '{moving[i].name}': the body it moves (link '{moving[i].child}'{also}) "
                            "has no positive mass")
    # The base's inertial data matters only when it floats (a fixed base carries its own weight).
    _, base_com, base_inertia = combine_inertias(base_parts) if base_parts else (0.0, np.zeros(3), np.zeros((3, 3)))
    return mass, com, inertia, base_mass, base_com, base_inertia


def _mimic_map(moving: list[JointSpec], index_of: dict[str, int], source: str | None):
    """Each mimic joint's independent master (chains of mimics resolved to the joint at their end),
    multiplier and offset, q_m = k·q_master + offset; master −1, k = 1, offset 0 for the others."""
    n = len(moving)
    mimic_master = np.full(n, -1, dtype=np.intp)
    mimic_multiplier = np.ones(n)
    mimic_offset = np.zeros(n)
    for i, joint in enumerate(moving):
        if joint.mimic is None:
            continue
        master, multiplier, offset = joint.mimic
        seen = {joint.name}
        while True:
            if master not in index_of:
                raise InputError(source, f"joint '{joint.name}'",
                                 f"mimics '{master}', which is not a moving joint")
            if master in seen:
                raise InputError(source, f"joint '{joint.name}'", "mimic joints form a cycle")
            seen.add(master)
            spec = moving[index_of[master]]
            if spec.mimic is None:
                break
            master, m2, o2 = spec.mimic
            multiplier, offset = multiplier * m2, multiplier * o2 + offset
        mimic_master[i] = index_of[master]
        mimic_multiplier[i] = multiplier
        mimic_offset[i] = offset
    return mimic_master, mimic_multiplier, mimic_offset


def _limit_warnings(moving: list[JointSpec], warnings: list[str]) -> None:
    """A zero effort or velocity limit: every motion would exceed it (a file's placeholder, usually)."""
    for joint in moving:
        for what, value in (("effort", joint.effort), ("velocity", joint.velocity)):
            if value == 0.0:
                warnings.append(f"joint '{joint.name}': {what} limit is 0 (every motion exceeds it)")


def check_physical_ranges(moving: list[JointSpec], warnings: list[str], source=None) -> None:
    """Values outside their physical range. A negative effort, velocity or acceleration limit makes
    every check against it meaningless (|τ| ≤ −5 never holds, yet a percentage of it reads 0): an
    error. Lower > upper, negative damping, friction or armature give a model that computes but
    is not physical (negative friction adds energy): a model warning, shown by ``info`` and every run."""
    for joint in moving:
        for what in ("effort", "velocity", "acceleration"):
            value = getattr(joint, what)
            if value < 0:
                raise InputError(source, f"joint '{joint.name}'",
                                 f"negative {what} limit {value:g} (expected a limit ≥ 0, or none)")
        if joint.lower > joint.upper and not joints.is_unlimited(joint.kind):
            warnings.append(f"joint '{joint.name}': lower position limit {joint.lower:g} is above the upper "
                            f"limit {joint.upper:g} (every position is outside them)")
        for what in ("damping", "friction", "armature"):
            value = getattr(joint, what)
            if value < 0:
                warnings.append(f"joint '{joint.name}': negative {what} {value:g} (a physical value is ≥ 0)")


def _position_limits(moving: list[JointSpec]):
    """Lower and upper position limits; none (±inf) for a type without them (``continuous``)."""
    lower = np.array([-np.inf if joints.is_unlimited(j.kind) else j.lower for j in moving], float)
    upper = np.array([np.inf if joints.is_unlimited(j.kind) else j.upper for j in moving], float)
    return lower, upper
