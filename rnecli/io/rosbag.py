"""ROS bags as trajectories: rosbag2 folders (MCAP or sqlite3 storage, split files), a lone ``.db3``,
ROS 1 ``.bag`` files.

Each kind is opened as a *message log* with the interface of :class:`~rnecli.io.mcap.McapSource`
(``schemas``, ``channels``, ``batches(channel_ids)``, ``damage``), so that the MCAP reader's
decoding, merging by stamp and reorder window (:func:`~rnecli.io.mcap.read_mcap_chunks`) read every
bag the same way, with the same options (``--topic``, ``--time-source``, ``--reorder-window``,
``--salvage``):

* **rosbag2, MCAP storage**: each split file is an :class:`McapSource` of its own (rnecli's
  indexed reader and vectorised CDR decoding, file by file); the files are read in the order
  ``metadata.yaml`` lists them, as one stream. Channels are matched across files by topic, type and
  encoding and given one id each.
* **rosbag2, sqlite3 storage** and a lone ``.db3``: rosbags' reader gives each message's raw CDR
  bytes; they are gathered into batches of many messages and decoded as MCAP's are.
* **ROS 1** ``.bag``: rosbags' reader gives ROS 1 serialised bytes, converted to CDR per message by
  rosbags (deserialised from ROS 1, serialised as CDR), then batched and decoded the same way.

Times are int64 ns: the log time is the bag's receive time stamp. ``rosbags`` is imported only
when a bag is opened. Nothing here knows what a JointState means; :mod:`rnecli.io.jointstate` does.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, Sequence

import numpy as np

from ..errors import InputError
from .jointstate import JOINT_STATE_MSGDEF, JOINT_STATE_NAMES

if TYPE_CHECKING:
    from .mcap import MessageBatch

BAG_SUFFIXES = (".db3", ".bag")
METADATA = "metadata.yaml"
ROBOT_DESCRIPTION = "/robot_description"
STRING = "std_msgs/msg/String"
BATCH_MESSAGES = 16384


def bag_kind(path) -> str | None:
    """``"rosbag2"`` (a folder holding ``metadata.yaml``, or that file), ``"db3"``, ``"ros1"``, or None."""
    p = Path(str(path))
    if p.is_dir():
        return "rosbag2" if (p / METADATA).is_file() else None
    if p.name == METADATA:
        return "rosbag2"
    return {".db3": "db3", ".bag": "ros1"}.get(p.suffix.lower())


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a message log: its type (schema name), encoding and message count (None: unknown)."""

    topic: str
    type: str
    encoding: str
    count: int | None


def _batch(messages) -> MessageBatch:
    """A :class:`MessageBatch` of (channel id, log time ns, payload bytes) triples."""
    from .mcap import MessageBatch

    lengths = np.fromiter((len(m[2]) for m in messages), np.int64, len(messages))
    offsets = np.zeros(len(messages), np.int64)
    np.cumsum(lengths[:-1], out=offsets[1:])
    channel = np.fromiter((m[0] for m in messages), np.int64, len(messages))
    log_time = np.fromiter((m[1] for m in messages), np.int64, len(messages))
    buffer = np.frombuffer(b"".join(m[2] for m in messages), np.uint8)
    return MessageBatch(channel, log_time, log_time.copy(), np.zeros(len(messages), np.int64), buffer, offsets,
                        lengths)


def _schema(schema_id: int, name: str, msgdef: str):
    from mcap.records import Schema

    return Schema(id=schema_id, name=name, encoding="ros2msg", data=msgdef.encode())


def _channel(channel_id: int, topic: str, schema_id: int, encoding: str = "cdr"):
    from mcap.records import Channel

    return Channel(id=channel_id, topic=topic, message_encoding=encoding, metadata={}, schema_id=schema_id)


