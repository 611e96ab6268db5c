"""Finding and starting a Rerun viewer: its executable, whether a window can open here, and spawning
it so that a recording streams to it (rerun's default gRPC port: a viewer already running is reused).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from .sdk import first_line

VIEWER_PORT = 9876  # rerun's default gRPC port


class ViewerUnavailableError(RuntimeError):
    """``spawn=True`` but no Rerun viewer can be started here (no executable, or no display)."""


def viewer_executable() -> str | None:
    """The Rerun viewer executable: ``rerun`` on PATH, else the one the rerun-sdk wheel ships."""
    found = shutil.which("rerun")
    if found:
        return found
    import importlib.util
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        candidate = Path(spec.origin).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if candidate.is_file():
            return str(candidate)
    return None


def viewer_problem() -> str | None:
    """Why a viewer window cannot be opened here, or ``None`` when it can."""
    if viewer_executable() is None:
        return "no Rerun viewer executable found (install it with: pip install rerun-sdk)"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display to open a window on (neither DISPLAY nor WAYLAND_DISPLAY is set)"
    return None


def port_open(port: int, host: str = "127.0.0.1") -> bool:
    """Whether something accepts TCP connections at ``host:port`` (within 1 s)."""
    import socket
    try:
        with socket.create_connection((host, port), timeout=1.0):
            return True
    except OSError:
        return False


def spawn_viewer(rr, recording):
    """Start a viewer for ``recording`` (a ``rr.RecordingStream``) and return the sink that streams to
    it. Raises :class:`ViewerUnavailableError` when it cannot start or exits at once."""
    try:
        rr.spawn(port=VIEWER_PORT, connect=False, executable_path=viewer_executable(), recording=recording)
    except RuntimeError as error:
        raise ViewerUnavailableError(f"cannot start the Rerun viewer: {first_line(error)}") from None
    if not port_open(VIEWER_PORT):
        raise ViewerUnavailableError(
            "cannot start the Rerun viewer: it exited before accepting connections (its own "
            "messages above say why); write a file with --rerun FILE.rrd instead")
    return rr.GrpcSink(f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy")
