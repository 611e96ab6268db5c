"""DH robot files (TOML): the text's native description, standard or modified (Craig) convention.

Each ``[[joint]]`` gives ``name``, ``type`` (revolute | prismatic), ``a`` (m), ``alpha`` (rad),
``d`` (m), ``offset``, ``mass`` (kg), ``com`` (m, in DH frame i), ``inertia`` (ixx ixy ixz iyy iyz izz,
kg·m², about the CoM, DH frame i axes), ``damping``, ``friction``, ``armature`` and optional limits
``effort``, ``velocity``, ``acceleration``, ``lower``, ``upper``. ``offset`` is added to q: a
revolute joint has θ_i = q_i + offset, d_i = d; a prismatic joint has d_i = d + offset + q_i and
θ_i = ``theta`` (optional, default 0).

Standard: ¹⁻¹T_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i). Modified: ¹⁻¹T_i = Rx(α_{i−1}) Tx(a_{i−1}) Rz(θ_i) Tz(d_i),
where the row of joint i holds α_{i−1} and a_{i−1}.

The description has links ``link0`` (the base, DH frame 0) .. ``link<n>`` (DH frame n). In the
standard convention joint i moves a massless frame ``<joint>_frame`` on the axis z_{i−1}, and
``link<i>`` is fixed to it by Tz(d_i) Tx(a_i) Rx(α_i); in the modified convention the joint moves
``link<i>`` directly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model import JointSpec, LinkSpec, RobotDescription
from .toml_values import inertia_matrix, number, read_toml, vector

_JOINT_KEYS = {"name", "type", "a", "alpha", "d", "offset", "theta", "mass", "com", "inertia", "damping",
               "friction", "armature", "effort", "velocity", "acceleration", "lower", "upper"}


def rot_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _compose(*transforms):
    """Compose (R, p) rigid transforms left to right."""
    R, p = np.eye(3), np.zeros(3)
    for R2, p2 in transforms:
        R, p = R @ R2, R @ p2 + p
    return R, p


def _tz(d):
    return np.eye(3), np.array([0.0, 0.0, d])


def _tx(a):
    return np.eye(3), np.array([a, 0.0, 0.0])


def _rz(theta):
    return rot_z(theta), np.zeros(3)


def _rx(alpha):
    return rot_x(alpha), np.zeros(3)


_TOP_KEYS = {"name", "convention", "joint"}


def read_dh(path) -> RobotDescription:
    """Read a DH TOML robot file into a :class:`RobotDescription`."""
    source = str(path)
    data = read_toml(path)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:  # a typo ('conventon') would silently give the standard convention
        raise InputError(source, f"top level, field '{unknown[0]}'",
                         f"unknown (expected one of {', '.join(sorted(_TOP_KEYS))}, and [[joint]] tables)")
    convention = data.get("convention", "standard")
    if convention not in ("standard", "modified"):
        raise InputError(source, "field 'convention'", f"expected 'standard' or 'modified', got {convention!r}")
    rows = data.get("joint")
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        raise InputError(source, "[[joint]]", "expected one or more [[joint]] tables")
    name = data.get("name", Path(path).stem)
    links = [LinkSpec("link0")]
    joints = []
    parent = "link0"
    seen: dict[str, int] = {}
    for index, row in enumerate(rows, start=1):
        where = f"[[joint]] #{index}"
        unknown = sorted(set(row) - _JOINT_KEYS)
        if unknown:
            raise InputError(source, where,
                             f"unknown field '{unknown[0]}' (expected: {', '.join(sorted(_JOINT_KEYS))})")
        joint_name = row.get("name", f"j{index}")
        if not isinstance(joint_name, str) or not joint_name:
            raise InputError(source, f"{where}, field 'name'", "expected a non-empty string")
        where = f"joint '{joint_name}'"
        if joint_name in seen:
            # Caught here: build_model would name the DH loader's own link names instead.
            raise InputError(source, f"[[joint]] #{index}, field 'name'",
                             f"joint '{joint_name}' is already the name of [[joint]] #{seen[joint_name]}")
        seen[joint_name] = index
        kind = row.get("type", "revolute")
        if kind not in ("revolute", "prismatic"):
            raise InputError(source, f"{where}, field 'type'", f"expected 'revolute' or 'prismatic', got {kind!r}")
        a = number(source, where, row, "a", 0.0)
        alpha = number(source, where, row, "alpha", 0.0)
        d = number(source, where, row, "d", 0.0)
        offset = number(source, where, row, "offset", 0.0)
        theta = number(source, where, row, "theta", 0.0)
        if kind == "revolute" and "theta" in row:
            raise InputError(source, f"{where}, field 'theta'", "a revolute joint's θ is q + offset: use 'offset'")
        mass = number(source, where, row, "mass", 0.0)
        com = vector(source, where, row, "com", 3, [0.0, 0.0, 0.0])
        inertia = np.array(inertia_matrix(vector(source, where, row, "inertia", 6, [0.0] * 6)))
        link_name = f"link{index}"
        # The joint's fixed part before its motion, and (standard) the fixed tail after it.
        if convention == "standard":
            before = _rz(offset) if kind == "revolute" else _compose(_rz(theta), _tz(d + offset))
            tail = _compose(_tz(d), _tx(a), _rx(alpha)) if kind == "revolute" else _compose(_tx(a), _rx(alpha))
        else:
            before = (_compose(_rx(alpha), _tx(a), _tz(d), _rz(offset)) if kind == "revolute"
                      else _compose(_rx(alpha), _tx(a), _rz(theta), _tz(d + offset)))
            tail = None
        child = f"{joint_name}_frame" if tail is not None else link_name
        joints.append(JointSpec(
            name=joint_name, kind=kind, parent=parent, child=child,
            origin_rotation=before[0], origin_translation=before[1], axis=(0.0, 0.0, 1.0),
            damping=number(source, where, row, "damping", 0.0),
            friction=number(source, where, row, "friction", 0.0),
            armature=number(source, where, row, "armature", 0.0),
            effort=number(source, where, row, "effort", np.inf, finite=False),
            velocity=number(source, where, row, "velocity", np.inf, finite=False),
            acceleration=number(source, where, row, "acceleration", np.inf, finite=False),
            lower=number(source, where, row, "lower", -np.inf, finite=False),
            upper=number(source, where, row, "upper", np.inf, finite=False),
        ))
        if tail is not None:
            links.append(LinkSpec(child))
            joints.append(JointSpec(name=f"{joint_name}_dh", kind="fixed", parent=child, child=link_name,
                                    origin_rotation=tail[0], origin_translation=tail[1]))
        links.append(LinkSpec(link_name, mass=mass, com=com, inertia=inertia))
        parent = link_name
    return RobotDescription(str(name), links, joints, source)
