"""``rnecli retime``: the time-optimal trajectory along a path of waypoints, file to file
(:func:`rnecli.run.run_retime`), with its summary on standard error."""

from __future__ import annotations

import click

from .. import console
from ..errors import EXIT_LIMIT_EXCEEDED
from .common import check_writable_outputs, refuse_overwriting, sidecar, table_width, verdict_line, warn_model
from .options import (Analysis, FilePath, Plot, RetimeLimits, Rerun, TorqueModel, analysis_options, cache_option,
                      model_cache, output_option, plot_option, quiet_option, rerun_options, retime_limit_options,
                      torque_model_options)


@click.command("retime")
@click.argument("robot", type=FilePath(dir_okay=False))
@click.argument("path", type=FilePath(dir_okay=False))
@output_option("Trajectory file (time, position/…, velocity/…, acceleration/… and effort/… = the torques the "
               "motion needs, per joint); its extension chooses the format (.csv, .parquet, .feather, or .mcap: "
               "JointState messages with effort = those torques, and the robot on /tf). '-' writes CSV to "
               "standard output.")
@retime_limit_options()
@torque_model_options(path=True)
@quiet_option("Print nothing on success.")
@analysis_options(retime=True)
@rerun_options()
@plot_option()
@cache_option()
@click.pass_context
def retime_command(ctx, robot, path, output, quiet, **_):  # the other values: read back as the groups' objects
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
    prints the duration, the peak utilisation of each limit, each joint's peak |τ| (N·m, N) and
    when, and which limit binds along the path, stretch by stretch (--plot draws it all).

    If no trajectory satisfies the limits, nothing is written and the exit status is 5.

    The retimed trajectory's report (as `rnecli torques` prints it: peaks, RMS, % of each limit,
    power, work; --report FILE.json, --table-format) follows, checked with --effort-margin and
    --velocity-margin: with --fail-on-limit, a limit exceeded there (e.g. a margin below 1, or
    viscous damping, which the constraint leaves out) gives exit status 4.

    \b
    Examples:
      rnecli retime arm.urdf path.csv -o traj.csv --acceleration-limit 10
      rnecli retime arm.urdf path.csv -o traj.csv --params payload.toml --effort-scale 0.8
      rnecli retime arm.urdf path.csv -o traj.csv --acceleration-limit 10 --report r.json --fail-on-limit
      rnecli torques arm.urdf path.csv --retime --acceleration-limit 10 -o torques.csv
    """
    import time
    from pathlib import Path

    from ..analysis import ReportAccumulator
    from ..loaders import load_robot
    from ..provenance import command_line
    from ..run import RETIMED, run_retime
    from ..session import write_text

    console.configure(quiet=quiet)
    started = time.perf_counter()
    model_options, limits, rerun = TorqueModel.from_params(ctx), RetimeLimits.from_params(ctx), Rerun.from_params(ctx)
    analysis = Analysis.from_params(ctx)
    ctx.meta["rnecli.stdout_output"] = output == "-"
    plot = Plot.from_params(ctx)
    plot.check()
    outputs = {"-o": output, "-o (its metadata)": sidecar(output), "--rerun": rerun.rerun_path,
               "--report": analysis.report_path, "--plot": plot.plot_path}
    refuse_overwriting({"ROBOT": robot, "PATH": path, "--params": model_options.params}, outputs)
    check_writable_outputs(outputs)  # before retiming, which may take long
    analysis.check_outputs(output)
    model = load_robot(robot, model_options.params, payloads=model_options.payloads(), cache=model_cache(ctx))
    warn_model(robot, model, quiet)
    options = model_options.torque_options(model)
    recorder = rerun.recorder(model, robot, options)  # a viewer that cannot start fails now
    record = {"argv": command_line(ctx.meta.get("rnecli.argv")), "margins": {"effort": analysis.effort_margin,
                                                  "velocity": analysis.velocity_margin}}
    try:
        run = run_retime(robot, path, output, options, limits.settings(), params=model_options.params, model=model,
                         record=record)
    except BaseException:
        if recorder is not None:
            recorder.abort()  # no partial recording
        raise
    if not quiet and analysis.report_format != "json":
        print_retime_summary(model, run.result, time.perf_counter() - started)
        if output != "-":
            click.echo(f"  wrote {output}", err=True)
    torques = run.torques()
    plotter = plot.plotter(model, effort_margin=analysis.effort_margin, velocity_margin=analysis.velocity_margin,
                           title=f"{model.name}: {Path(path).name} retimed")
    if plotter is not None:
        plotter.on_chunk(torques)
        plotter.write(plot.plot_path)
    if recorder is not None:
        with recorder:
            recorder.record(torques, trajectory_name=Path(path).name, derivatives=RETIMED)
        console.note(f"rnecli: {recorder.description()}")
    # The retimed motion's report, as torques prints it for a trajectory (viscous damping included).
    accumulator = ReportAccumulator(model, effort_margin=analysis.effort_margin,
                                    velocity_margin=analysis.velocity_margin)
    accumulator.on_chunk(torques)
    report = accumulator.finish(RetimeSummary(info={**run.info, "trajectory": Path(path).name},
                                              output="" if output == "-" else str(output),
                                              elapsed=time.perf_counter() - started))
    console.note(report.format(analysis.report_format, width=table_width()))
    if analysis.report_path:
        write_text(analysis.report_path, report.to_json() + "\n")
    if analysis.report_format != "json":
        console.note(verdict_line("rnecli", report.violations, analysis.fail_on_limit))
    if analysis.fail_on_limit and not report.passed:
        if quiet or analysis.report_format == "json":
            from ..analysis import violation_line

            console.emit(f"rnecli: {len(report.violations)} limit(s) exceeded:")
            for violation in report.violations:
                console.emit(violation_line(violation))
        ctx.exit(EXIT_LIMIT_EXCEEDED)


class RetimeSummary:
    """What the report takes of a run's summary, for a retimed path: its provenance record
    (``info``), the output's name and the wall time."""

    def __init__(self, *, info: dict, output: str, elapsed: float):
        self.info, self.output, self.elapsed = info, output, elapsed


