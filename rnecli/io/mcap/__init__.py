"""MCAP in and out: JointState logs (ROS 2 bags, Foxglove, JSON) to trajectories, results to MCAP.

The public face of the MCAP format; its parts, each importing only those above it:

* :mod:`.records` — the record layer: opcodes, Message records in bulk (:class:`MessageBatch`), chunk
  decompression, and :class:`McapSource` (an open file: schemas, channels, batches; salvage).
* :mod:`.topics` — which channels hold joint states and which to read (:func:`select_channels`).
* :mod:`.reader` — decoding, merging by time stamp within a reorder window, :func:`read_mcap_chunks`
  and what it dropped (:class:`ReadStats`).
* :mod:`.writer` — :class:`McapFileWriter`, chunks of records laid out with numpy, indexes, summary.
* :mod:`.results` — :class:`McapResultWriter`: torque results as JointState/WrenchStamped messages.

Times are int64 ns in the file; chunks carry them as ``time_ns`` and ``time`` (s since the first
sample). The default topics, reorder window and chunk size are in :mod:`rnecli.defaults`.
"""

from __future__ import annotations

from .reader import ReadStats, read_mcap_chunks
from .records import MAGIC, McapSource, MessageBatch
from .results import ROS2_QOS_PROFILES, McapResultWriter
from .topics import select_channels
from .writer import McapFileWriter, batch_records, layout_records

__all__ = ["MAGIC", "McapFileWriter", "McapResultWriter", "McapSource", "MessageBatch", "ROS2_QOS_PROFILES",
           "ReadStats", "batch_records", "layout_records", "read_mcap_chunks", "select_channels"]
