"""URDF loader, through yourdfpy (meshes are never loaded: the dynamics needs none).

The file is first checked strictly on its XML (ElementTree): every attribute the dynamics uses must
be a (finite) number of the right count, so a bad value is one :class:`InputError` naming the
element and attribute, e.g. ``robot.urdf: joint 'j2' <limit lower>: expected a number, got 'a'``.
yourdfpy alone is forgiving where we must not be: it falls back to a recovering parser on
malformed XML and silently makes a missing ``ixx`` 1 kg·m². Then yourdfpy parses the robot and the
values come from its objects.

Conventions, as the URDF specification states them: ``rpy`` is roll, pitch, yaw about the fixed
x, y, z axes, R = Rz(yaw)·Ry(pitch)·Rx(roll); the inertia is about the CoM, in the axes of the
``<inertial><origin>`` frame; ``<axis>`` defaults to (1, 0, 0); a link without ``<inertial>`` is
massless; a missing limit is no limit. Joint types are checked by :func:`rnecli.model.build_model`
against the registry of joint kinds (:mod:`rnecli.joints`): a new kind needs no edit here.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np

from .. import joints
from ..errors import InputError
from ..model import JointSpec, LinkSpec, RobotDescription


def _numbers(source, where, element, attribute, count, *, default=None, finite=True):
    """``count`` numbers from an attribute (space separated), or an :class:`InputError` naming it."""
    text = element.get(attribute)
    what = "a number" if count == 1 else f"{count} numbers"
    if text is None:
        if default is None:
            raise InputError(source, f"{where} <{element.tag}>", f"missing attribute '{attribute}' (expected {what})")
        return default
    finite_what = "a finite number" if count == 1 else f"{count} finite numbers"
    try:
        values = [float(p) for p in text.split()]
    except ValueError:
        values = None
    if values is None or len(values) != count:
        raise InputError(source, f"{where} <{element.tag} {attribute}>", f"expected {what}, got {text!r}")
    if any(v != v or (finite and not np.isfinite(v)) for v in values):
        raise InputError(source, f"{where} <{element.tag} {attribute}>",
                         f"expected {finite_what if finite else what}, got {text!r}")
    return values


def _number(source, where, element, attribute, default=None, *, finite=True) -> float:
    return _numbers(source, where, element, attribute, 1, default=None if default is None else [default],
                    finite=finite)[0]


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF rpy: R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(source, where, parent):
    """(rotation, translation) of a ``<origin xyz rpy>`` child of ``parent`` (identity if absent)."""
    origin = parent.find("origin")
    if origin is None:
        return np.eye(3), np.zeros(3)
    xyz = _numbers(source, where, origin, "xyz", 3, default=[0.0] * 3)
    rpy = _numbers(source, where, origin, "rpy", 3, default=[0.0] * 3)
    return rpy_matrix(*rpy), np.array(xyz)


def parse_urdf_xml(path):
    """The ``<robot>`` element of a URDF file; a malformed file is an :class:`InputError`."""
    source = str(path)
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as error:
        raise InputError(source, f"line {error.position[0]}", f"malformed XML: {error}") from None
    except OSError as error:
        raise InputError(source, None, f"cannot read: {error.strerror}") from None
    if root.tag != "robot":
        raise InputError(source, f"element <{root.tag}>", "expected a URDF <robot> root element")
    return root


def _check_link(source, element) -> None:
    """Strict checks of a ``<link>``'s inertial data (what yourdfpy would silently default)."""
    name = element.get("name")
    if not name:
        raise InputError(source, "<link>", "missing attribute 'name'")
    inertial = element.find("inertial")
    if inertial is None:
        return  # massless
    where = f"link '{name}' <inertial>"
    _origin(source, where, inertial)
    mass_element = inertial.find("mass")
    if mass_element is not None:
        _number(source, where, mass_element, "value")
    inertia_element = inertial.find("inertia")
    if inertia_element is not None:
        # The specification requires all six; a missing product of inertia is read as 0 (hand-written
        # files often omit them), a missing moment is an error (yourdfpy would make it 1 kg·m²).
        for attribute in ("ixx", "iyy", "izz"):
            _number(source, where, inertia_element, attribute)
        for attribute in ("ixy", "ixz", "iyz"):
            _number(source, where, inertia_element, attribute, 0.0)


