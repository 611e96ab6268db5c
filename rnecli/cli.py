"""The ``rnecli`` command line: click commands only. Each parses its options, calls the library and
maps errors to exit statuses; heavy libraries are imported inside the command that needs them."""

from __future__ import annotations

import sys

import click

from . import __version__
from .errors import (EXIT_BAD_INPUT, EXIT_INFEASIBLE, EXIT_INTERNAL, EXIT_LIMIT_EXCEEDED, EXIT_SOME_FAILED,
                     EXIT_USAGE, InfeasibleError, InputError)

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: standard output was closed early (`-o - | head`)

EXIT_STATUSES = f"""\b
Exit statuses:
  0  success
  {EXIT_INTERNAL}  internal error (a bug: please report it with the traceback)
  {EXIT_USAGE}  bad command line
  {EXIT_BAD_INPUT}  bad input: a robot, trajectory or parameter file that cannot be used
  {EXIT_LIMIT_EXCEEDED}  a limit was exceeded (with --fail-on-limit)
  {EXIT_INFEASIBLE}  no feasible time parameterisation (retime)
  {EXIT_SOME_FAILED}  batch: some inputs failed
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C); no partial output is kept
  {EXIT_BROKEN_PIPE}  standard output closed early (e.g. '-o - | head')"""


class RnecliGroup(click.Group):
    """Maps library errors to one line on standard error and a distinct exit status."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except InputError as error:
            click.echo(f"rnecli: error: {error}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except InfeasibleError as error:
            click.echo(f"rnecli: infeasible: {error}", err=True)
            ctx.exit(EXIT_INFEASIBLE)
        except KeyboardInterrupt:
            if ctx.meta.get("rnecli.stdout_output"):  # what went to a pipe cannot be taken back
                click.echo("rnecli: interrupted; the CSV on standard output is incomplete (no partial "
                           "output file was kept)", err=True)
            else:
                click.echo("rnecli: interrupted; no partial output was kept", err=True)
            ctx.exit(EXIT_INTERRUPTED)
        except BrokenPipeError:
            # `-o - | head`: the reader stopped early, nothing is wrong with the input. Exit as a
            # process killed by SIGPIPE would (128 + 13), not with 1 (which means a bug here).
            import os
            try:
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no flush error at exit
            except (OSError, ValueError):
                pass
            ctx.exit(EXIT_BROKEN_PIPE)


@click.group(cls=RnecliGroup, epilog=EXIT_STATUSES, context_settings={"help_option_names": ["-h", "--help"],
                                                                      "max_content_width": 100})
@click.version_option(__version__, prog_name="rnecli")
def main():
    """Joint torques and forces along a robot motion, by recursive Newton–Euler.

    \b
    Typical use:
      rnecli info robot.urdf
      rnecli torques robot.urdf motion.csv -o torques.csv
      rnecli retime robot.urdf path.csv -o trajectory.csv --acceleration-limit 10

    Units are SI and radians throughout (use --degrees for angle inputs in degrees).
    """


def _parse_default_positions(values):
    out = {}
    for item in values:
        name, sep, number = item.partition("=")
        try:
            if not sep or not name:
                raise ValueError
            out[name] = float(number)
        except ValueError:
            raise click.BadParameter(f"expected JOINT=VALUE, got {item!r}", param_hint="--default-position") from None
    return out


def _warn_model(robot, model, quiet):
    """The model's sanity warnings (``rnecli info`` lists them), one line each on stderr, before a run."""
    if quiet:
        return
    for warning in model.warnings:
        click.echo(f"rnecli: warning: {robot}: {warning}", err=True)


def _refuse_overwriting(inputs, outputs):
    """A usage error when an output path is an input file or another output: a mistyped
    ``--report motion.csv`` would otherwise replace the trajectory it was run on.
    ``inputs``/``outputs``: {option name: path or None}; '-' (standard output) is no file."""
    import os

    def key(path):
        return os.path.normcase(os.path.realpath(str(path)))

    seen = {key(path): name for name, path in inputs.items() if path is not None and str(path) != "-"}
    is_input = set(seen)
    for name, path in outputs.items():
        if path is None or str(path) == "-":
            continue
        other = seen.get(key(path))
        if other is not None:
            what = "the input" if key(path) in is_input else "the output of"
            raise click.BadParameter(f"'{path}' is also {what} {other}: it would be overwritten", param_hint=name)
        seen[key(path)] = name


def _fmt_limit(value, unit):
    import math
    return "-" if not math.isfinite(value) else f"{value:g} {unit}"


@main.command()
@click.argument("robot", type=click.Path(dir_okay=False))
@click.option("--params", type=click.Path(dir_okay=False), help="Parameter overrides and payloads (TOML).")
def info(robot, params):
    """Describe ROBOT (a .urdf or DH .toml): joints, links, masses, limits and model warnings.

    The joint names are the ones trajectory columns must use ('position/<joint>'); the link
    names (bodies and kept fixed frames) are the ones --wrench and payloads take. Warnings flag
    physically impossible data (non-positive mass on a moving body, an inertia that is not
    positive definite or breaks the triangle inequality, zero-length axes, limits of 0);
    `torques`, `retime` and `batch` print them too.

    \b
    Examples:
      rnecli info arm.urdf
      rnecli info puma560.toml --params payload.toml   # with the overrides and payloads applied
    """
    from .loaders import load_robot

    model = load_robot(robot, params)
    echo = click.echo
    echo(f"robot: {model.name}  ({robot})")
    echo(f"base link: {model.base_link}")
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