class _RosbagsLog:
    """A bag read through rosbags (sqlite3 rosbag2, a lone .db3, ROS 1): messages batched as CDR."""

    def __init__(self, path: str, kind: str, *, salvage: bool = False):
        self.path = path
        self.kind = kind
        self.salvage = salvage
        self.damage: str | None = None
        self._reader = _open_rosbags(path, kind)
        self.schemas: dict = {}
        self.channels: dict = {}
        self._connections: dict = {}
        for connection in self._reader.connections:
            cid = len(self.channels) + 1
            self._connections[cid] = connection
            # A ROS 1 JointState is handed on as ROS 2's (see _to_cdr): its definition with it.
            msgdef = (JOINT_STATE_MSGDEF if kind == "ros1" and connection.msgtype in JOINT_STATE_NAMES
                      else _msgdef_text(connection))
            self.schemas[cid] = _schema(cid, connection.msgtype, msgdef)
            self.channels[cid] = _channel(cid, connection.topic, cid)
        self._typestore = None

    def topics(self) -> list[TopicInfo]:
        return [TopicInfo(c.topic, c.msgtype, "ros1" if self.kind == "ros1" else "cdr", int(c.msgcount))
                for c in self._connections.values()]

    @property
    def time_range_ns(self) -> tuple[int, int] | None:
        reader = self._reader
        if not getattr(reader, "message_count", 0):
            return None
        return int(reader.start_time), int(reader.end_time) - 1  # rosbags: end_time is one past the last

    def _to_cdr(self, connection, raw):
        if self.kind != "ros1":
            return raw
        if self._typestore is None:
            self._typestore = _typestore_for(self._connections.values())
        # Deserialise and serialise rather than rosbags' byte-level ros1_to_cdr: that one misreads
        # string arrays (a JointState's names) in rosbags 0.11. A JointState becomes ROS 2's (whose
        # header has no seq), the layout rnecli's vectorised decoder reads.
        message = self._typestore.deserialize_ros1(raw, connection.msgtype)
        if connection.msgtype in JOINT_STATE_NAMES:
            from .jointstate import encode_joint_states

            stamp = int(message.header.stamp.sec) * 1_000_000_000 + int(message.header.stamp.nanosec)
            arrays = [np.asarray(getattr(message, f), np.float64).reshape(1, -1)
                      for f in ("position", "velocity", "effort")]
            return encode_joint_states(np.array([stamp], np.int64), list(message.name),
                                       *[a if a.size else None for a in arrays],
                                       frame_id=message.header.frame_id)[0].tobytes()
        return self._typestore.serialize_cdr(message, connection.msgtype)

    def message_decoder(self, channel_id: int):
        """bytes → message for one channel's CDR bytes as :meth:`batches` gives them, through rosbags'
        type store (a floating base's Odometry, /tf, WrenchStamped loads: rnecli.io.mcap.auxiliary).
        Why not the schema's text: a sqlite3 bag before Iron stores no message definitions, and a
        ROS 1 message comes as the CDR of its ROS 1 type (header with seq), which the store knows."""
        connection = self._connections[channel_id]
        if self.kind == "ros1":
            if self._typestore is None:
                self._typestore = _typestore_for(self._connections.values())
            store: Any = self._typestore
        else:
            store = _ros2_typestore(self._connections.values())
        return lambda data: store.deserialize_cdr(bytes(data), connection.msgtype)

    def raw_messages(self, channel_ids) -> Iterator[tuple[int, int, bytes]]:
        """(channel id, log time ns, CDR bytes) in log-time order."""
        return self._messages(channel_ids, self._to_cdr)

    def _messages(self, channel_ids, convert=None) -> Iterator[tuple[int, int, bytes]]:
        """(channel id, log time ns, the stored bytes, or ``convert(connection, raw)``) in log-time order;
        a damaged file is an error, or with ``salvage`` the end of the messages (``damage`` says why)."""
        ids = {v.id: k for k, v in self._connections.items()}  # rosbags' connection id → ours
        wanted = [c for k, c in self._connections.items() if channel_ids is None or k in set(channel_ids)]
        if not wanted:
            return
        try:
            for connection, timestamp, raw in self._reader.messages(connections=wanted):
                yield ids[connection.id], int(timestamp), raw if convert is None else convert(connection, raw)
        except Exception as error:  # rosbags' own errors for a damaged file
            description = f"damaged bag ({type(error).__name__}: {error})"
            if not self.salvage:
                raise InputError(self.path, None, description + "; --salvage processes the messages before the "
                                 "damage") from None
            self.damage = description

    def batches(self, channel_ids, *, batch_messages: int = BATCH_MESSAGES):
        pending: list = []
        # ROS 1: gather the raw bytes and convert the JointStates of a whole batch at once.
        messages = self._messages(channel_ids) if self.kind == "ros1" else self.raw_messages(channel_ids)
        for message in messages:
            pending.append(message)
            if len(pending) >= batch_messages:
                yield self._finish(_batch(pending))
                pending = []
        if pending:
            yield self._finish(_batch(pending))

    def _finish(self, batch):
        """A batch as CDR: ROS 1 JointStates converted many at a time (:func:`ros1_joint_states_to_cdr`),
        any other ROS 1 message one by one through rosbags."""
        if self.kind != "ros1":
            return batch
        joint_state = np.array([self._connections[int(c)].msgtype in JOINT_STATE_NAMES for c in batch.channel_id])

        def one(k):
            start = int(batch.offsets[k])
            raw = batch.buffer[start:start + int(batch.lengths[k])].tobytes()
            return self._to_cdr(self._connections[int(batch.channel_id[k])], raw)
        return ros1_joint_states_to_cdr(batch, joint_state, one)

    def topic_span(self, topics, fallback):
        """(first, last) log time ns of ``topics``' messages (``fallback`` when it has none)."""
        connections = [c for c in self._connections.values() if c.topic in set(topics)]
        if not connections:
            return fallback

        def read(since):
            for _, time, _ in self._reader.messages(connections=connections, start=since):
                yield time
        return first_and_last(read, fallback[1]) or fallback

    def close(self):
        self._reader.close()


