"""Parameter overrides and payloads from a TOML file (``--params``), applied to a robot description.

```toml
[joint.arm7_joint1]          # any of: damping, friction, armature, effort, velocity, acceleration, lower, upper
damping = 0.2                # N·m·s/rad (N·s/m)
friction = 0.8               # Coulomb, N·m (N)
armature = 0.05              # kg·m² (kg)
acceleration = 10.0          # rad/s² (m/s²), used by time parameterisation

[link.arm7_link3]            # replaces the link's own inertial data: mass, com, inertia
mass = 2.4                   # kg
com = [0.0, 0.0, -0.05]      # m, link frame
inertia = [0.02, 0.0, 0.0, 0.02, 0.0, 0.01]   # ixx ixy ixz iyy iyz izz, kg·m², about the CoM

[link.arm7_link7]            # merged = true: the values are the whole body of the link — the link
merged = true                # and every link fixed below it — whose own inertial data become zero
mass = 3.1                   # (their frames stay); what `rnecli identify` writes. Needs mass, com and
com = [0.0, 0.01, 0.04]      # inertia. Payloads of the same file are still added on top.
inertia = [0.02, 0.0, 0.0, 0.02, 0.0, 0.01]

[[payload]]                  # adds to a link, never replaces: a point mass or a full rigid body
link = "arm7_tcp"
mass = 1.5                   # kg
offset = [0.0, 0.0, 0.08]    # m, its CoM in the link frame
inertia = [0.001, 0.0, 0.0, 0.001, 0.0, 0.001]   # optional, about its CoM, link axes
```
A top-level ``acceleration = VALUE`` sets every joint's acceleration limit not set per joint.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import InputError
from ..model import JointSpec, LinkSpec, RobotDescription
from .toml_values import inertia_matrix, number, read_toml, vector

JOINT_FIELDS = ("damping", "friction", "armature", "effort", "velocity", "acceleration", "lower", "upper")
LINK_FIELDS = ("mass", "com", "inertia", "merged")
PAYLOAD_FIELDS = ("link", "mass", "offset", "inertia")


def _table(source, data, key):
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise InputError(source, f"[{key}]", "expected a table of tables, e.g. [" + key + ".NAME]")
    return value


def apply_params(description: RobotDescription, path) -> RobotDescription:
    """A copy of ``description`` with the overrides and payloads of the TOML file ``path``."""
    return apply_params_data(description, read_toml(path), str(path))


def apply_params_data(description: RobotDescription, data: dict, source: str, *,
                      payload_prefix: str = "payload") -> RobotDescription:
    """:func:`apply_params` on the TOML's content ``data`` (errors name ``source``); payload bodies
    are named ``<payload_prefix><k>@<link>`` (the command line's ``--payload`` uses its own prefix,
    so that its bodies and a params file's never share a name)."""
    unknown = sorted(set(data) - {"joint", "link", "payload", "acceleration"})
    if unknown:
        raise InputError(source, f"'{unknown[0]}'", "unknown key (expected [joint.NAME], [link.NAME], "
                         "[[payload]] or acceleration)")
    joints = {j.name: j for j in description.joints}
    links = {link.name: link for link in description.links}
    default_acceleration = number(source, "top level", data, "acceleration", None, finite=False)
    if default_acceleration is not None and default_acceleration <= 0:
        # Not "infeasible" later: no motion can meet a limit ≤ 0; the file is what is wrong.
        raise InputError(source, "top level, field 'acceleration'",
                         f"expected an acceleration limit > 0, got {default_acceleration:g}")

    new_joints = []
    joint_tables = _table(source, data, "joint")
    for name in joint_tables:
        if name not in joints or joints[name].kind == "fixed":
            moving = [j.name for j in description.joints if j.kind != "fixed"]
            raise InputError(source, f"[joint.{name}]", f"no such moving joint in {description.source} "
                             f"(joints: {', '.join(moving)})")
    for joint in description.joints:
        table = joint_tables.get(joint.name, {})
        where = f"[joint.{joint.name}]"
        if not isinstance(table, dict):
            raise InputError(source, where, "expected a table")
        bad = sorted(set(table) - set(JOINT_FIELDS))
        if bad:
            raise InputError(source, f"{where}, field '{bad[0]}'",
                             f"unknown (expected one of {', '.join(JOINT_FIELDS)})")
        # Limits may be ±inf (no limit); damping, friction and armature must be finite.
        changes: dict[str, Any] = {
            key: number(source, where, table, key, finite=key in ("damping", "friction", "armature")) for key in table}
        for key in ("effort", "velocity", "acceleration"):
            if key in changes and changes[key] < 0:  # named here, in the file that says it (see check_physical_ranges)
                raise InputError(source, f"{where}, field '{key}'",
                                 f"expected a limit ≥ 0 (or inf for none), got {changes[key]:g}")
        if "acceleration" not in changes and default_acceleration is not None and joint.kind != "fixed" \
                and not np.isfinite(joint.acceleration):
            changes["acceleration"] = default_acceleration
        new_joints.append(dataclasses.replace(joint, **changes))

    new_links = []
    link_tables = _table(source, data, "link")
    for name in link_tables:
        if name not in links:
            raise InputError(source, f"[link.{name}]", f"no such link in {description.source}")
    zeroed = _merged_links(source, description, link_tables)
    for link in description.links:
        table = link_tables.get(link.name)
        if table is None:
            if link.name in zeroed:  # inside a merged body given whole: its share is in the body's values
                link = dataclasses.replace(link, mass=0.0, com=[0.0, 0.0, 0.0], inertia=None, inertia_rotation=None)
            new_links.append(link)
            continue
        where = f"[link.{link.name}]"
        bad = sorted(set(table) - set(LINK_FIELDS))
        if bad:
            raise InputError(source, f"{where}, field '{bad[0]}'",
                             f"unknown (expected one of {', '.join(LINK_FIELDS)})")
        merged = table.get("merged", False)
        if not isinstance(merged, bool):
            raise InputError(source, f"{where}, field 'merged'", f"expected true or false, got {merged!r}")
        missing = [key for key in LINK_FIELDS[:3] if key not in table]
        if merged and missing:
            raise InputError(source, f"{where}, field '{missing[0]}'", "required with merged = true (the whole "
                             "body's mass, com and inertia)")
        mass = number(source, where, table, "mass", link.mass)
        if mass < 0:
            raise InputError(source, f"{where}, field 'mass'", f"expected a mass ≥ 0 kg, got {mass}")
        com = vector(source, where, table, "com", 3, list(link.com))
        inertia = vector(source, where, table, "inertia", 6)
        replaced = dataclasses.replace(link, mass=mass, com=com)
        if inertia is not None:
            replaced = dataclasses.replace(replaced, inertia=np.array(inertia_matrix(inertia)), inertia_rotation=None)
        new_links.append(replaced)

    payloads = data.get("payload", [])
    if not isinstance(payloads, list):
        raise InputError(source, "[[payload]]", "expected an array of tables ([[payload]])")
    for k, table in enumerate(payloads, start=1):
        where = f"[[payload]] #{k}"
        if not isinstance(table, dict):
            raise InputError(source, where, "expected a table")
        bad = sorted(set(table) - set(PAYLOAD_FIELDS))
        if bad:
            raise InputError(source, f"{where}, field '{bad[0]}'",
                             f"unknown (expected one of {', '.join(PAYLOAD_FIELDS)})")
        link_name = table.get("link")
        if link_name not in links:
            raise InputError(source, f"{where}, field 'link'",
                             f"expected a link of {description.source}, got {link_name!r}")
        mass = number(source, where, table, "mass", required=True)
        if mass <= 0:
            raise InputError(source, f"{where}, field 'mass'", f"expected a mass > 0 kg, got {mass}")
        offset = vector(source, where, table, "offset", 3, [0.0, 0.0, 0.0])
        inertia = vector(source, where, table, "inertia", 6, [0.0] * 6)
        payload_name = f"{payload_prefix}{k}@{link_name}"
        new_links.append(LinkSpec(payload_name, mass=mass, com=offset, inertia=np.array(inertia_matrix(inertia))))
        new_joints.append(JointSpec(name=f"{payload_name}_fixed", kind="fixed", parent=link_name,
                                    child=payload_name))
    return RobotDescription(description.name, new_links, new_joints, description.source)


def _merged_links(source, description: RobotDescription, link_tables: dict) -> set[str]:
    """Links whose inertial data a ``merged = true`` table replaces: every link fixed (directly or through
    other fixed joints) below a link given with ``merged = true``. A table of its own for one of them
    would be contradictory: an error."""
    children: dict[str, list[str]] = {}
    for joint in description.joints:
        if joint.kind == "fixed":
            children.setdefault(joint.parent, []).append(joint.child)
    zeroed: dict[str, str] = {}
    for name, table in link_tables.items():
        if not isinstance(table, dict) or table.get("merged") is not True:
            continue
        stack = list(children.get(name, []))
        while stack:
            link = stack.pop()
            zeroed[link] = name
            stack.extend(children.get(link, []))
    for link, owner in zeroed.items():
        if link in link_tables:
            raise InputError(source, f"[link.{link}]", f"the link is part of the merged body given by "
                             f"[link.{owner}] (merged = true): give its data there")
    return set(zeroed)