def _mcap_options(feature_options, trajectory, output):
    """Reader and writer options from the MCAP command-line options (issue 3)."""
    mcap_in = str(trajectory).lower().endswith(".mcap")
    mcap_out = str(output).lower().endswith(".mcap")
    read_options, writer_options = {}, {}
    if feature_options.get("copy_input") and not (mcap_in and mcap_out):
        raise click.BadParameter("needs an .mcap trajectory and an .mcap output", param_hint="--copy-input")
    if mcap_in:
        read_options.update(topics=tuple(feature_options.get("topics") or ()),
                            time_source=feature_options.get("time_source") or "auto",
                            salvage=bool(feature_options.get("salvage")),
                            reorder_window=float(feature_options.get("reorder_window", 1.0)))
    else:  # an MCAP-only option on a CSV run would be silently ignored: say so instead
        for name, hint, default in (("topics", "--topic", ()), ("time_source", "--time-source", "auto"),
                                    ("salvage", "--salvage", False), ("reorder_window", "--reorder-window", 1.0)):
            if (feature_options.get(name) or default) != default:
                raise click.BadParameter("only applies to .mcap trajectories", param_hint=hint)
    if feature_options.get("absolute_time") and not (mcap_in and not mcap_out):
        raise click.BadParameter("only applies to CSV output from an .mcap trajectory (a CSV trajectory's "
                                 "time is kept as it is; MCAP output keeps the stamps)", param_hint="--absolute-time")
    if not mcap_out:
        for name, hint, default in (("output_topic", "--output-topic", "/rnecli/joint_states"),
                                    ("mcap_format", "--format", "cdr")):
            if (feature_options.get(name) or default) != default:
                raise click.BadParameter("only applies to an .mcap output", param_hint=hint)
    if mcap_out:
        writer_options.update(output_topic=feature_options.get("output_topic") or "/rnecli/joint_states",
                              format=feature_options.get("mcap_format") or "cdr",
                              copy_input=trajectory if feature_options.get("copy_input") else None,
                              salvage=bool(feature_options.get("salvage")))
    else:
        writer_options["absolute_time"] = bool(feature_options.get("absolute_time"))
    return read_options, writer_options


def _analysis_options(f):
    """Options shared by torques and batch: the limit margins and the torque decomposition."""
    for option in reversed([
        click.option("--effort-margin", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
                     help="Fraction of each effort limit that counts as exceeded: 0.9 flags |τ| > 90 % of the limit."),
        click.option("--velocity-margin", type=click.FloatRange(min=0, min_open=True), default=1.0,
                     show_default=True, help="Fraction of each velocity limit that counts as exceeded."),
        click.option("--components", is_flag=True,
                     help="Also write the torque split gravity/, inertial/ (M q̈, armature included), coriolis/ "
                          "(C q̇), friction/ and external/ (wrenches) per joint; they sum to effort/."),
    ]):
        f = option(f)
    return f


def _gravity_option(f):
    return click.option("--gravity", nargs=3, type=float, default=(0.0, 0.0, -9.81), show_default=True,
                        metavar="GX GY GZ", help="Gravity in the base frame, m/s².")(f)


def torque_options(f):
    """The options that say how torques are computed, shared by ``torques`` and ``batch`` (so
    that a batch computes exactly what ``torques`` would, file by file). Read them back with
    :func:`build_torque_options`."""
    decorators = [
        _gravity_option,
        _wrench_option,
        click.option("--params", type=click.Path(dir_okay=False), help="Parameter overrides and payloads (TOML)."),
        click.option("--friction/--no-friction", default=True, show_default=True,
                     help="Add viscous (b·q̇) and Coulomb (friction·sign q̇) joint friction."),
        click.option("--wrenches", is_flag=True,
                     help="Also write each joint's reaction force and moment (child link frame)."),
        click.option("--derive", type=click.Choice(["central", "spline", "savgol"]), default="central",
                     show_default=True,
                     help="How to estimate missing velocities/accelerations from positions: second-order finite "
                          "differences, cubic spline, or Savitzky–Golay smoothing (for noisy logs)."),
        click.option("--window", type=int, default=11, show_default=True,
                     help="Savitzky–Golay window (odd number of samples)."),
        click.option("--savgol-order", type=int, default=3, show_default=True, help="Savitzky–Golay polynomial degree."),
        click.option("--degrees", is_flag=True,
                     help="Angles (revolute positions, velocities, accelerations) are in degrees."),
        click.option("--default-position", "default_positions", multiple=True, metavar="JOINT=VALUE",
                     help="Hold a joint still at VALUE (rad or m; degrees with --degrees): for a joint "
                          "missing from the trajectory; if the file has it too, VALUE wins (with a warning). "
                          "Repeatable, e.g. --default-position gripper=0.02."),
    ]
    for decorator in reversed(decorators):
        f = decorator(f)
    return f


def build_torque_options(model, *, gravity, wrench_values, friction, wrenches, derive, window, savgol_order,
                         degrees, default_positions):
    """:class:`~rnecli.pipeline.TorqueOptions` from the :func:`torque_options` values (checked
    against ``model``: an unknown --wrench link is an error now, not in the middle of a run)."""
    from .pipeline import TorqueOptions

    if derive != "savgol" and (window, savgol_order) != (11, 3):  # would be silently ignored
        hint = "--window" if window != 11 else "--savgol-order"
        raise click.BadParameter(f"applies only with --derive savgol (this run derives with {derive})",
                                 param_hint=hint)
    if derive == "savgol" and (window < 3 or window % 2 == 0):
        raise click.BadParameter(f"expected an odd number ≥ 3, got {window}", param_hint="--window")
    if derive == "savgol" and not 2 <= savgol_order < window:
        raise click.BadParameter(f"expected 2 ≤ order < window, got {savgol_order}", param_hint="--savgol-order")
    external = _external_wrenches(model, wrench_values)
    return TorqueOptions(gravity=tuple(gravity), external_wrenches=external, friction=friction,
                         wrenches=wrenches, derive=derive, window=window, order=savgol_order,
                         degrees=degrees, default_position=_parse_default_positions(default_positions))


class ViewerError(click.ClickException):
    """``--spawn``: no Rerun viewer could be started, or it went away (exit status 2)."""

    exit_code = EXIT_USAGE