class _McapSequence:
    """A rosbag2 folder in MCAP storage: its split files, in order, as one message log."""

    def __init__(self, path: str, files: Sequence[Path], *, salvage: bool = False):
        from .mcap import McapSource

        self.path = path
        self.salvage = salvage
        self.files = [McapSource(f, salvage=salvage) for f in files]
        self.schemas: dict = {}
        self.channels: dict = {}
        self._local: list[dict[int, int]] = []  # per file: its channel id → ours
        schema_ids: dict = {}
        channel_ids: dict = {}
        for source in self.files:
            local = {}
            for channel in source.channels.values():
                schema = source.schemas.get(channel.schema_id) if channel.schema_id else None
                skey = None if schema is None else (schema.name, schema.encoding, bytes(schema.data))
                if schema is not None and skey is not None and skey not in schema_ids:
                    schema_ids[skey] = len(schema_ids) + 1
                    self.schemas[schema_ids[skey]] = type(schema)(id=schema_ids[skey], name=schema.name,
                                                                  encoding=schema.encoding, data=schema.data)
                sid = 0 if skey is None else schema_ids[skey]
                ckey = (channel.topic, sid, channel.message_encoding)
                if ckey not in channel_ids:
                    channel_ids[ckey] = len(channel_ids) + 1
                    self.channels[channel_ids[ckey]] = type(channel)(
                        id=channel_ids[ckey], topic=channel.topic, message_encoding=channel.message_encoding,
                        metadata=dict(channel.metadata), schema_id=sid)
                local[channel.id] = channel_ids[ckey]
            self._local.append(local)

    @property
    def damage(self) -> str | None:
        for path, source in zip(self._paths(), self.files):
            if source.damage:
                return f"{Path(path).name}: {source.damage}"
        return None

    def _paths(self):
        return [s.path for s in self.files]

    def topics(self) -> list[TopicInfo]:
        counts: dict[int, int | None] = {}
        for source, local in zip(self.files, self._local):
            stats = source.summary.statistics if source.summary is not None else None
            for cid, ours in local.items():
                here = None if stats is None else int(stats.channel_message_counts.get(cid, 0))
                before = counts.get(ours, 0)
                counts[ours] = None if here is None or before is None else before + here
        out = []
        for cid, channel in self.channels.items():
            schema = self.schemas.get(channel.schema_id)
            out.append(TopicInfo(channel.topic, schema.name if schema is not None else "", channel.message_encoding,
                                 counts.get(cid)))
        return out

    @property
    def time_range_ns(self) -> tuple[int, int] | None:
        ranges = [(s.summary.statistics.message_start_time, s.summary.statistics.message_end_time)
                  for s in self.files if s.summary is not None and s.summary.statistics is not None
                  and s.summary.statistics.message_count]
        if not ranges:
            return None
        return int(min(r[0] for r in ranges)), int(max(r[1] for r in ranges))

    def batches(self, channel_ids, *, batch_messages: int = BATCH_MESSAGES):
        for source, local in zip(self.files, self._local):
            inverse: dict[int, list[int]] = {}
            for mine, ours in local.items():
                inverse.setdefault(ours, []).append(mine)
            wanted = None if channel_ids is None else [m for c in channel_ids for m in inverse.get(int(c), [])]
            if wanted is not None and not wanted:
                continue
            table = np.zeros(max(local, default=0) + 1, np.int64)
            for mine, ours in local.items():
                table[mine] = ours
            for batch in source.batches(wanted):
                batch.channel_id = table[batch.channel_id]
                yield batch
            if source.damage:  # a salvaged file stops the stream there: later files would not be in order
                return

    def raw_messages(self, channel_ids) -> Iterator[tuple[int, int, bytes]]:
        for batch in self.batches(channel_ids):
            for k in range(len(batch)):
                start = int(batch.offsets[k])
                yield (int(batch.channel_id[k]), int(batch.log_time[k]),
                       batch.buffer[start:start + int(batch.lengths[k])].tobytes())

    def topic_span(self, topics, fallback):
        """(first, last) log time ns of ``topics``' messages, from the first and the last file."""
        return mcap_topic_span([s.path for s in self.files], topics, fallback)

    def close(self):
        pass


