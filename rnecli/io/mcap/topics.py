"""Which channels of an MCAP file hold joint states, and which of them to read.

A channel is JointState-like when its schema is ``sensor_msgs/msg/JointState`` (CDR or JSON), or
``foxglove.JointStates`` or any schema named like a JointState in JSON. JSON and protobuf channels
are also recognised by their *content*, whatever their schema's name: a JSON schema (or, without
one, the first message) with ``name`` and ``position`` arrays or ``joints``; a protobuf schema
(the FileDescriptorSet in the file) whose message has a repeated ``joints`` with ``name`` and
``position`` (the Foxglove SDK writes ``foxglove.JointStates`` so). Without ``--topic``, the only
such topic is read (several are an error that lists them), and when there is none every topic is
listed with why it was refused (its encoding, its schema, or its messages' shape); with
``--topic`` (repeatable, to merge joints split over topics), exactly those, each checked to carry
joint states.
"""

from __future__ import annotations

from typing import Sequence

from ...errors import InputError
from ..jointstate import JOINT_STATE, JOINT_STATE_NAMES
from .records import McapSource


def _channel_kind(channel, schema) -> str | None:
    """'cdr' or 'json' for a JointState-like channel by its schema's name, else None."""
    name = schema.name if schema is not None else ""
    encoding = channel.message_encoding
    if encoding == "cdr" and name in JOINT_STATE_NAMES:
        return "cdr"
    if encoding == "json" and (name in JOINT_STATE_NAMES or name == "foxglove.JointStates" or "JointState" in name):
        return "json"
    return None


def _json_shape(properties) -> bool:
    return isinstance(properties, dict) and ({"name", "position"} <= set(properties) or "joints" in properties)


def _first_message(source: McapSource, channel) -> bytes | None:
    for batch in source.batches([channel.id]):
        for k in range(len(batch)):
            if int(batch.channel_id[k]) == channel.id:
                start = int(batch.offsets[k])
                return batch.buffer[start:start + int(batch.lengths[k])].tobytes()
    return None


def classify_channel(source: McapSource, channel, schema) -> tuple[str | None, str]:
    """(kind, why): kind 'cdr', 'json' or 'protobuf' for a channel carrying joint states, else None
    with the reason, for the message that refuses it (encoding, schema, or the messages' shape)."""
    import json

    kind = _channel_kind(channel, schema)
    if kind is not None:
        return kind, ""
    encoding = channel.message_encoding
    name = schema.name if schema is not None and schema.name else None
    if encoding == "cdr":
        return None, f"schema {name or '(none)'} is not {JOINT_STATE}"
    if encoding == "json":
        properties = None
        if schema is not None and schema.encoding == "jsonschema" and schema.data:
            try:
                properties = json.loads(bytes(schema.data)).get("properties")
            except (ValueError, AttributeError):
                properties = None
        if properties is not None:
            return ("json", "") if _json_shape(properties) else (
                None, "its JSON schema has neither 'name' and 'position' arrays nor 'joints'")
        first = _first_message(source, channel)
        if first is None:
            return None, "no messages to tell what they hold"
        try:
            message = json.loads(first)
        except ValueError:
            return None, "its first message is not JSON"
        return ("json", "") if _json_shape(message) else (
            None, "its messages have neither 'name' and 'position' arrays nor 'joints'")
    if encoding == "protobuf":
        if schema is None or schema.encoding != "protobuf":
            return None, "protobuf messages without a protobuf schema (FileDescriptorSet)"
        try:
            from ..protobuf import joint_states_shape, message_class
        except ImportError:  # the protobuf package is a dependency; a broken install still gets a clear line
            return None, "protobuf messages need the 'protobuf' package (pip install protobuf)"
        try:
            why = joint_states_shape(message_class(schema.name, schema.data))
        except ValueError as error:
            return None, str(error)
        return ("protobuf", "") if why is None else (None, why)
    return None, f"{encoding or 'no'} encoding (rnecli reads cdr, json and protobuf)"


def _type_label(channel, schema) -> str:
    """What a channel carries, for messages: e.g. ``sensor_msgs/msg/Imu, cdr encoding``."""
    name = schema.name if schema is not None and schema.name else "no schema"
    return f"{name}, {channel.message_encoding or 'no'} encoding"


def select_channels(source: McapSource, topics: Sequence[str] = ()) -> list:
    """The JointState channels to read, as ``(channel, 'cdr' | 'json')`` pairs: those of ``topics``,
    or the only JointState-like topic's. Raises :class:`~rnecli.errors.InputError` naming the topics found."""
    def schema_of(channel):
        return source.schemas.get(channel.schema_id) if channel.schema_id else None

    classified = {}

    def classify(channel):
        if channel.id not in classified:
            classified[channel.id] = classify_channel(source, channel, schema_of(channel))
        return classified[channel.id]

    all_topics = sorted({c.topic for c in source.channels.values()})
    if topics:
        chosen = []
        for topic in topics:
            channels = [c for c in source.channels.values() if c.topic == topic]
            if not channels:
                raise InputError(source.path, f"--topic {topic}",
                                 f"no such topic (topics: {', '.join(all_topics) or 'none'})")
            for channel in channels:
                schema = schema_of(channel)
                kind, why = classify(channel)
                if kind is None:
                    raise InputError(source.path, f"topic {topic}", f"carries {_type_label(channel, schema)}, "
                                     f"expected {JOINT_STATE} (CDR or JSON) or foxglove.JointStates (JSON or "
                                     f"protobuf): {why}")
                chosen.append((channel, kind))
        return chosen
    candidates = [(c, _channel_kind(c, schema_of(c))) for c in source.channels.values()]
    candidates = [(c, k) for c, k in candidates if k is not None]
    if not candidates:  # by content: JSON and protobuf channels of any schema name
        candidates = [(c, classify(c)[0]) for c in source.channels.values()]
        candidates = [(c, k) for c, k in candidates if k is not None]
    topics_found = sorted({c.topic for c, _ in candidates})
    if not topics_found:
        refused = "; ".join(f"{c.topic} ({_type_label(c, schema_of(c))}: {classify(c)[1]})" for c in
                            sorted(source.channels.values(), key=lambda c: c.topic)) or "none"
        raise InputError(source.path, None, f"no JointState topic (expected {JOINT_STATE} or foxglove.JointStates; "
                         f"topics: {refused})")
    if len(topics_found) > 1:
        raise InputError(source.path, None, f"several JointState topics: {', '.join(topics_found)}; choose with "
                         "--topic NAME (repeat --topic to merge joints split over topics)")
    return candidates