def print_retime_summary(model, result, elapsed) -> None:
    """The retiming's duration, grid and the peak utilisation of each limit per joint, on stderr."""
    import math

    echo = lambda line: click.echo(line, err=True)  # noqa: E731
    kept = len(result.kept_waypoints)
    timing = "" if elapsed is None else f" in {elapsed:.3g} s"
    echo(f"rnecli: retimed {kept} waypoints: duration {result.duration:.6g} s, toppra grid of {result.grid_size} "
         f"points{' (refined ' + str(result.refinements) + '×)' if result.refinements else ''}, "
         f"{result.trajectory.n_samples} samples{timing}")
    constrained = ("torque limit constrained" if result.use_torque else
                   "torque limit NOT constrained (--no-torque-limits)")
    echo(f"  peak utilisation of each limit over the samples, % ({constrained})")
    echo("  torque: the constraint's model (rigid body, loads, Coulomb friction); +viscous: with viscous damping,")
    echo("  which the constraint excludes")
    echo("  peak |τ|: the torque the samples need (N·m, N for a sliding joint; viscous included), and when")
    width = max(len(n) for n in model.independent_names)
    echo(f"  {'joint':<{width}}  {'velocity':>9} {'accel':>9} {'torque':>9} {'+viscous':>9}  {'peak |τ|':>13} "
         f"{'at s':>8}")

    def pct(value):
        return f"{'-':>9}" if not math.isfinite(value) else f"{100 * value:9.2f}"
    u = result.utilisation
    prismatic = model.is_prismatic[model.independent]
    for j, name in enumerate(model.independent_names):
        peak = ""
        if result.peak_effort is not None and result.peak_effort_time is not None:
            unit = "N" if prismatic[j] else "N·m"
            peak = f"  {result.peak_effort[j]:>9.4g} {unit:<3} {result.peak_effort_time[j]:>8.4g}"
        echo(f"  {name:<{width}}  {pct(u['velocity'][j])} {pct(u['acceleration'][j])} {pct(u['torque'][j])} "
             f"{pct(u['torque_with_viscous'][j])}{peak}")
    for line in binding_lines(result):
        echo(line)


def binding_lines(result) -> list[str]:
    """Which limit binds along the path, one line per stretch (time, share of the path, limit, peak)."""
    if not result.binding:
        return []
    lines = ["  binding limit along the path (where some sample is within 3 % of a limit):"]
    for b in result.binding:
        what = "no limit binding" if b.kind is None else f"{b.kind} of {b.joint}"
        lines.append(f"    t {b.t_start:8.3f} – {b.t_end:<8.3f} s   path {100 * b.s_start:5.1f} – "
                     f"{100 * b.s_end:5.1f} %   {what} (peak {100 * b.peak:.1f} %)")
    return lines