def _rosbag2_folder(path) -> Path:
    p = Path(str(path))
    return p.parent if p.name == METADATA else p


def _read_metadata(folder: Path, source: str) -> dict:
    from ruamel.yaml import YAML  # rosbags' own YAML library, so no other dependency

    try:
        data = YAML(typ="safe").load((folder / METADATA).read_text(encoding="utf-8"))
    except OSError as error:
        raise InputError(str(folder / METADATA), None, f"cannot read: {error.strerror}") from None
    except Exception as error:  # ruamel's parser errors: not YAML
        raise InputError(str(folder / METADATA), None, f"malformed YAML: {error}") from None
    info = data.get("rosbag2_bagfile_information") if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise InputError(source, METADATA, "expected a 'rosbag2_bagfile_information' mapping (is this a rosbag2 "
                         "metadata.yaml?)")
    return info


def open_bag(path, *, salvage: bool = False):
    """The message log of the bag at ``path`` (see the module docstring). Raises :class:`InputError`
    saying what was found and what to do for anything that is not a readable bag."""
    source = str(path)
    kind = bag_kind(path)
    if kind is None:
        p = Path(source)
        if p.is_dir():
            inside = sorted(c.name for c in p.iterdir() if c.suffix.lower() in (".mcap", ".db3", ".bag"))
            hint = (f"; it holds {', '.join(inside[:3])}{' …' if len(inside) > 3 else ''}: give one of those files"
                    if inside else "")
            raise InputError(source, None, f"a folder without {METADATA}: not a rosbag2 bag (give the bag's folder, "
                             f"its {METADATA}, a .db3, .bag or .mcap file, or a CSV){hint}")
        raise InputError(source, None, f"not a bag (expected a rosbag2 folder, its {METADATA}, .db3 or .bag)")
    if kind == "rosbag2":
        folder = _rosbag2_folder(path)
        info = _read_metadata(folder, source)
        storage = str(info.get("storage_identifier", ""))
        files = [folder / str(f) for f in info.get("relative_file_paths") or []]
        if not files:
            raise InputError(source, METADATA, "lists no storage files ('relative_file_paths' is empty)")
        missing = [f.name for f in files if not f.is_file()]
        if missing:
            raise InputError(source, METADATA, f"lists file(s) that are not in the folder: {', '.join(missing)} "
                             "(was the bag copied only in part?)")
        if info.get("compression_mode") and str(info.get("compression_mode")).upper() not in ("", "NONE"):
            raise InputError(source, METADATA, f"the bag is compressed file by file ({info.get('compression_mode')}, "
                             f"{info.get('compression_format')}); decompress it first, e.g. `ros2 bag convert`")
        if storage == "mcap":
            return _McapSequence(source, files, salvage=salvage)
        if storage == "sqlite3":
            return _RosbagsLog(source, "rosbag2", salvage=salvage)
        raise InputError(source, METADATA, f"storage '{storage}' is not supported (expected mcap or sqlite3)")
    return _RosbagsLog(source, kind, salvage=salvage)


