"""A vectorised CDR encoder for ``tf2_msgs/msg/TFMessage`` and ``std_msgs/msg/String``.

What Foxglove's 3D panel (and RViz, ``ros2 bag play``) need to show the robot from a bag alone:
link poses on ``/tf`` (one TFMessage per sample, a ``geometry_msgs/TransformStamped`` per moving
joint), the fixed joints' poses once on ``/tf_static``, and the robot's URDF text on
``/robot_description``. As for JointState (:mod:`rnecli.io.jointstate`), a TFMessage whose frame
ids are known has a fixed CDR layout: one template, tiled, with the stamps and the seven float64 of
each transform (translation x y z in m, rotation quaternion x y z w) written in as columns.

Units: m; quaternions unit-norm, (x, y, z, w) as ROS orders them; stamps int64 ns since the epoch.
Each transform gives the child link's frame in the parent link's frame (``header.frame_id`` =
parent, ``child_frame_id`` = child), as ``robot_state_publisher`` publishes them.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .jointstate import split_stamp

TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"

_SEPARATOR = "=" * 80
# Message definitions with their dependencies, in the form `ros2 bag record` stores them.
TF_MESSAGE_MSGDEF = f"""geometry_msgs/TransformStamped[] transforms
{_SEPARATOR}
MSG: geometry_msgs/TransformStamped
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
{_SEPARATOR}
MSG: geometry_msgs/Transform
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
{_SEPARATOR}
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
{_SEPARATOR}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
{_SEPARATOR}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEPARATOR}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
STRING_MSGDEF = "string data\n"

_CDR_LE = b"\x00\x01\x00\x00"


@dataclass(frozen=True)
class TfTree:
    """The transforms to publish: ``dynamic`` (parent, child) link pairs whose pose changes with q
    (one per moving joint, in this order in every ``/tf`` message), ``static`` (parent, child,
    values (7,)) fixed ones, and the robot description text for ``/robot_description`` (or None)."""

    dynamic: tuple[tuple[str, str], ...]
    static: tuple[tuple[str, str, np.ndarray], ...] = ()
    robot_description: str | None = None
    max_rate: float = 100.0  # Hz of trajectory time: /tf messages per second at most


def _pad(data: bytearray, size: int) -> None:
    data += b"\0" * ((-(len(data) - 4)) % size)


def _string(data: bytearray, value: str) -> None:
    raw = value.encode("utf-8")
    _pad(data, 4)
    data += struct.pack("<I", len(raw) + 1) + raw + b"\0"


def tf_message_template(frames: Sequence[tuple[str, str]]):
    """(template bytes, stamp offsets (E,), value offsets (E,)) of a TFMessage holding one
    transform per (parent, child) pair: where each transform's ``header.stamp`` and its seven
    float64 (translation, then rotation x y z w) go."""
    data = bytearray(_CDR_LE)
    data += struct.pack("<I", len(frames))
    stamps, values = [], []
    for parent, child in frames:
        _pad(data, 4)
        stamps.append(len(data))
        data += b"\0" * 8
        _string(data, parent)
        _string(data, child)
        _pad(data, 8)
        values.append(len(data))
        data += b"\0" * 56
    return bytes(data), np.array(stamps, np.int64), np.array(values, np.int64)


def fill_tf_messages(out: np.ndarray, stamp_ns, values, stamp_offsets, value_offsets) -> np.ndarray:
    """Write N TFMessages into ``out`` (N, L) uint8, which holds the template already: every
    transform of message k gets stamp ``stamp_ns[k]``, transform e the seven float64 ``values[k, e]``."""
    n = out.shape[0]
    sec, nanosec = split_stamp(stamp_ns)
    sec_bytes, nanosec_bytes = sec.view(np.uint8).reshape(n, 4), nanosec.view(np.uint8).reshape(n, 4)
    values = np.ascontiguousarray(values, "<f8").reshape(n, len(value_offsets), 7)
    # One column block per transform: the loop is over the tree's edges, never over messages.
    for e, (s, v) in enumerate(zip(stamp_offsets.tolist(), value_offsets.tolist())):
        out[:, s:s + 4] = sec_bytes
        out[:, s + 4:s + 8] = nanosec_bytes
        out[:, v:v + 56] = values[:, e].view(np.uint8)
    return out


def encode_tf_messages(stamp_ns, frames: Sequence[tuple[str, str]], values) -> np.ndarray:
    """(N, L) uint8: N TFMessage CDR messages; ``values`` (N, E, 7): translation (m) and rotation
    quaternion (x, y, z, w) of each (parent, child) transform."""
    template, stamps, offsets = tf_message_template(frames)
    out = np.empty((len(stamp_ns), len(template)), np.uint8)
    out[:] = np.frombuffer(template, np.uint8)
    return fill_tf_messages(out, stamp_ns, values, stamps, offsets)


def encode_string(text: str) -> bytes:
    """One ``std_msgs/msg/String`` CDR message."""
    data = bytearray(_CDR_LE)
    _string(data, text)
    return bytes(data)


# ----- JSON (--format json) -----------------------------------------------------------------------

TF_MESSAGE_JSONSCHEMA = {
    "title": TF_MESSAGE,
    "description": "tf2_msgs/msg/TFMessage as JSON: each child link frame in its parent link frame (m; unit "
                   "quaternion x y z w)",
    "type": "object",
    "properties": {"transforms": {"type": "array", "items": {"type": "object", "properties": {
        "header": {"type": "object", "properties": {
            "stamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nanosec": {"type": "integer"}}},
            "frame_id": {"type": "string"}}},
        "child_frame_id": {"type": "string"},
        "transform": {"type": "object", "properties": {
            "translation": {"type": "object", "properties": {a: {"type": "number"} for a in "xyz"}},
            "rotation": {"type": "object", "properties": {a: {"type": "number"} for a in "xyzw"}}}}}}}},
}
STRING_JSONSCHEMA = {"title": STRING, "type": "object", "properties": {"data": {"type": "string"}}}


def encode_tf_messages_json(stamp_ns, frames: Sequence[tuple[str, str]], values) -> list[bytes]:
    """A list of N JSON TFMessages (UTF-8 bytes), as :func:`encode_tf_messages` lays out in CDR."""
    import json

    sec, nanosec = split_stamp(stamp_ns)
    numbers = np.asarray(values, float).reshape(len(sec), len(frames), 7).tolist()
    out = []
    for k, (s, ns) in enumerate(zip(sec.tolist(), nanosec.tolist())):
        transforms = [{"header": {"stamp": {"sec": s, "nanosec": ns}, "frame_id": parent}, "child_frame_id": child,
                       "transform": {"translation": dict(zip("xyz", v[:3])), "rotation": dict(zip("xyzw", v[3:]))}}
                      for (parent, child), v in zip(frames, numbers[k])]
        out.append(json.dumps({"transforms": transforms}, separators=(",", ":"), allow_nan=False).encode())
    return out
