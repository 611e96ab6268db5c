"""The recording's ``/summary`` document (Markdown, static): the run (robot, trajectory, gravity,
friction, derivatives, loads), each joint's peak |τ| against its limit, and what the recording holds.
Units: τ in N·m or N, gravity in m/s², times in s, arrow scales in m/N and m/(N·m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..model import RobotModel

GEOMETRY_LABELS = {"urdf": "URDF visual geometry (rerun's URDF loader)",
                   "generated": "generated link lines (no usable URDF visuals)"}


@dataclass(frozen=True)
class RecordingContents:
    """What a recording holds, for its summary: how the robot is drawn (``"urdf"`` | ``"generated"``),
    how many poses at most ``max_rate`` per s of trajectory time, how many samples per scalar series
    (every ``decimate``-th), whether measured efforts were there, and the arrow scales when the joint
    reaction wrenches are drawn (``None`` when not)."""

    geometry: str
    poses: int
    max_rate: float
    series_samples: int
    decimate: int
    measured: bool
    wrench_scales: tuple[float, float] | None  # (m/N, m/(N·m))


def summary_markdown(model: RobotModel, robot_path: Path, summary, contents: RecordingContents) -> str:
    """The summary document of a run (``summary``: a :class:`rnecli.run.RunSummary`)."""
    info = summary.info
    lines = [f"# rnecli torques: {info.robot if info else robot_path.name}", "",
             f"- robot: `{robot_path.name}` ({model.name}), {model.dof} degrees of freedom, "
             f"total mass {model.total_mass:.6g} kg",
             f"- trajectory: `{info.trajectory}`, {summary.samples} samples over {summary.duration:.6g} s",
             f"- gravity: ({', '.join(f'{g:g}' for g in info.gravity)}) m/s²",
             f"- friction: {'on (viscous + Coulomb)' if info.friction else 'off'}",
             f"- derivatives: {info.derivatives}"]
    if info.params:
        lines.append(f"- parameter file: `{info.params}`")
    for w in info.external_wrenches:
        lines.append(f"- external wrench on `{w['link']}`: force {w['force']} N, moment {w['moment']} N·m")
    lines += ["", "| joint | peak abs effort | at t (s) | effort limit | peak / limit |", "|---|---|---|---|---|"]
    limits = model.effort_limit[model.independent]
    prismatic = model.is_prismatic[model.independent]
    for k, name in enumerate(summary.joint_names):
        unit = "N" if prismatic[k] else "N·m"
        limit = limits[k]
        ratio = f"{summary.peak_abs_effort[k] / limit:.1%}" if math.isfinite(limit) and limit > 0 else "-"
        lines.append(f"| {name} | {summary.peak_abs_effort[k]:.6g} {unit} | {summary.peak_time[k]:.6g} | "
                     f"{'-' if not math.isfinite(limit) else f'{limit:g} {unit}'} | {ratio} |")
    c = contents
    lines += ["", "## In this recording", "",
              f"- robot drawn with {GEOMETRY_LABELS[c.geometry]}; {c.poses} poses, at most {c.max_rate:g} per s",
              f"- scalar series: {c.series_samples} samples each"
              + (f" (every {c.decimate}th sample)" if c.decimate > 1 else ""),
              "- `/residual/<joint>` = measured − computed effort" if c.measured else
              "- no measured efforts in the input"]
    if c.wrench_scales is not None:
        force_scale, moment_scale = c.wrench_scales
        lines.append(f"- joint reaction wrenches as arrows in the child link frame: force "
                     f"{force_scale:.4g} m/N, moment {moment_scale:.4g} m/(N·m)")
    return "\n".join(lines) + "\n"