def _open_rosbags(path: str, kind: str):
    """rosbags' reader for a sqlite3 rosbag2 folder, a lone .db3 or a ROS 1 bag, opened."""
    reader: Any
    try:
        if kind == "ros1":
            from rosbags.rosbag1 import Reader as Ros1Reader

            reader = Ros1Reader(Path(path))
        else:
            from rosbags.rosbag2 import Reader as Ros2Reader

            target = _rosbag2_folder(path) if kind == "rosbag2" else Path(path)
            reader = Ros2Reader(target)
        reader.open()
    except InputError:
        raise
    except Exception as error:  # rosbags' ReaderError and friends: not a bag, damaged, unsupported version
        what = {"ros1": "ROS 1 bag", "db3": "rosbag2 sqlite3 file", "rosbag2": "rosbag2 folder"}[kind]
        raise InputError(path, None, f"cannot read it as a {what}: {error}") from None
    return reader


def _msgdef_text(connection) -> str:
    """The connection's message definition as ``ros2msg`` text, or the standard JointState definition
    (sqlite3 bags before Iron store none; the decoder needs one only for irregular messages)."""
    msgdef = getattr(connection, "msgdef", None)
    text = getattr(msgdef, "data", msgdef)  # rosbags ≥ 0.10: a MessageDefinition; before: the text
    if isinstance(text, str) and text.strip() and getattr(getattr(msgdef, "format", None), "name", "MSG") == "MSG":
        return text
    return JOINT_STATE_MSGDEF


def _typestore_for(connections):
    """A rosbags type store that knows every message type of a ROS 1 bag (from the bag's own
    definitions), for converting its messages to CDR."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    types: dict = {}
    for connection in connections:
        text = getattr(connection.msgdef, "data", connection.msgdef)
        try:
            types.update(get_types_from_msg(text, connection.msgtype))
        except Exception:  # noqa: BLE001 - a definition rosbags cannot parse: the store's own is used
            continue
    try:
        store.register(types)
    except Exception:  # noqa: BLE001 - types already known (and equal) to the store
        pass
    return store


def _ros2_typestore(connections):
    """A rosbags type store of ROS 2's standard messages (the latest distribution's), with the bag's
    own definitions where it stores them."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.LATEST)
    types: dict = {}
    for connection in connections:
        text = getattr(connection.msgdef, "data", connection.msgdef)
        if not (isinstance(text, str) and text.strip()) or connection.msgtype in store.types:
            continue
        try:
            types.update(get_types_from_msg(text, connection.msgtype))
        except Exception:  # noqa: BLE001 - a definition rosbags cannot parse: the type stays unknown
            continue
    try:
        store.register(types)
    except Exception:  # noqa: BLE001 - types already known (and equal) to the store
        pass
    return store


# ----- a bag's robot description ------------------------------------------------------------------


def _cdr_string(data: bytes) -> str:
    """A ``std_msgs/msg/String`` from its CDR bytes: a 4-byte header, uint32 length with the NUL, the text."""
    if len(data) < 8:
        raise ValueError("too short for a std_msgs/msg/String")
    little = data[1] == 1
    length = int.from_bytes(data[4:8], "little" if little else "big")
    text = data[8:8 + length]
    if len(text) != length:
        raise ValueError("the string runs past the message")
    return text.rstrip(b"\0").decode("utf-8")


def robot_description(log, *, topic: str = ROBOT_DESCRIPTION) -> str | None:
    """The URDF text of the first message on ``topic`` (``std_msgs/msg/String``) in a message log
    (a bag, or an :class:`McapSource`), or None when the log has no such topic."""
    ids = [cid for cid, channel in log.channels.items() if channel.topic == topic]
    if not ids:
        return None
    schema = log.schemas.get(log.channels[ids[0]].schema_id)
    name = schema.name if schema is not None else ""
    if name not in (STRING, "std_msgs/String"):
        raise InputError(log.path, f"topic {topic}", f"carries {name or 'no schema'}, expected {STRING}")
    encoding = log.channels[ids[0]].message_encoding
    for _, _, data in _first_messages(log, ids):
        try:
            if encoding == "json":
                import json

                return str(json.loads(data)["data"])
            return _cdr_string(data)
        except (ValueError, KeyError, UnicodeDecodeError) as error:
            raise InputError(log.path, f"topic {topic}", f"unreadable robot description: {error}") from None
    return None