def rerun_options(f):
    """The Rerun recording options (``--rerun``, ``--spawn``, ``--rerun-wrenches``,
    ``--rerun-max-rate``, ``--rerun-decimate``), for any command that runs torques; read them back
    with :func:`_rerun_recorder`."""
    decorators = [
        click.option("--rerun", "rerun_path", type=click.Path(dir_okay=False), metavar="FILE.rrd",
                     help="Also write a Rerun recording: the robot moving, and every joint's position, "
                          "velocity, acceleration, effort (computed, measured, residual, friction, limits) "
                          "over time. Open it with: rerun FILE.rrd"),
        click.option("--spawn", "rerun_spawn", is_flag=True,
                     help="Stream the recording to a newly started Rerun viewer (needs a display)."),
        click.option("--rerun-wrenches", is_flag=True,
                     help="Draw each joint's reaction force and moment as arrows in the recording."),
        click.option("--rerun-max-rate", type=click.FloatRange(min=0.0, min_open=True), default=100.0,
                     show_default=True, metavar="HZ",
                     help="Robot poses (and wrench arrows) per second of trajectory time in the recording."),
        click.option("--rerun-decimate", type=click.IntRange(min=1), default=1, show_default=True, metavar="N",
                     help="Log every N-th sample of the time series (1 = all): for long logs."),
    ]
    for decorator in reversed(decorators):
        f = decorator(f)
    return f


def _rerun_recorder(model, robot, options, feature_options):
    """A :class:`~rnecli.rerun_log.RerunRecorder` for the Rerun options given, or ``None``."""
    path, spawn = feature_options.get("rerun_path"), feature_options.get("rerun_spawn", False)
    if path is None and not spawn:
        if feature_options.get("rerun_wrenches"):
            raise click.BadParameter("needs --rerun FILE.rrd or --spawn", param_hint="--rerun-wrenches")
        return None
    from .rerun_log import RerunRecorder, ViewerUnavailableError
    try:
        return RerunRecorder(model, robot, path=path, spawn=spawn, options=options,
                             wrenches=feature_options.get("rerun_wrenches", False),
                             max_rate=feature_options.get("rerun_max_rate", 100.0),
                             decimate=feature_options.get("rerun_decimate", 1))
    except ViewerUnavailableError as error:
        raise ViewerError(str(error)) from None


def _wrench_option(f):
    return click.option("--wrench", "wrench_values", multiple=True, nargs=7,
                        type=(str, float, float, float, float, float, float), metavar="LINK FX FY FZ MX MY MZ",
                        help="A constant load that LINK exerts on its environment (N, N·m; link frame, moment "
                             "about the link origin). Repeatable.")(f)


def _external_wrenches(model, wrench_values):
    import numpy as np

    from .dynamics import ExternalWrench

    external = []
    for link, fx, fy, fz, mx, my, mz in wrench_values:
        model.frame(link)  # unknown link: a clear error now
        external.append(ExternalWrench(link, np.array([fx, fy, fz]), np.array([mx, my, mz])))
    return tuple(external)


_POSITIVE = click.FloatRange(min=0, min_open=True)


def _retime_options(f):
    """The time-parameterisation options shared by `retime` and `torques --retime`."""
    options = [
        click.option("--velocity-scale", type=_POSITIVE, default=1.0, show_default=True,
                     help="Scale the joint velocity limits (URDF/DH 'velocity') by this factor."),
        click.option("--acceleration-limit", type=_POSITIVE, default=None, metavar="VALUE",
                     help="Joint acceleration limit (rad/s², m/s² for prismatic joints) for every joint whose "
                          "--params file sets none. URDF has no acceleration limits: one of the two is needed."),
        click.option("--effort-scale", type=_POSITIVE, default=1.0, show_default=True,
                     help="Scale the joint torque/force limits (URDF/DH 'effort') by this factor."),
        click.option("--torque-limits/--no-torque-limits", "torque_limits", default=True, show_default=True,
                     help="Constrain joint torques to the effort limits, through the robot's dynamics (gravity, "
                          "--wrench loads, payloads and Coulomb friction as set for the run). Viscous damping "
                          "cannot be part of this constraint (toppra handles only dry friction): it is excluded "
                          "from the constraint but included in the reported torques."),
        click.option("--dt", type=_POSITIVE, default=0.001, show_default=True,
                     help="Output sample period, s (the last step, onto the end of the path, may be shorter)."),
        click.option("--start-velocity", type=click.FloatRange(0, 1), default=0.0, show_default=True,
                     help="Path speed at the start as a fraction in [0, 1] of the fastest the velocity limits "
                          "allow there (0: start at rest)."),
        click.option("--end-velocity", type=click.FloatRange(0, 1), default=0.0, show_default=True,
                     help="Path speed at the end, as --start-velocity (0: stop at rest)."),
    ]
    for option in reversed(options):
        f = option(f)
    return f


def _retime_from_options(model, path_file, torque_options, values, read_options=None):
    """Read the path file, match its joints, and retime it with the options of `_retime_options`."""
    from .io import read_trajectory_chunks
    from .pipeline import to_model_units
    from .retime import retime
    from .trajectory import concatenate, match_joints

    # joint_names/hold let a per-message format (MCAP) know which joints to look for; CSV ignores them.
    chunks = list(read_trajectory_chunks(path_file, require_time=False, joint_names=model.independent_names,
                                         hold=tuple(torque_options.default_position), **(read_options or {})))
    if not chunks:
        raise InputError(str(path_file), None, "no waypoints (expected at least two rows after the header)")
    path = match_joints(concatenate(chunks), model.independent_names,
                        default_position=torque_options.default_position)
    path = to_model_units(model, path, torque_options.degrees)
    return retime(model, path.position, velocity_scale=values["velocity_scale"],
                  acceleration_limit=values["acceleration_limit"], effort_scale=values["effort_scale"],
                  use_torque=values["torque_limits"], gravity=torque_options.gravity,
                  external_wrenches=torque_options.external_wrenches, friction=torque_options.friction,
                  dt=values["dt"], start_velocity=values["start_velocity"], end_velocity=values["end_velocity"],
                  source=str(path_file))


