"""Former home of the Rerun recorder, now :mod:`rnecli.recording`: kept only so that imports by the old
name (``from .rerun_log import RerunRecorder, ViewerUnavailableError``) keep working until they are
changed. New code imports :mod:`rnecli.recording`."""

from __future__ import annotations

from .recording import RerunRecorder, ViewerUnavailableError, viewer_executable

__all__ = ["RerunRecorder", "ViewerUnavailableError", "viewer_executable"]