def _first_messages(log, ids):
    raw = getattr(log, "raw_messages", None)
    if raw is not None:
        yield from raw(ids)
        return
    for batch in log.batches(ids):  # an McapSource
        for k in range(len(batch)):
            start = int(batch.offsets[k])
            yield int(batch.channel_id[k]), int(batch.log_time[k]), batch.buffer[start:start + int(batch.lengths[k])
                                                                                  ].tobytes()


def read_bag_chunks(path, *, salvage: bool = False, **options):
    """The JointState motion in a bag as :class:`~rnecli.trajectory.Trajectory` chunks: the MCAP
    reader's (:func:`~rnecli.io.mcap.read_mcap_chunks`, same options) on the bag's message log."""
    from .mcap import read_mcap_chunks

    log = open_bag(path, salvage=salvage)
    return read_mcap_chunks(path, source=log, salvage=salvage, **options)


def open_log_for_description(path):
    """The message log at ``path`` (a bag, or an MCAP file) opened to look for its robot description."""
    if Path(str(path)).suffix.lower() == ".mcap":
        from .mcap import McapSource

        if not Path(str(path)).is_file():
            raise InputError(str(path), None, "no such file")
        return McapSource(path)
    if not Path(str(path)).exists():
        raise InputError(str(path), None, "no such file or folder")
    return open_bag(path)


# ----- ROS 1 JointState → CDR, many messages at a time -----------------------------------------------


def _ros1_layout(data: bytes):
    """(frame id, names, [(offset, count) of position, velocity, effort]) of one ROS 1 JointState:
    little endian, no alignment; uint32 seq, uint32 secs, uint32 nsecs, string frame_id (uint32
    length, bytes), string[] name, then three float64[] (uint32 count, values)."""
    import struct

    position = 12

    def uint32():
        nonlocal position
        (value,) = struct.unpack_from("<I", data, position)
        position += 4
        return value

    def string():
        nonlocal position
        length = uint32()
        text = data[position:position + length]
        if len(text) != length:
            raise ValueError("string runs past the message")
        position += length
        return text.decode("utf-8")

    frame_id = string()
    names = tuple(string() for _ in range(uint32()))
    arrays = []
    for _ in range(3):
        count = uint32()
        arrays.append((position, count))
        position += 8 * count
    if position != len(data):
        raise ValueError("message length does not match its fields")
    return frame_id, names, arrays


def _rows_of(buffer: np.ndarray, offsets: np.ndarray, size: int) -> np.ndarray:
    """(n, size) uint8: the ``size`` bytes at each of ``offsets`` in ``buffer`` (a strided view when
    they are evenly spaced, as same-size messages gathered back to back are)."""
    steps = np.diff(offsets)
    if len(offsets) > 1 and steps[0] >= size and np.all(steps == steps[0]):
        start = int(offsets[0])
        view = buffer[start:start + int(steps[0]) * (len(offsets) - 1) + size]
        return np.lib.stride_tricks.as_strided(view, shape=(len(offsets), size), strides=(int(steps[0]), 1),
                                               writeable=False)
    return buffer[offsets[:, None] + np.arange(size)[None, :]]