def _print_retime_summary(model, result, elapsed):
    import math

    echo = lambda line: click.echo(line, err=True)  # noqa: E731
    kept = len(result.kept_waypoints)
    timing = "" if elapsed is None else f" in {elapsed:.3g} s"
    echo(f"rnecli: retimed {kept} waypoints: duration {result.duration:.6g} s, toppra grid of {result.grid_size} "
         f"points{' (refined ' + str(result.refinements) + '×)' if result.refinements else ''}, "
         f"{result.trajectory.n_samples} samples{timing}")
    constrained = "torque limit constrained" if result.use_torque else "torque limit NOT constrained (--no-torque-limits)"
    echo(f"  peak utilisation of each limit over the samples, % ({constrained})")
    echo("  torque: the constraint's model (rigid body, loads, Coulomb friction); +viscous: with viscous damping,")
    echo("  which the constraint excludes")
    width = max(len(n) for n in model.independent_names)
    echo(f"  {'joint':<{width}}  {'velocity':>9} {'accel':>9} {'torque':>9} {'+viscous':>9}")

    def pct(value):
        return f"{'-':>9}" if not math.isfinite(value) else f"{100 * value:9.2f}"
    u = result.utilisation
    for j, name in enumerate(model.independent_names):
        echo(f"  {name:<{width}}  {pct(u['velocity'][j])} {pct(u['acceleration'][j])} {pct(u['torque'][j])} "
             f"{pct(u['torque_with_viscous'][j])}")


@main.command()
@click.argument("robot", type=click.Path(dir_okay=False))
@click.argument("trajectory", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, allow_dash=True),
              help="Result file; its extension chooses the format (.csv or .mcap). '-' writes CSV to standard output.")
@torque_options
@click.option("-q", "--quiet", is_flag=True, help="Print nothing on success.")
# --- MCAP options (issue 3) ---
@click.option("--topic", "topics", multiple=True, metavar="NAME",
              help="MCAP input: the JointState topic to read (default: the only one). Repeat to merge joints "
                   "split over several topics (matched by time stamp).")
@click.option("--time-source", type=click.Choice(["auto", "header", "log"]), default="auto", show_default=True,
              help="MCAP input: sample times from header.stamp, the message log time, or auto (header.stamp "
                   "when non-zero, else log time).")
@click.option("--absolute-time", is_flag=True,
              help="CSV output from MCAP input: write absolute stamps (s since the epoch) in the 'time' column "
                   "instead of seconds from the first sample.")
@click.option("--output-topic", default="/rnecli/joint_states", show_default=True, metavar="TOPIC",
              help="MCAP output: the topic of the JointState results (effort = computed torques).")
@click.option("--copy-input", is_flag=True,
              help="MCAP output: also copy every channel of the MCAP input, for one self-contained file.")
@click.option("--format", "mcap_format", type=click.Choice(["cdr", "json"]), default="cdr", show_default=True,
              help="MCAP output encoding: ROS 2 CDR (profile ros2) or JSON messages with a JSON schema.")
@click.option("--salvage", is_flag=True,
              help="MCAP input cut off or damaged: process the messages before the damage instead of failing.")
@click.option("--reorder-window", type=click.FloatRange(min=0), default=1.0, show_default=True, metavar="SECONDS",
              help="MCAP input: messages are sorted by time within this much stamp time (memory grows with it); "
                   "one later than that is an error.")
# --- retime options (issue 4) ---
@click.option("--retime", is_flag=True,
              help="TRAJECTORY is a path of waypoints (positions only, any time column ignored): first make it "
                   "the time-optimal trajectory under the limits (as `rnecli retime`), then compute its torques.")
@_retime_options
# --- Rerun options (issue 5) ---
@rerun_options
# --- analysis options (issue 6) ---
@click.option("--report", "report_path", type=click.Path(dir_okay=False, allow_dash=True), metavar="FILE.json",
              help="Also write the run's report as JSON (schema rnecli.report/1, see the README); '-' = stdout.")
@click.option("--table-format", "report_format", type=click.Choice(["text", "markdown", "json"]), default="text",
              show_default=True, help="Layout of the summary table printed on standard error (json: the "
                                      "--report document).")
@click.option("--fail-on-limit", is_flag=True,
              help=f"Exit with status {EXIT_LIMIT_EXCEEDED} if any effort, velocity or position limit is exceeded "
                   "(the output is still written), listing each violation on standard error.")
@_analysis_options
@click.option("--fit-friction", "fit_friction_path", type=click.Path(dir_okay=False, allow_dash=True),
              metavar="FILE.toml",
              help="Fit each joint's viscous and Coulomb friction (and an offset) to measured − computed "
                   "effort by least squares; write them as a --params TOML file ('-' = stdout).")
@click.option("--progress/--no-progress", default=None,
              help="Progress bar on standard error [default: only when it is a terminal, never with --quiet].")
# --- performance options (issue 7) ---
@click.option("--threads", type=click.IntRange(min=1), default=1, show_default=True,
              help="Parallel workers: the dynamics run in N processes (this one and N-1 workers sharing "
                   "memory) and CSV output is formatted on N threads; results are identical for any N. "
                   "Example: --threads 2 on a 2-core machine.")
@click.option("--chunk-size", type=click.IntRange(min=1), default=65536, show_default=True, metavar="SAMPLES",
              help="Samples read, computed and written at a time: memory stays bounded whatever the "
                   "file's length (results do not depend on it).")
