"""Writing MCAP files fast: Message records laid out with numpy, a whole chunk at a time.

:class:`McapFileWriter` takes messages already laid out as Message records (one uint8 buffer) and
writes them as zstd-compressed chunks with CRCs and message indexes, then a summary (schemas,
channels, statistics, chunk and metadata indexes) and the footer. :func:`layout_records` lays out
variable-size payloads (JSON); :func:`batch_records` re-lays records read from another file (copying
an input in). What the messages say is :mod:`.results`' business. Times are int64 ns.
"""

from __future__ import annotations

import struct
import zlib
from typing import TYPE_CHECKING

import numpy as np

from .records import (MAGIC, OP_CHANNEL, OP_CHUNK, OP_CHUNK_INDEX, OP_FOOTER, OP_MESSAGE, OP_MESSAGE_INDEX,
                      OP_METADATA_INDEX, OP_SCHEMA, OP_STATISTICS, MessageBatch)

if TYPE_CHECKING:
    from mcap.records import Channel, ChunkIndex, MetadataIndex, Schema

_RECORD_HEADER = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                           ("log_time", "<u8"), ("publish_time", "<u8")])  # 31 bytes, packed
assert _RECORD_HEADER.itemsize == 31


class McapFileWriter:
    """A minimal, fast MCAP writer: chunks are handed over as whole record buffers built with numpy.

    Everything goes to ``handle`` (a binary file); summary with schemas, channels, statistics,
    chunk and metadata indexes, and CRCs of every chunk's records and of the summary (the optional
    whole-data-section CRC is left at 0, as the mcap library's writer does by default)."""

    def __init__(self, handle, *, compression: str = "zstd", chunk_bytes: int = 1 << 20):
        self.handle = handle
        self.position = 0
        self.compression = compression
        self.chunk_bytes = chunk_bytes
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunk_indexes: list[ChunkIndex] = []
        self.metadata_indexes: list[MetadataIndex] = []
        self.message_count = 0
        self.channel_counts: dict[int, int] = {}
        self.start_time: int | None = None  # ns, of the messages written so far
        self.end_time: int | None = None
        if compression == "zstd":
            import zstandard
            self._compressor = zstandard.ZstdCompressor(level=1)  # ~2× faster than 3, a few % larger

    def _write(self, data) -> None:
        self.handle.write(data)
        self.position += len(data)

    def _record(self, record) -> tuple[int, int]:
        """Write one record (an mcap.records object); returns (its offset, its length)."""
        from mcap.data_stream import RecordBuilder
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        at = self.position
        self._write(data)
        return at, len(data)

    def start(self, profile: str, library: str) -> None:
        from mcap.records import Header
        self._write(MAGIC)
        self._record(Header(profile=profile, library=library))

    def add_schema(self, name: str, encoding: str, data: bytes, schema_id: int | None = None) -> int:
        from mcap.records import Schema
        schema_id = schema_id or max(self.schemas, default=0) + 1
        self.schemas[schema_id] = Schema(id=schema_id, name=name, encoding=encoding, data=data)
        self._record(self.schemas[schema_id])
        return schema_id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int, metadata=None) -> int:
        from mcap.records import Channel
        channel_id = max(self.channels, default=0) + 1
        self.channels[channel_id] = Channel(id=channel_id, topic=topic, message_encoding=message_encoding,
                                            schema_id=schema_id, metadata=dict(metadata or {}))
        self._record(self.channels[channel_id])
        return channel_id

    def add_metadata(self, name: str, data: dict) -> None:
        from mcap.records import Metadata, MetadataIndex
        at, length = self._record(Metadata(name=name, metadata={str(k): str(v) for k, v in data.items()}))
        self.metadata_indexes.append(MetadataIndex(offset=at, length=length, name=name))

    def write_records(self, records: np.ndarray, channel: np.ndarray, log_time: np.ndarray,
                      offsets: np.ndarray) -> None:
        """Messages already laid out as Message records (``records`` uint8) into chunks of about
        ``chunk_bytes``; ``offsets`` are each record's start, in order, ``channel``/``log_time`` theirs."""
        self.write_laid_out(len(records), channel, log_time, offsets, lambda start, stop: records[start:stop])

    def write_laid_out(self, size: int, channel: np.ndarray, log_time: np.ndarray, offsets: np.ndarray,
                       read) -> None:
        """As :meth:`write_records` for ``size`` bytes of records that are not in memory as a whole:
        ``read(start, stop)`` gives the bytes ``[start, stop)`` (a whole chunk's, about
        ``chunk_bytes``), used at once (it may be a buffer that the next call overwrites). Why: a
        caller that lays records out one chunk's worth at a time keeps them in a small reused
        buffer, hot in cache for the CRC and the compressor, instead of first writing (and
        page-faulting in) hundreds of MB; the chunks, hence the bytes, are the same either way."""
        n = len(offsets)
        if n == 0:
            return
        ends = np.append(offsets[1:], size)
        cut = [0]
        # Chunk boundaries every ~chunk_bytes of records (whole records only).
        boundaries = np.searchsorted(offsets, np.arange(self.chunk_bytes, size, self.chunk_bytes))
        for b in np.unique(boundaries):
            if cut[-1] < b < n:
                cut.append(int(b))
        cut.append(n)
        for a, b in zip(cut[:-1], cut[1:]):
            start, stop = int(offsets[a]), int(ends[b - 1])
            self._chunk(read(start, stop), channel[a:b], log_time[a:b], offsets[a:b] - start)

    def _chunk(self, records: np.ndarray, channel, log_time, offsets) -> None:
        from mcap.records import ChunkIndex
        data = np.ascontiguousarray(records).data  # a memoryview, no copy: zstd and crc32 read the buffer
        crc = zlib.crc32(data)
        compressed = self._compressor.compress(data) if self.compression == "zstd" else data
        start, end = int(log_time.min()), int(log_time.max())
        name = self.compression.encode()
        head = struct.pack("<BQQQQI", OP_CHUNK, 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed), start, end,
                           len(data), crc) + struct.pack("<I", len(name)) + name + struct.pack("<Q", len(compressed))
        chunk_at = self.position
        self._write(head)
        self._write(compressed)
        chunk_length = self.position - chunk_at
        index_offsets = {}
        index_at = self.position
        for channel_id in np.unique(channel):
            mine = channel == channel_id
            entries = np.empty((int(mine.sum()), 2), "<u8")
            entries[:, 0] = log_time[mine]
            entries[:, 1] = offsets[mine]
            body = entries.tobytes()
            index_offsets[int(channel_id)] = self.position
            self._write(struct.pack("<BQHI", OP_MESSAGE_INDEX, 2 + 4 + len(body), int(channel_id), len(body)) + body)
            self.channel_counts[int(channel_id)] = self.channel_counts.get(int(channel_id), 0) + int(mine.sum())
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_at, chunk_length=chunk_length,
            message_index_offsets=index_offsets, message_index_length=self.position - index_at,
            compression=self.compression, compressed_size=len(compressed), uncompressed_size=len(data)))
        self.message_count += len(offsets)
        self.start_time = start if self.start_time is None else min(self.start_time, start)
        self.end_time = end if self.end_time is None else max(self.end_time, end)

    def finish(self) -> None:
        from mcap.data_stream import RecordBuilder
        from mcap.records import DataEnd, Statistics, SummaryOffset

        self._record(DataEnd(data_section_crc=0))  # 0 = not computed (optional); chunk and summary CRCs are written
        summary_start = self.position
        builder = RecordBuilder()
        offsets = []

        def group(opcode, records):
            if not records:
                return
            at = builder.count
            for record in records:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + at,
                                         group_length=builder.count - at))
        group(OP_SCHEMA, list(self.schemas.values()))
        group(OP_CHANNEL, list(self.channels.values()))
        group(OP_STATISTICS, [Statistics(message_count=self.message_count, schema_count=len(self.schemas),
                                         channel_count=len(self.channels), attachment_count=0,
                                         metadata_count=len(self.metadata_indexes),
                                         chunk_count=len(self.chunk_indexes),
                                         message_start_time=self.start_time or 0, message_end_time=self.end_time or 0,
                                         channel_message_counts=dict(self.channel_counts))])
        group(OP_CHUNK_INDEX, self.chunk_indexes)
        group(OP_METADATA_INDEX, self.metadata_indexes)
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        footer_head = struct.pack("<BQQQ", OP_FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(summary)
        self._write(footer_head + struct.pack("<I", crc))
        self._write(MAGIC)


def layout_records(blocks, log_time: np.ndarray, sequence_start: int = 0):
    """Message records for ``n`` samples × K channels of variable-size payloads (JSON), sample-major
    (each sample's messages together, in block order). ``blocks``: (channel_id, list of n bytes).
    Returns (records uint8, channel, log_time, offsets). (CDR goes the row-template way instead.)"""
    n = len(log_time)
    K = len(blocks)
    sizes = np.empty((n, K), np.int64)
    for k, (_, payloads) in enumerate(blocks):
        sizes[:, k] = 31 + np.array([len(p) for p in payloads], np.int64)
    flat_sizes = sizes.reshape(-1)
    offsets = np.concatenate([[0], np.cumsum(flat_sizes)[:-1]]).astype(np.int64)
    channel = np.tile(np.array([b[0] for b in blocks], np.int64), n)
    times = np.repeat(np.asarray(log_time, np.int64), K)
    header = np.empty(n * K, _RECORD_HEADER)
    header["opcode"] = OP_MESSAGE
    header["length"] = flat_sizes - 9
    header["channel"] = channel
    header["sequence"] = np.repeat((sequence_start + np.arange(n)) % (1 << 32), K)
    header["log_time"] = times
    header["publish_time"] = times
    heads = header.view(np.uint8).reshape(n * K, 31)
    parts = []
    for i in range(n):
        for k, (_, payloads) in enumerate(blocks):
            parts.append(heads[i * K + k].tobytes())
            parts.append(payloads[i])
    return np.frombuffer(b"".join(parts), np.uint8), channel, times, offsets


def batch_records(batch: MessageBatch, channel_map: dict):
    """Re-lay a :class:`MessageBatch` as Message records with channel ids mapped by ``channel_map``."""
    n = len(batch)
    sizes = 31 + batch.lengths
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    records = np.empty(int(sizes.sum()), np.uint8)
    channel = np.array([channel_map[int(c)] for c in batch.channel_id], np.int64)
    header = np.empty(n, _RECORD_HEADER)
    header["opcode"] = OP_MESSAGE
    header["length"] = sizes - 9
    header["channel"] = channel
    header["sequence"] = batch.sequence
    header["log_time"] = batch.log_time
    header["publish_time"] = batch.publish_time
    records[offsets[:, None] + np.arange(31)[None, :]] = header.view(np.uint8).reshape(n, 31)
    total = int(batch.lengths.sum())
    if total:
        # Byte k of the payloads goes from buffer[src + j] to records[dst + j]: one gather for all.
        shift = np.repeat(batch.offsets - np.concatenate([[0], np.cumsum(batch.lengths)[:-1]]), batch.lengths)
        source = np.arange(total) + shift
        destination = np.arange(total) + np.repeat(offsets + 31 - np.concatenate([[0], np.cumsum(batch.lengths)[:-1]]),
                                                   batch.lengths)
        records[destination] = batch.buffer[source]
    return records, channel, batch.log_time, offsets
