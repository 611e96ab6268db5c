"""Protobuf JointStates (``foxglove.JointStates``, the Foxglove SDK's default encoding) from the
schema an MCAP file carries (and protobuf JointState-shaped messages of any name).

An MCAP ``protobuf`` schema is a serialised ``google.protobuf.FileDescriptorSet``; the message
class is built from it at run time (the ``protobuf`` package, imported here only), so a file is
read without any generated code. A message is JointStates-shaped by its *content*, not its name:
a ``timestamp`` (``google.protobuf.Timestamp``, or integer ns) and a repeated message field
``joints`` whose element has ``name`` and ``position`` (and optionally ``velocity``, ``effort``,
``acceleration``; proto3 ``optional`` fields count as given only when set), as the Foxglove
SDK's schema declares it; or, array-shaped as ``sensor_msgs/JointState`` (and an earlier
``foxglove.JointState``), repeated ``name`` and ``position`` (and optionally ``velocity``,
``effort``, ``acceleration``; an empty array means "not given"). Units as the
JointState's: rad or m, rad/s or m/s, N·m or N, rad/s² or m/s²; stamps int64 ns.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

JOINT_FIELDS = ("position", "velocity", "effort", "acceleration")


def message_class(schema_name: str, data: bytes):
    """The message class named ``schema_name`` in the FileDescriptorSet ``data``. Raises
    ``ValueError`` saying what is wrong (not a descriptor set, no such message)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from google.protobuf.message import DecodeError

    try:
        files = descriptor_pb2.FileDescriptorSet.FromString(bytes(data))
    except DecodeError:
        raise ValueError("the schema is not a serialised FileDescriptorSet") from None
    pool = descriptor_pool.DescriptorPool()
    pending = list(files.file)
    # Add files after their dependencies (a descriptor set need not be in dependency order).
    while pending:
        added = False
        for proto in list(pending):
            try:
                pool.Add(proto)
            except TypeError:  # protobuf raises TypeError for an unresolved dependency
                continue
            pending.remove(proto)
            added = True
        if not added:
            raise ValueError(f"the schema's files do not resolve ({', '.join(p.name for p in pending)})")
    try:
        descriptor = pool.FindMessageTypeByName(schema_name)
    except KeyError:
        raise ValueError(f"the schema does not define message '{schema_name}'") from None
    return message_factory.GetMessageClass(descriptor)


def _array_shaped(cls) -> bool:
    fields = cls.DESCRIPTOR.fields_by_name
    return all(name in fields and _repeated(fields[name]) and fields[name].message_type is None
               for name in ("name", "position"))


def joint_states_shape(cls) -> str | None:
    """None when messages of ``cls`` are JointStates-shaped (module doc), else why not."""
    fields = cls.DESCRIPTOR.fields_by_name
    if _array_shaped(cls):
        return None
    joints = fields.get("joints")
    if joints is None or joints.message_type is None or not _repeated(joints):
        return (f"message {cls.DESCRIPTOR.full_name} has no repeated message field 'joints' (nor repeated "
                "'name' and 'position')")
    inner = joints.message_type.fields_by_name
    missing = [name for name in ("name", "position") if name not in inner]
    if missing:
        return f"its joints have no {' or '.join(repr(m) for m in missing)} field"
    return None


def _repeated(field) -> bool:
    return getattr(field, "is_repeated", None) or field.label == field.LABEL_REPEATED


def joint_states_decoder(cls) -> Callable[[bytes], tuple]:
    """bytes → (stamp_ns, names, position, velocity, effort, acceleration) for JointStates-shaped
    ``cls``; the last three are empty arrays when some joint of the message leaves them unset.
    Raises ``ValueError`` for bytes that do not parse."""
    from google.protobuf.message import DecodeError

    if _array_shaped(cls):
        return _array_decoder(cls)
    inner = cls.DESCRIPTOR.fields_by_name["joints"].message_type.fields_by_name
    present = {name: name in inner for name in JOINT_FIELDS}
    tracked = {name: present[name] and inner[name].has_presence for name in JOINT_FIELDS}
    has_timestamp = "timestamp" in cls.DESCRIPTOR.fields_by_name

    def decode(data: bytes):
        try:
            message = cls.FromString(data)
        except DecodeError as error:
            raise ValueError(f"undecodable protobuf ({error})") from None
        stamp_ns = _stamp_ns(message, has_timestamp)
        joints = list(message.joints)
        names = tuple(str(j.name) for j in joints)
        arrays = []
        for name in JOINT_FIELDS:
            given = present[name] and (not tracked[name] or all(j.HasField(name) for j in joints))
            arrays.append(np.array([getattr(j, name) for j in joints], np.float64) if given and joints
                          else np.empty(0))
        if present["position"] and tracked["position"] and not all(j.HasField("position") for j in joints):
            raise ValueError("a joint has no position")
        return (stamp_ns, names, *arrays)
    return decode


def _stamp_ns(message, has_timestamp: bool) -> int:
    if not has_timestamp:
        return 0
    stamp = message.timestamp
    if isinstance(stamp, int):
        return int(stamp)
    if hasattr(stamp, "seconds"):
        return int(stamp.seconds) * 1_000_000_000 + int(getattr(stamp, "nanos", 0))
    return 0


def _array_decoder(cls) -> Callable[[bytes], tuple]:
    """The decoder of array-shaped JointState messages (module doc)."""
    from google.protobuf.message import DecodeError

    fields = cls.DESCRIPTOR.fields_by_name
    present = [name for name in JOINT_FIELDS if name in fields and _repeated(fields[name])]
    has_timestamp = "timestamp" in fields

    def decode(data: bytes):
        try:
            message = cls.FromString(data)
        except DecodeError as error:
            raise ValueError(f"undecodable protobuf ({error})") from None
        arrays = [np.array(getattr(message, name), np.float64) if name in present else np.empty(0)
                  for name in JOINT_FIELDS]
        return (_stamp_ns(message, has_timestamp), tuple(str(n) for n in message.name), *arrays)
    return decode
