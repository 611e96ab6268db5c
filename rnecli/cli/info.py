"""``rnecli info``: a robot file's joints, links, masses, limits and model warnings, as tables on
standard output (SI units and radians, as the model holds them); or what a trajectory file or bag
holds (:mod:`rnecli.io.log_info`), matched against a robot when one is given. ``--format json``:
the same as one JSON document."""

from __future__ import annotations

import click

from .. import defaults
from .options import (LogReading, RobotSource, cache_option, format_option, log_reading_options, model_cache,
                      params_option, robot_source_options)

ROBOT_SUFFIXES = (".urdf", ".xml", ".toml", ".xacro")


def _is_robot(path) -> bool:
    return str(path).lower().endswith(ROBOT_SUFFIXES)


def _fmt_limit(value, unit):
    import math
    return "-" if not math.isfinite(value) else f"{value:g} {unit}"


@click.command()
@click.argument("robot", type=click.Path(), metavar="ROBOT|TRAJECTORY")
@click.argument("trajectory", type=click.Path(), required=False, metavar="[TRAJECTORY]")
@params_option()
@robot_source_options()
@log_reading_options()
@format_option("info_format", defaults.INFO_FORMATS, defaults.INFO_FORMAT,
               "text: tables; json: one JSON document (robot, trajectory, or both).")