def torques(robot, trajectory, output, gravity, wrench_values, params, friction, wrenches, derive, window,
            savgol_order, degrees, default_positions, quiet, **feature_options):
    """Joint torques (N·m) and forces (N) of ROBOT along TRAJECTORY.

    ROBOT is a .urdf or a DH .toml. TRAJECTORY is a CSV with a 'time' column (s) and
    'position/<joint>' columns (a bare '<joint>' header also means position), optionally
    'velocity/…', 'acceleration/…' and measured 'effort/…'; columns are matched to the model by
    joint name. Missing velocities/accelerations are derived (--derive).

    TRAJECTORY may also be an MCAP file (e.g. `ros2 bag record -s mcap`) with a
    sensor_msgs/msg/JointState topic (CDR or JSON) or foxglove.JointStates (JSON); joints are
    matched by name in every message. An .mcap OUTPUT holds plain JointState messages
    (effort = computed torques) that Foxglove, PlotJuggler and `ros2 bag play` open as they are.

    With --retime, TRAJECTORY is a path of waypoints: it is first made the time-optimal
    trajectory under the robot's limits (see `rnecli retime --help`), then its torques are computed.

    After the run a summary table goes to standard error (--quiet: none): per joint the peak
    |τ| and its time, RMS τ, the peak as % of the effort limit, peak |q̇| as % of the velocity
    limit, time outside the position limits, peak power τ·q̇ and positive/net work; with
    measured effort in the input, residuals (measured − computed) too, also written as
    residual/<joint> columns. Warnings go to standard error too (--quiet: none): the robot's
    model warnings (as `rnecli info` lists them) before the run, and revolute joints beyond a
    full turn (a file in degrees without --degrees?) after it.

    \b
    Examples:
      rnecli torques arm.urdf motion.csv -o torques.csv --wrench tool0 0 0 -20 0 0 0
      rnecli torques arm.urdf bag.mcap -o torques.mcap --topic /joint_states --copy-input
      rnecli torques arm.urdf bag.mcap -o torques.csv --absolute-time
      rnecli torques arm.urdf path.csv --retime --acceleration-limit 10 -o torques.csv
      rnecli torques arm.urdf motion.csv -o out.csv --fail-on-limit --effort-margin 0.9 --report r.json
      rnecli torques arm.urdf log.csv -o out.csv --components --fit-friction friction.toml
      rnecli torques arm.urdf motion.csv -o torques.csv --rerun motion.rrd   # then: rerun motion.rrd

    \b
    Exit statuses: 0 ok; 2 bad command line; 3 bad input (nothing written); 4 a limit
    was exceeded with --fail-on-limit (the output and the report are still written);
    1 internal error. With --retime: 5 no feasible time parameterisation (nothing written).
    """
    import dataclasses

    from .loaders import load_robot
    from .provenance import metadata_sidecar_path
    from .run import run_torques

    click.get_current_context().meta["rnecli.stdout_output"] = output == "-"  # (--report - is written at the end)
    csv_output = output != "-" and output.lower().endswith(".csv")
    _refuse_overwriting({"ROBOT": robot, "TRAJECTORY": trajectory, "--params": params},
                        {"-o": output, "-o (its metadata)": metadata_sidecar_path(output) if csv_output else None,
                         "--report": feature_options.get("report_path"), "--rerun": feature_options.get("rerun_path"),
                         "--fit-friction": feature_options.get("fit_friction_path")})
    model = load_robot(robot, params)
    _warn_model(robot, model, quiet)
    options = build_torque_options(model, gravity=gravity, wrench_values=wrench_values, friction=friction,
                                   wrenches=wrenches, derive=derive, window=window, savgol_order=savgol_order,
                                   degrees=degrees, default_positions=default_positions)
    read_options, writer_options = _mcap_options(feature_options, trajectory, output)
    options = dataclasses.replace(options, threads=feature_options.get("threads", 1))
    read_options.setdefault("chunk_rows", feature_options.get("chunk_size", 65536))
    if output == "-" or output.lower().endswith(".csv"):
        writer_options["threads"] = feature_options.get("threads", 1)  # CSV formatting threads
    chunks = None
    retime_defaults = {"velocity_scale": 1.0, "acceleration_limit": None, "effort_scale": 1.0, "torque_limits": True,
                       "dt": 0.001, "start_velocity": 0.0, "end_velocity": 0.0}
    if not feature_options.get("retime"):
        changed = [k for k, v in retime_defaults.items() if k in feature_options and feature_options[k] != v]
        if changed:
            raise click.UsageError(f"--{changed[0].replace('_', '-')} applies only with --retime")
    else:
        result = _retime_from_options(model, trajectory, options, feature_options)
        if not quiet:
            _print_retime_summary(model, result, None)
        chunks = [result.trajectory]
        # The retimed trajectory is in model units, with its exact q̇ and q̈.
        options = dataclasses.replace(options, degrees=False, default_position={})
    analysis = _Analysis(model, options, robot, trajectory, output, quiet, feature_options)
    recorder = None
    try:
        recorder = _rerun_recorder(model, robot, options, feature_options)
        degrees_hint = _DegreesHint(model) if not options.degrees else None
        observers = [*analysis.observers, *([recorder] if recorder is not None else []),
                     *([degrees_hint] if degrees_hint is not None else [])]
        summary = run_torques(robot, trajectory, output, options, params=params, model=model,
                              chunks=chunks, extra_series=analysis.extra_series, observers=observers,
                              read_options=read_options, writer_options=writer_options)
    except BaseException as error:
        if recorder is not None:
            recorder.abort()  # no partial recording
        if type(error).__name__ == "ViewerUnavailableError":  # the viewer went away at the end
            raise ViewerError(f"{error} (the torque output was written)") from None
        raise
    finally:
        analysis.close()
    for warning in summary.warnings if not quiet else ():
        click.echo(f"rnecli: warning: {warning}", err=True)
    hint = degrees_hint.message() if degrees_hint is not None and not quiet else None
    if hint:
        click.echo(f"rnecli: warning: {trajectory}: {hint}", err=True)
    if not quiet and analysis.report_format != "json":
        metadata = f" (metadata: {metadata_sidecar_path(output)})" if output.lower().endswith(".csv") else ""
        click.echo(f"rnecli: {model.dof} joints, derivatives: {summary.info.derivatives}; wrote {'standard output' if output == '-' else output}{metadata} "
                   f"in {summary.elapsed:.3g} s", err=True)
        if recorder is not None:
            click.echo(f"rnecli: {recorder.description()}", err=True)
    status = analysis.finish(summary)
    if status:
        click.get_current_context().exit(status)


