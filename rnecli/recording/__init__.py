"""Rerun recordings of a torque run: the robot moving, and its joint series over time.

What a recording holds, on one ``time`` timeline (s, relative to the trajectory's own clock):

* the robot (:mod:`.scene`): its URDF visuals (rerun's URDF loader) or generated link lines, posed
  from q at most ``max_rate`` times per second of trajectory time; optionally the joint reaction
  wrenches as arrows in the child link frames;
* per-joint scalar series named like the CSV output's columns (:mod:`.recorder`): position, velocity,
  acceleration, computed effort, measured effort and residual, friction, ±effort limits;
* ``/summary``, a static Markdown document (:mod:`.summary`): robot, gravity, friction, derivatives, peaks;
* a default layout (:mod:`.layout`): the robot and the summary; one effort plot per joint; one plot
  per quantity with every joint.

The public face: :class:`RerunRecorder` (a run observer; it writes its file atomically) and, from
:mod:`.viewer`, :class:`ViewerUnavailableError` and the viewer look-ups. rerun-sdk is imported only
when a recorder is made.
"""

from __future__ import annotations

from .recorder import RerunRecorder, time_buckets
from .scene import missing_meshes
from .sdk import MIN_RERUN_VERSION
from .viewer import ViewerUnavailableError, viewer_executable, viewer_problem

__all__ = ["MIN_RERUN_VERSION", "RerunRecorder", "ViewerUnavailableError", "missing_meshes", "time_buckets",
           "viewer_executable", "viewer_problem"]