@cache_option()
@click.pass_context
def info(ctx, robot, trajectory, params, info_format, **_):
    """Describe ROBOT (a .urdf, .xacro or DH .toml): joints, links, masses, limits and model
    warnings; or a TRAJECTORY (CSV, MCAP, rosbag2 folder, .db3, ROS 1 .bag): duration, samples
    and rate, joints found, topics with types and message counts, base/wrench/odometry topics.
    Given both (ROBOT TRAJECTORY), the trajectory's joints are matched against the model's. A bag
    carrying /robot_description alone is matched against its own robot. Logs are described from
    their summaries and indexes (cheap on any length); CSV files are streamed.

    The joint names are the ones trajectory columns must use ('position/<joint>'); the link
    names (bodies and kept fixed frames) are the ones --wrench and payloads take. Warnings flag
    physically impossible data (non-positive mass on a moving body, an inertia that is not
    positive definite or breaks the triangle inequality, zero-length axes, limits of 0);
    `torques`, `retime` and `batch` print them too.

    \b
    Examples:
      rnecli info arm.urdf
      rnecli info puma560.toml --params payload.toml   # with the overrides and payloads applied
      rnecli info arm.urdf rosbag2_2024_05_01/          # what the bag holds, matched to the arm
      rnecli info log.mcap --format json
    """
    import json

    from ..loaders import load_robot

    if trajectory is None and not _is_robot(robot):
        robot, trajectory = None, robot  # one argument, not a robot file: a trajectory
    source = RobotSource.from_params(ctx)
    model = label = None
    if robot is not None:
        robot_file = ctx.with_resource(source.open(robot, None))
        model = load_robot(robot_file.path, params, cache=model_cache(ctx))
        label = robot_file.label
    if trajectory is not None:
        from ..io.log_info import describe_trajectory, format_description

        reading = LogReading.from_params(ctx).reader_options(trajectory)
        if model is None and not trajectory.lower().endswith(".csv"):
            try:  # a bag's own robot, when it has one
                robot_file = ctx.with_resource(source.open(None, trajectory))
                model, label = load_robot(robot_file.path, params, cache=model_cache(ctx)), robot_file.label
            except Exception:  # noqa: BLE001 - none, or unusable: the log is described without a model
                model = None
        description = describe_trajectory(trajectory, model_joints=None if model is None else model.independent_names,
                                          **reading)
        description["robot"] = label
        if info_format == "json":
            click.echo(json.dumps({"trajectory": description, "robot": None if robot is None else
                                   robot_document(model, label)}, indent=2, allow_nan=False))
        else:
            for line in format_description(description, label):
                click.echo(line)
        return
    assert model is not None
    if info_format == "json":
        click.echo(json.dumps({"robot": robot_document(model, label)}, indent=2, allow_nan=False))
        return
    robot = label
    echo = click.echo
    echo(f"robot: {model.name}  ({robot})")
    echo(f"base link: {model.base_link}" + ("  (floating: a URDF floating joint frees it; 6 more DOF from the "
                                             "trajectory's base/… columns)" if model.floating else ""))
    echo(f"degrees of freedom: {model.dof}  (moving joints: {model.n_joints})")
    echo(f"total mass: {model.total_mass:.6g} kg  (moving: {model.mass.sum():.6g} kg, fixed to base: "
         f"{model.base_mass:.6g} kg)")
    echo("")
    rows = []
    for i, name in enumerate(model.joint_names):
        prismatic = model.is_prismatic[i]
        unit = "m" if prismatic else "rad"
        parent = model.base_link if model.parent[i] < 0 else model.link_names[model.parent[i]]
        lo, hi = model.lower[i], model.upper[i]
        rng = "-" if not (abs(lo) < float("inf") or abs(hi) < float("inf")) else f"[{lo:g}, {hi:g}] {unit}"
        kind = model.joint_kinds[i] + ("*" if model.mimic_master[i] >= 0 else "")
        rows.append((name, kind, " ".join(f"{a:+.3f}" for a in model.axis[i]),
                     f"{parent} -> {model.link_names[i]}", rng,
                     _fmt_limit(model.velocity_limit[i], unit + "/s"),
                     _fmt_limit(model.effort_limit[i], "N" if prismatic else "N·m"),
                     f"{model.damping[i]:.4g}", f"{model.friction[i]:.4g}"))
    titles = ("joint", "type", "axis", "parent -> child", "range", "velocity", "effort", "damping", "friction")
    widths = [max(len(r[c]) for r in [titles, *rows]) for c in range(len(titles))]  # long names stay aligned
    header = "  ".join(t.ljust(w) for t, w in zip(titles, widths)).rstrip()
    echo(header)
    echo("-" * len(header))
    for row in rows:
        echo("  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip())
    for m in range(model.n_joints):
        if model.mimic_master[m] >= 0:
            echo(f"* {model.joint_names[m]} mimics {model.joint_names[model.mimic_master[m]]}: "
                 f"q = {model.mimic_multiplier[m]:g}·q_master + {model.mimic_offset[m]:g}")
    echo("")
    bodies = [(f"{model.link_names[i]} ({name})", f"{model.mass[i]:.5g}", " ".join(f"{c:+.4f}" for c in model.com[i]))
              for i, name in enumerate(model.joint_names)]
    titles = ("body (moved by joint)", "mass kg", "com in body frame (m)")
    widths = [max(len(r[c]) for r in [titles, *bodies]) for c in range(3)]
    for row in [titles, *bodies]:
        echo(f"{row[0]:<{widths[0]}}  {row[1]:>{widths[1]}}  {row[2]:>{widths[2]}}")
    fixed = [f"{link} (on {model.base_link if frame.body < 0 else model.link_names[frame.body]})"
             for link, frame in model.frames.items() if link not in model.link_names and link != model.base_link]
    if fixed:  # merged fixed links: no body of their own, but --wrench and payloads can name them
        echo(f"fixed frames (for --wrench and payloads): {', '.join(fixed)}")
    echo("")
    if model.warnings:
        echo(f"warnings ({len(model.warnings)}):")
        for warning in model.warnings:
            echo(f"  - {warning}")
    else:
        echo("warnings: none")


def robot_document(model, label) -> dict:
    """The robot as ``rnecli info --format json`` writes it (SI units, radians; no limit: null)."""
    import math

    def finite(value):
        value = float(value)
        return value if math.isfinite(value) else None

    joints = []
    for i, name in enumerate(model.joint_names):
        joints.append({
            "name": name, "type": model.joint_kinds[i], "axis": [float(a) for a in model.axis[i]],
            "parent": model.base_link if model.parent[i] < 0 else model.link_names[model.parent[i]],
            "child": model.link_names[i], "lower": finite(model.lower[i]), "upper": finite(model.upper[i]),
            "velocity_limit": finite(model.velocity_limit[i]), "effort_limit": finite(model.effort_limit[i]),
            "damping": float(model.damping[i]), "friction": float(model.friction[i]),
            "unit": "m" if model.is_prismatic[i] else "rad",
            "mimic": None if model.mimic_master[i] < 0 else {
                "joint": model.joint_names[model.mimic_master[i]], "multiplier": float(model.mimic_multiplier[i]),
                "offset": float(model.mimic_offset[i])}})
    bodies = [{"link": model.link_names[i], "joint": name, "mass_kg": float(model.mass[i]),
               "com_m": [float(c) for c in model.com[i]]} for i, name in enumerate(model.joint_names)]
    fixed = [{"link": link, "on": model.base_link if frame.body < 0 else model.link_names[frame.body]}
             for link, frame in model.frames.items() if link not in model.link_names and link != model.base_link]
    return {"file": label, "name": model.name, "base_link": model.base_link, "dof": int(model.dof),
            "moving_joints": int(model.n_joints), "independent_joints": list(model.independent_names),
            "total_mass_kg": float(model.total_mass), "moving_mass_kg": float(model.mass.sum()),
            "base_mass_kg": float(model.base_mass), "joints": joints, "bodies": bodies, "fixed_frames": fixed,
            "warnings": list(model.warnings)}