def _check_joint(source, element) -> None:
    """Strict checks of a ``<joint>``: type, links, origin, axis, limit, dynamics, mimic."""
    name = element.get("name")
    if not name:
        raise InputError(source, "<joint>", "missing attribute 'name'")
    where = f"joint '{name}'"
    if not element.get("type"):
        raise InputError(source, where, "missing attribute 'type'")
    for role in ("parent", "child"):
        tag = element.find(role)
        if tag is None or not tag.get("link"):
            raise InputError(source, where, f"expected a <{role} link=\"...\"/> element")
    _origin(source, where, element)
    axis_element = element.find("axis")
    if axis_element is not None:
        _numbers(source, where, axis_element, "xyz", 3, default=[1.0, 0.0, 0.0])
    limit = element.find("limit")
    if limit is not None:
        for attribute in ("lower", "upper", "effort", "velocity"):
            _number(source, where, limit, attribute, np.inf, finite=False)
    dynamics = element.find("dynamics")
    if dynamics is not None:
        _number(source, where, dynamics, "damping", 0.0)
        _number(source, where, dynamics, "friction", 0.0)
    mimic_element = element.find("mimic")
    if mimic_element is not None:
        if not mimic_element.get("joint"):
            raise InputError(source, f"{where} <mimic>", "missing attribute 'joint'")
        _number(source, where, mimic_element, "multiplier", 1.0)
        _number(source, where, mimic_element, "offset", 0.0)


def _value(value, default):
    """A yourdfpy attribute (None, a float, or the attribute's text) as a float."""
    return default if value is None else float(value)


def _link_spec(link) -> LinkSpec:
    inertial = link.inertial
    if inertial is None:
        return LinkSpec(link.name)
    origin = np.eye(4) if inertial.origin is None else np.asarray(inertial.origin, float)
    inertia = np.zeros((3, 3))
    if inertial.inertia is not None:
        # yourdfpy keeps the attribute texts; an omitted product of inertia is 0 (checked above).
        inertia = np.array([[_value(v, 0.0) for v in row] for row in inertial.inertia], float)
    return LinkSpec(link.name, mass=_value(inertial.mass, 0.0), com=origin[:3, 3], inertia=inertia,
                    inertia_rotation=origin[:3, :3])


def _joint_spec(joint) -> JointSpec:
    origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, float)
    dynamics, limit = joint.dynamics, joint.limit
    limits = dict(lower=-np.inf, upper=np.inf, effort=np.inf, velocity=np.inf)
    if limit is not None:
        limits = {key: _value(getattr(limit, key), default) for key, default in limits.items()}
    if joints.is_unlimited(joint.type):  # continuous: no position limits, whatever <limit> says
        limits["lower"], limits["upper"] = -np.inf, np.inf
    mimic = None
    if joint.mimic is not None:
        mimic = (joint.mimic.joint, _value(joint.mimic.multiplier, 1.0), _value(joint.mimic.offset, 0.0))
    axis = joint.axis if joint.axis is not None else (1.0, 0.0, 0.0)
    return JointSpec(name=joint.name, kind=joint.type, parent=joint.parent, child=joint.child,
                     origin_rotation=origin[:3, :3], origin_translation=origin[:3, 3],
                     axis=np.asarray(axis, float),
                     damping=_value(dynamics and dynamics.damping, 0.0),
                     friction=_value(dynamics and dynamics.friction, 0.0),
                     mimic=mimic, **limits)


def read_urdf(path) -> RobotDescription:
    """Read a URDF file into a :class:`RobotDescription` (joint order: the URDF's joint order).

    ``<dynamics damping friction>`` become viscous b_i and Coulomb friction; ``<limit>`` the limits;
    links without ``<inertial>`` are massless.
    """
    import logging

    source = str(path)
    root = parse_urdf_xml(path)
    if not root.get("name"):  # yourdfpy would fail with "KeyError: 'name'"
        raise InputError(source, "<robot>", "missing attribute 'name' (expected <robot name=\"...\">)")
    for element in root.findall("link"):
        _check_link(source, element)
    for element in root.findall("joint"):
        _check_joint(source, element)
    import contextlib
    import io

    # yourdfpy imports trimesh, whose optional native helpers (rtree) print their own load failures
    # on stderr (e.g. under an address-space limit): not rnecli's message, and never its one line.
    # A failure that matters raises, and is reported as such.
    with contextlib.redirect_stderr(io.StringIO()):
        import yourdfpy

    logging.getLogger("yourdfpy").setLevel(logging.CRITICAL)
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                  build_collision_scene_graph=False, load_collision_meshes=False)
    except (KeyError, AttributeError, ValueError, TypeError, IndexError) as error:
        raise InputError(source, None, f"not a valid URDF ({type(error).__name__}: {error})") from None
    links = [_link_spec(link) for link in urdf.robot.links]
    joints = [_joint_spec(joint) for joint in urdf.robot.joints]
    return RobotDescription(urdf.robot.name or Path(path).stem, links, joints, source)