def ros1_joint_states_to_cdr(batch, joint_state: np.ndarray, convert_one, *, templates_per_length: int = 8):
    """``batch`` (a :class:`MessageBatch` of ROS 1 messages) with the rows where ``joint_state`` is
    true converted to ROS 2 CDR JointStates without a Python loop per message: messages are grouped
    by length, one of each group is parsed into a layout, every message whose bytes other than seq,
    stamp and values equal it is converted as a column block (stamps and float64 arrays copied into a
    tiled CDR template, :func:`~rnecli.io.jointstate.encode_joint_states`). The rest (other types,
    irregular messages) go through ``convert_one(row) -> bytes``."""
    from .jointstate import encode_joint_states

    n = len(batch)
    converted: list = [None] * n  # per row: (group matrix, row in it) or bytes
    blocks = []
    rows_left = np.flatnonzero(joint_state)
    lengths = batch.lengths
    for size in np.unique(lengths[rows_left]):
        rows = rows_left[lengths[rows_left] == size]
        for _ in range(templates_per_length):
            if not len(rows):
                break
            first = int(batch.offsets[rows[0]])
            data = batch.buffer[first:first + int(size)].tobytes()
            try:
                frame_id, names, arrays = _ros1_layout(data)
            except (ValueError, UnicodeDecodeError, Exception):  # noqa: BLE001 - irregular: one by one below
                break
            matrix = _rows_of(batch.buffer, batch.offsets[rows], int(size))
            fixed = np.ones(int(size), bool)
            fixed[0:12] = False  # seq and stamp
            for offset, count in arrays:
                fixed[offset:offset + 8 * count] = False
            template = np.frombuffer(data, np.uint8)
            same = np.all(matrix[:, fixed] == template[fixed], axis=1)
            group, matrix = rows[same], matrix[same]
            secs = np.ascontiguousarray(matrix[:, 4:8]).view("<u4").reshape(-1).astype(np.int64)
            nsecs = np.ascontiguousarray(matrix[:, 8:12]).view("<u4").reshape(-1).astype(np.int64)
            values = [np.ascontiguousarray(matrix[:, o:o + 8 * c]).view("<f8").reshape(len(group), c) if c else None
                      for o, c in arrays]
            if len(names) and any(v is not None and v.shape[1] != len(names) for v in values):
                break  # counts that do not match the names: the decoder's per-message checks will say so
            encoded = encode_joint_states(secs * 1_000_000_000 + nsecs, names, *values, frame_id=frame_id)
            blocks.append((group, encoded))
            rows = rows[~same]
        for row in rows:
            converted[int(row)] = bytes(convert_one(int(row)))
    for row in np.flatnonzero(~joint_state):
        converted[int(row)] = bytes(convert_one(int(row)))
    if len(blocks) == 1 and len(blocks[0][0]) == n:  # the usual case: one layout throughout, in order
        group, encoded = blocks[0]
        if np.array_equal(group, np.arange(n)):
            width = encoded.shape[1]
            return type(batch)(batch.channel_id, batch.log_time, batch.publish_time, batch.sequence,
                               np.ascontiguousarray(encoded).reshape(-1), np.arange(n, dtype=np.int64) * width,
                               np.full(n, width, np.int64))
    out_lengths = np.zeros(n, np.int64)
    for group, encoded in blocks:
        out_lengths[group] = encoded.shape[1]
    loose = [k for k in range(n) if converted[k] is not None]
    for k in loose:
        out_lengths[k] = len(converted[k])
    offsets = np.zeros(n, np.int64)
    np.cumsum(out_lengths[:-1], out=offsets[1:])
    buffer = np.empty(int(out_lengths.sum()), np.uint8)
    for group, encoded in blocks:
        buffer[offsets[group][:, None] + np.arange(encoded.shape[1])[None, :]] = encoded
    for k in loose:
        buffer[offsets[k]:offsets[k] + out_lengths[k]] = np.frombuffer(converted[k], np.uint8)
    return type(batch)(batch.channel_id, batch.log_time, batch.publish_time, batch.sequence, buffer, offsets,
                       out_lengths)


# ----- where a topic's messages start and end (for rnecli info) ---------------------------------------


def first_and_last(read, end_ns):
    """(first, last) log time of ``read(since) -> iterator of log times from since`` (None: from the
    start): the first message, then the last one found in windows before ``end_ns`` that double
    until one holds a message. None without messages. Reads little of an indexed file."""
    first = next(iter(read(None)), None)
    if first is None:
        return None
    window = 1_000_000_000
    last = None
    while last is None:
        since = max(int(first), int(end_ns) - window)
        for time in read(since):
            last = time
        if since <= first:
            break
        window *= 2
    return int(first), int(last if last is not None else first)


def mcap_topic_span(paths, topics, fallback):
    """(first, last) log time ns of ``topics``' messages in MCAP files ``paths`` (in order, e.g. a
    rosbag2 folder's split files), through the mcap library's indexed reader; ``fallback`` (the
    log's span) when they have none."""
    import inspect

    from mcap.reader import McapReader, make_reader

    # mcap ≥ 1.3 names the bound starting_at (start_time is deprecated there); older versions only start_time.
    bound = "starting_at" if "starting_at" in inspect.signature(McapReader.iter_messages).parameters else "start_time"

    def reader(files):
        def read(since):
            for path in files:
                with open(path, "rb") as handle:
                    for _, _, message in make_reader(handle).iter_messages(topics=list(topics), **{bound: since}):
                        yield message.log_time
        return read
    first = first_and_last(reader(paths), fallback[1])
    if first is None:
        return fallback
    last = first_and_last(reader(list(paths)[-1:]), fallback[1]) if len(paths) > 1 else first
    return first[0], (last or first)[1]