class _DegreesHint:
    """Run observer: the largest |q| of each revolute (not continuous) joint, to catch a file in
    degrees read as radians — a full turn or more is not a revolute joint's range."""

    def __init__(self, model):
        import numpy as np

        kinds = [model.joint_kinds[i] for i in model.independent]
        self.names = model.independent_names
        self.revolute = np.array([k == "revolute" for k in kinds], dtype=bool)
        self.peak = np.zeros(len(kinds))

    def on_chunk(self, chunk):
        import numpy as np

        if self.revolute.any():
            self.peak = np.maximum(self.peak, np.abs(chunk.trajectory.position).max(axis=0))

    def finish(self, summary):
        pass

    def message(self):
        import math

        over = [f"'{n}' {p:.4g} rad" for n, p, r in zip(self.names, self.peak, self.revolute)
                if r and p > 2 * math.pi]
        if over:
            return (f"revolute joints beyond a full turn (|q| > 2π rad): {', '.join(over)}; "
                    "if the file is in degrees, use --degrees")
        return None


class _Analysis:
    """The analysis options of ``torques`` (issue 6): report, limit gating, components, residuals,
    friction fit, progress bar. Builds the extra series and observers for ``run_torques``."""

    def __init__(self, model, options, robot, trajectory, output, quiet, feature_options):
        from pathlib import Path

        from .analysis import FrictionFit, ReportAccumulator, component_series, residual_series

        get = feature_options.get
        self.robot, self.trajectory, self.output, self.quiet = robot, trajectory, output, quiet
        self.report_path = get("report_path")
        self.report_format = get("report_format") or "text"
        self.fail_on_limit = bool(get("fail_on_limit"))
        self.fit_path = get("fit_friction_path")
        stdout_users = [name for name, path in (("-o", output), ("--report", self.report_path),
                                                ("--fit-friction", self.fit_path)) if path == "-"]
        if len(stdout_users) > 1:
            raise click.UsageError(f"{' and '.join(stdout_users)} cannot both write to standard output ('-')")
        for option, path in (("--report", self.report_path), ("--fit-friction", self.fit_path)):
            folder = Path(path).parent if path and path != "-" else None
            if folder is not None and not folder.is_dir():  # fail now, not after the whole run
                raise click.BadParameter(f"folder '{folder}' does not exist", param_hint=option)
        self.accumulator = ReportAccumulator(model, effort_margin=get("effort_margin") or 1.0,
                                             velocity_margin=get("velocity_margin") or 1.0)
        self.fit = FrictionFit(model, options, source=trajectory) if self.fit_path else None
        self.extra_series = [*(component_series() if get("components") else []), residual_series()]
        self.progress = None
        show = get("progress")
        if show is None:
            show = sys.stderr.isatty()
        if show and not quiet:
            from .analysis import ProgressObserver, estimate_rows
            total = estimate_rows(trajectory)
            if total:
                self.progress = ProgressObserver(total)
        self.observers = [o for o in (self.accumulator, self.fit, self.progress) if o is not None]

    def close(self):
        if self.progress is not None:
            self.progress.close()

    def finish(self, summary) -> int:
        """Print and write the report (and the fit); the exit status."""
        from pathlib import Path

        from .io.atomic import AtomicOutput

        report = self.accumulator.report
        if self.fit is not None:
            report.friction_fit = self.fit.results
        if not self.quiet:
            click.echo(report.format(self.report_format), err=True)
        if self.fit is not None:
            _write_text(self.fit_path, self.fit.to_toml(robot=Path(self.robot).name,
                                                        trajectory=Path(self.trajectory).name), AtomicOutput)
        if self.report_path:
            _write_text(self.report_path, report.to_json() + "\n", AtomicOutput)
        if self.fail_on_limit and not report.passed:
            if self.quiet or self.report_format == "json":  # the table did not list them
                from .analysis import violation_line
                click.echo(f"rnecli: {len(report.violations)} limit(s) exceeded:", err=True)
                for violation in report.violations:
                    click.echo(violation_line(violation), err=True)
            return EXIT_LIMIT_EXCEEDED
        return 0


def _write_text(path, text, atomic_output):
    if path == "-":
        click.echo(text, nl=False)
        return
    with atomic_output(path) as handle:
        handle.write(text.encode())


@main.command()
@click.argument("robot", type=click.Path(dir_okay=False))
@click.argument("inputs", nargs=-1, required=True, metavar="INPUTS...")
@click.option("-d", "--output-dir", required=True, metavar="DIR",
              help="Folder (or fsspec URL) for the results: one per input, same base name, plus report.json.")
@click.option("--output-format", type=click.Choice(["csv", "mcap"]), default="csv", show_default=True,
              help="Format (and extension) of each result file.")
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=None,
              help="Local worker processes (default: the number of cores; 1 runs in this process).")
@click.option("--scheduler", metavar="ADDRESS",
              help="Run on an existing Dask distributed cluster (e.g. tcp://10.0.0.5:8786) instead of local "
                   "processes; needs pip install 'rnecli[dask]'. Inputs and outputs must be paths (or URLs) "
                   "the workers can reach.")
@click.option("--skip-existing", is_flag=True,
              help="Leave out inputs whose result is newer than the input, the robot file and the params file.")
@torque_options
@_analysis_options
@click.option("--fail-on-limit", is_flag=True,
              help=f"Exit with status {EXIT_LIMIT_EXCEEDED} if any file exceeds an effort, velocity or position "
                   "limit (and none failed).")
@click.option("--topic", "topics", multiple=True, metavar="NAME",
              help="MCAP inputs: the JointState topic to read (default: the only one). Repeatable (as torques --topic).")
