"""One channel for everything rnecli prints on standard error: warnings, notes, the progress line.

Why one channel: a progress line is redrawn in place (``\\r``), so anything else written while it is
shown would land on its line. :func:`emit` clears the line first and redraws it after, and every
message of a run goes through it. The channel also holds the run's verbosity: under ``--quiet``
(:func:`configure` with ``quiet=True``) :func:`warn` and :func:`note` print nothing, while
:func:`emit` (errors, ``--fail-on-limit`` violations) still does; ``--verbose`` turns :func:`detail`
on. Colour: rnecli writes none itself, and :func:`colour_allowed` (standard error is a terminal and
``NO_COLOR`` is unset or empty, https://no-color.org) decides for the libraries that would (Rerun's
Rust log, see :func:`quiet_rerun_log`). Cheap to import (standard library only).

Only the command line calls :func:`configure` (it changes this process's environment for Rerun);
a library user's process keeps its own settings.
"""

from __future__ import annotations

import os
import sys
from typing import IO, Protocol


class ProgressLine(Protocol):
    """What the channel needs of a progress line: clear it and draw it again."""

    def clear(self) -> None: ...

    def redraw(self) -> None: ...


class _State:
    quiet = False
    verbose = False
    progress: ProgressLine | None = None


_state = _State()


def configure(*, quiet: bool = False, verbose: bool = False) -> None:
    """The run's verbosity (the command line calls this once, before any work)."""
    _state.quiet = bool(quiet)
    _state.verbose = bool(verbose) and not quiet
    quiet_rerun_log(quiet)


def is_quiet() -> bool:
    return _state.quiet


def is_verbose() -> bool:
    return _state.verbose


def colour_allowed(stream: IO | None = None) -> bool:
    """Colour escape codes may be written to ``stream`` (default standard error): it is a terminal
    and ``NO_COLOR`` is unset or empty."""
    stream = stream if stream is not None else sys.stderr
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):
        tty = False
    return tty and not os.environ.get("NO_COLOR")


#: Rerun's Rust log filter when the user set none: its URDF importer's warnings (a mesh it cannot
#: resolve) are said by rnecli itself, in its own words and through this channel (see
#: :func:`rnecli.recording.scene.missing_meshes`), so the importer's own lines are left out.
RERUN_LOG_FILTER = "warn,re_importer=error"


def quiet_rerun_log(quiet: bool) -> None:
    """Set Rerun's Rust log (its ``WARN re_importer…`` lines) before the SDK starts, which reads
    ``RUST_LOG`` (the level filter) and ``NO_COLOR`` (its tracing log colours by default, even into
    a pipe) when it sets up its logging. ``quiet``: errors only; otherwise :data:`RERUN_LOG_FILTER`
    unless ``RUST_LOG`` is set. Colour: only as :func:`colour_allowed` says."""
    if quiet:
        os.environ["RUST_LOG"] = "error"
    elif not os.environ.get("RUST_LOG"):
        os.environ["RUST_LOG"] = RERUN_LOG_FILTER
    if not colour_allowed():
        os.environ["NO_COLOR"] = "1"


def before_rerun_import() -> None:
    """Quiet the Rerun Python SDK's own warnings too (its ``rerun`` logger) when the run is quiet:
    called where the SDK is imported, so that a run without a recording does not import ``logging``
    (~7 ms of a small run)."""
    if _state.quiet:
        import logging

        logging.getLogger("rerun").setLevel(logging.ERROR)


def attach_progress(line: ProgressLine | None) -> None:
    """The progress line now shown (None: none). Messages are written around it."""
    _state.progress = line


def detach_progress(line: ProgressLine) -> None:
    if _state.progress is line:
        _state.progress = None


def emit(text: str) -> None:
    """Write ``text`` (one or more lines) on standard error whatever the verbosity, never on the
    progress line's line."""
    line = _state.progress
    if line is not None:
        line.clear()
    stream = sys.stderr
    stream.write(text if text.endswith("\n") else text + "\n")
    stream.flush()
    if line is not None:
        line.redraw()


def note(text: str) -> None:
    """An informational message (summaries, 'wrote …'): not under ``--quiet``."""
    if not _state.quiet:
        emit(text)


def warn(message: str) -> None:
    """``rnecli: warning: message``, not under ``--quiet``."""
    if not _state.quiet:
        emit(f"rnecli: warning: {message}")


def detail(message: str) -> None:
    """``rnecli: message``, only with ``--verbose``."""
    if _state.verbose:
        emit(f"rnecli: {message}")
