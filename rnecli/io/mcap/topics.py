"""Which channels of an MCAP file hold joint states, and which of them to read.

A channel is JointState-like when its schema is ``sensor_msgs/msg/JointState`` (CDR or JSON), or
``foxglove.JointStates`` or any schema named like a JointState in JSON. Without ``--topic``, the only
such topic is read (several are an error that lists them); with ``--topic`` (repeatable, to merge
joints split over topics), exactly those, each checked to carry joint states.
"""

from __future__ import annotations

from typing import Sequence

from ...errors import InputError
from ..jointstate import JOINT_STATE, JOINT_STATE_NAMES
from .records import McapSource


def _channel_kind(channel, schema) -> str | None:
    """'cdr' or 'json' for a JointState-like channel, else None."""
    name = schema.name if schema is not None else ""
    encoding = channel.message_encoding
    if encoding == "cdr" and name in JOINT_STATE_NAMES:
        return "cdr"
    if encoding == "json" and (name in JOINT_STATE_NAMES or name == "foxglove.JointStates" or "JointState" in name):
        return "json"
    return None


def _type_label(channel, schema) -> str:
    """What a channel carries, for messages: e.g. ``sensor_msgs/msg/Imu, cdr encoding``."""
    name = schema.name if schema is not None and schema.name else "no schema"
    return f"{name}, {channel.message_encoding or 'no'} encoding"


def select_channels(source: McapSource, topics: Sequence[str] = ()) -> list:
    """The JointState channels to read, as ``(channel, 'cdr' | 'json')`` pairs: those of ``topics``,
    or the only JointState-like topic's. Raises :class:`~rnecli.errors.InputError` naming the topics found."""
    def schema_of(channel):
        return source.schemas.get(channel.schema_id) if channel.schema_id else None

    all_topics = sorted({c.topic for c in source.channels.values()})
    listing = "; ".join(f"{c.topic} ({_type_label(c, schema_of(c))})" for c in
                        sorted(source.channels.values(), key=lambda c: c.topic)) or "none"
    if topics:
        chosen = []
        for topic in topics:
            channels = [c for c in source.channels.values() if c.topic == topic]
            if not channels:
                raise InputError(source.path, f"--topic {topic}",
                                 f"no such topic (topics: {', '.join(all_topics) or 'none'})")
            for channel in channels:
                schema = schema_of(channel)
                kind = _channel_kind(channel, schema)
                if kind is None and channel.message_encoding == "json" and schema is None:
                    kind = "json"  # schemaless JSON: its messages' shape is checked as they are decoded
                if kind is None:
                    raise InputError(source.path, f"topic {topic}", f"carries {_type_label(channel, schema)}, "
                                     f"expected {JOINT_STATE} (CDR or JSON) or foxglove.JointStates (JSON)")
                chosen.append((channel, kind))
        return chosen
    candidates = [(c, _channel_kind(c, schema_of(c))) for c in source.channels.values()]
    candidates = [(c, k) for c, k in candidates if k is not None]
    if not candidates:  # schemaless JSON channels might still be JointStates
        candidates = [(c, "json") for c in source.channels.values() if c.message_encoding == "json" and not c.schema_id]
    topics_found = sorted({c.topic for c, _ in candidates})
    if not topics_found:
        raise InputError(source.path, None, f"no JointState topic (expected {JOINT_STATE} or foxglove.JointStates; "
                         f"topics: {listing})")
    if len(topics_found) > 1:
        raise InputError(source.path, None, f"several JointState topics: {', '.join(topics_found)}; choose with "
                         "--topic NAME (repeat --topic to merge joints split over topics)")
    return candidates