@click.option("--time-source", type=click.Choice(["auto", "header", "log"]), default="auto", show_default=True,
              help="MCAP inputs: sample times from header.stamp, the log time, or auto (as torques --time-source).")
@click.option("--salvage", is_flag=True,
              help="MCAP inputs cut off or damaged: use the messages before the damage (as torques --salvage).")
@click.option("--reorder-window", type=click.FloatRange(min=0), default=1.0, show_default=True, metavar="SECONDS",
              help="MCAP inputs: how far out of order messages may be (as torques --reorder-window).")
@click.option("--absolute-time", is_flag=True,
              help="CSV results of MCAP inputs: absolute stamps (s since the epoch) in 'time' (as torques "
                   "--absolute-time).")
@click.option("--output-topic", default="/rnecli/joint_states", show_default=True, metavar="TOPIC",
              help="MCAP results: the topic of the JointState results (as torques --output-topic).")
@click.option("-q", "--quiet", is_flag=True, help="Print only failures (and no progress).")
# --- batch: options of other features that apply per file (read them in **feature_options) ---
def batch(robot, inputs, output_dir, output_format, jobs, scheduler, skip_existing, gravity, wrench_values, params,
          friction, wrenches, derive, window, savgol_order, degrees, default_positions, components, effort_margin,
          velocity_margin, fail_on_limit, topics, time_source, salvage, reorder_window, absolute_time, output_topic,
          quiet, **feature_options):
    """Joint torques of ROBOT along each of many trajectory files, in parallel.

    INPUTS are files, folders (their *.csv and *.mcap files) and glob patterns (quote them;
    '**' recurses). Each input gets the same computation as 'rnecli torques' with the same
    options, written to DIR/<base name>.<format>; DIR/report.json lists every file with its
    peak |effort| per joint, the joints over their effort limit, or its error. A file that
    cannot be used does not stop the others: it is listed with its error and the exit status
    is 6. Interrupted (Ctrl-C), no partial result file is left; rerun with --skip-existing to
    continue. Each file's full analysis report (as torques --report) is in report.json too.

    \b
    Examples:
      rnecli batch arm.urdf logs/ -d results/ -j 4
      rnecli batch arm.urdf 'fleet/**/*.mcap' -d results/ --skip-existing
      rnecli batch arm.urdf s3://logs/day1/ -d s3://logs/day1-torques/ --scheduler tcp://10.0.0.5:8786

    \b
    Exit statuses: 0 all done; 6 some inputs failed (bad input); 4 a limit was exceeded with
    --fail-on-limit (and none failed); 1 an internal error on some input; 2 bad command line;
    3 the batch cannot start (bad robot file, unknown --wrench link, an input pattern that
    matches nothing, clashing output names); 130 interrupted (Ctrl-C or SIGTERM).
    """
    from . import batch as batch_lib
    from .io import RESULT_FORMATS

    extension = "." + output_format
    if extension not in RESULT_FORMATS:
        raise click.BadParameter(f"this build writes {', '.join(RESULT_FORMATS)} only", param_hint="--output-format")
    model = batch_lib.load_model(robot, params)
    _warn_model(robot, model, quiet)
    options = build_torque_options(model, gravity=gravity, wrench_values=wrench_values, friction=friction,
                                   wrenches=wrenches, derive=derive, window=window, savgol_order=savgol_order,
                                   degrees=degrees, default_positions=default_positions)
    files = batch_lib.expand_inputs(inputs)
    # MCAP reader options go to the .mcap inputs only (a batch may mix formats); only those given,
    # so the reader's own defaults stay the defaults.
    given = {"topics": tuple(topics), "time_source": time_source, "salvage": salvage, "reorder_window": reorder_window}
    defaults = {"topics": (), "time_source": "auto", "salvage": False, "reorder_window": 1.0}
    mcap_read = {k: v for k, v in given.items() if v != defaults[k]}
    if mcap_read and not any(f.lower().endswith(".mcap") for f in files):
        raise click.UsageError("--topic, --time-source, --salvage and --reorder-window apply to .mcap inputs, "
                               "and there are none")
    writer_options = {}
    if absolute_time:
        if extension != ".csv":
            raise click.BadParameter("applies to CSV results", param_hint="--absolute-time")
        writer_options["absolute_time"] = True
    if output_topic != "/rnecli/joint_states":
        if extension != ".mcap":
            raise click.BadParameter("applies to MCAP results (--output-format mcap)", param_hint="--output-topic")
        writer_options["output_topic"] = output_topic
    job = batch_lib.BatchJob(robot=robot, params=params, options=options, output_dir=output_dir,
                             extension=extension, read_options={".mcap": mcap_read} if mcap_read else {},
                             writer_options=writer_options,
                             analysis={"components": components, "effort_margin": effort_margin,
                                                            "velocity_margin": velocity_margin})
    progress = batch_lib.Progress(len(files), enabled=None if not quiet else False)
    # A SIGTERM (a CI job's timeout, `kill`) stops the batch as Ctrl-C does: workers stopped, no partial files.
    import signal

    def terminated(signum, frame):
        raise KeyboardInterrupt

    import threading
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminated) if main_thread else None
    try:
        outcome = batch_lib.run_batch(job, files, workers=jobs, scheduler=scheduler, skip_existing=skip_existing,
                                      on_result=progress.update)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
        progress.close()
    shown = outcome.results if not quiet else [r for r in outcome.results if r.status == batch_lib.FAILED]
    if shown:
        click.echo("\n".join(batch_lib.format_table(shown)), err=True)
    for r in outcome.results:
        for warning in r.warnings:
            click.echo(f"rnecli: warning: {r.input}: {warning}", err=True)
    if not quiet or outcome.failed:
        click.echo(f"rnecli batch: {outcome.count(batch_lib.OK)} ok, {outcome.failed} failed, "
                   f"{outcome.count(batch_lib.SKIPPED)} skipped of {len(files)} in {outcome.elapsed:.3g} s; "
                   f"report: {outcome.report_path}", err=True)
    if outcome.internal_errors:
        first = next(r for r in outcome.results if r.internal)
        click.echo(f"rnecli: {outcome.internal_errors} internal error(s) (a bug: please report it); the first, "
                   f"on {first.input} (all are in the report):\n{first.error}", err=True)
        click.get_current_context().exit(EXIT_INTERNAL)
    if outcome.failed:
        click.get_current_context().exit(EXIT_SOME_FAILED)
    over = [r for r in outcome.results if r.violations]
    if fail_on_limit and over:
        click.echo(f"rnecli: limits exceeded in {len(over)} of {len(files)} files", err=True)
        click.get_current_context().exit(EXIT_LIMIT_EXCEEDED)


@main.command("retime")
@click.argument("robot", type=click.Path(dir_okay=False))
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, allow_dash=True),
              help="Trajectory file (time, position/…, velocity/…, acceleration/… per joint); its extension "
                   "chooses the format (.csv, or .mcap: JointState messages with effort = the torques "
                   "the motion needs). '-' writes CSV to standard output.")
@_retime_options
@_gravity_option
@_wrench_option
@click.option("--params", type=click.Path(dir_okay=False),
              help="Parameter overrides and payloads (TOML); 'acceleration' per joint sets acceleration limits.")
@click.option("--friction/--no-friction", default=True, show_default=True,
              help="Include Coulomb friction in the torque constraint (and viscous damping in the report).")
@click.option("--degrees", is_flag=True, help="The path's revolute positions are in degrees (output is in radians).")
@click.option("--default-position", "default_positions", multiple=True, metavar="JOINT=VALUE",
              help="Hold a joint missing from the path still at VALUE (rad or m; degrees with --degrees). "
                   "Repeatable.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing on success.")
@rerun_options
def retime_command(robot, path, output, gravity, wrench_values, params, friction, degrees, default_positions,
                   quiet, **retime_values):
    """The time-optimal trajectory of ROBOT along PATH, under its joint limits (toppra).

    PATH is a CSV of waypoints: 'position/<joint>' (or bare '<joint>') columns, matched to the model
    by joint name; a 'time' column, if any, is not used. The path is the cubic spline through the
    waypoints (parameterised by joint-space chord length; repeated consecutive waypoints count once),
    and the output follows it exactly, starting and ending at rest (see --start-velocity).

    \b
    Limits:
      velocity      URDF/DH 'velocity' × --velocity-scale
      acceleration  'acceleration' in --params, else --acceleration-limit (one is required)
      torque        'effort' × --effort-scale, through the robot's dynamics (gravity, --wrench,
                    payloads, Coulomb friction); viscous damping is excluded from the constraint
                    but included in the reported torques. Turn off with --no-torque-limits.
    Every output sample is checked against every limit with rnecli's own dynamics; the summary
    prints the duration and the peak utilisation of each limit.

    If no trajectory satisfies the limits, nothing is written and the exit status is 5.

    \b
    Examples:
      rnecli retime arm.urdf path.csv -o traj.csv --acceleration-limit 10
      rnecli retime arm.urdf path.csv -o traj.csv --params payload.toml --effort-scale 0.8
      rnecli torques arm.urdf path.csv --retime --acceleration-limit 10 -o torques.csv
    """
    import time
    from pathlib import Path

    from .io import open_result_writer
    from .loaders import load_robot
    from .pipeline import TorqueOptions
    from .provenance import base_name, file_sha256, metadata_sidecar_path, write_metadata_sidecar

    started = time.perf_counter()
    click.get_current_context().meta["rnecli.stdout_output"] = output == "-"
    csv_output = output != "-" and output.lower().endswith(".csv")
    _refuse_overwriting({"ROBOT": robot, "PATH": path, "--params": params},
                        {"-o": output, "-o (its metadata)": metadata_sidecar_path(output) if csv_output else None,
                         "--rerun": retime_values.get("rerun_path")})
    model = load_robot(robot, params)
    _warn_model(robot, model, quiet)
    options = TorqueOptions(gravity=tuple(gravity), external_wrenches=_external_wrenches(model, wrench_values),
                            friction=friction, degrees=degrees,
                            default_position=_parse_default_positions(default_positions))
    rerun_values = {k: retime_values.pop(k) for k in list(retime_values) if k.startswith("rerun")}
    recorder = _rerun_recorder(model, robot, options, rerun_values)  # a viewer that cannot start fails now
    result = _retime_from_options(model, path, options, retime_values)
    info = {"tool": "rnecli", "version": __version__, "command": "retime", "robot": Path(robot).name,
            "robot_sha256": file_sha256(robot), "path": Path(path).name,
            "params": base_name(params), "gravity": [float(g) for g in gravity],
            "friction": friction, "duration": result.duration, "grid_size": result.grid_size,
            "toppra_return_code": result.return_code,
            **{k: v for k, v in retime_values.items()}}
    t = result.trajectory
    with open_result_writer(output, model.independent_names, quantities=("position", "velocity", "acceleration"),
                            metadata=info) as writer:
        # 'effort' (the torques the motion needs) is not a CSV column here; MCAP JointState carries it.
        writer.write({"time": t.time, "position": t.position, "velocity": t.velocity,
                      "acceleration": t.acceleration, "effort": result.effort})
    write_metadata_sidecar(output, info)
    if not quiet:
        _print_retime_summary(model, result, time.perf_counter() - started)
        if output != "-":
            click.echo(f"  wrote {output}", err=True)
    if recorder is not None:
        import dataclasses

        from .pipeline import compute_torques

        with recorder:
            recorder.record(compute_torques(model, t, dataclasses.replace(options, degrees=False, default_position={})),
                            trajectory_name=Path(path).name, derivatives="retimed (toppra)")
        if not quiet:
            click.echo(f"rnecli: {recorder.description()}", err=True)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
