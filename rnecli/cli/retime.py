"""``rnecli retime``: the time-optimal trajectory along a path of waypoints, file to file
(:func:`rnecli.run.run_retime`), with its summary on standard error."""

from __future__ import annotations

import click

from .common import check_writable_outputs, refuse_overwriting, sidecar, warn_model
from .options import (RetimeLimits, Rerun, TorqueModel, output_option, quiet_option, rerun_options,
                      retime_limit_options, torque_model_options)
from .options import FilePath


@click.command("retime")
@click.argument("robot", type=FilePath(dir_okay=False))
@click.argument("path", type=FilePath(dir_okay=False))
@output_option("Trajectory file (time, position/…, velocity/…, acceleration/… per joint); its extension chooses "
               "the format (.csv, or .mcap: JointState messages with effort = the torques the motion needs). "
               "'-' writes CSV to standard output.")
@retime_limit_options()
@torque_model_options(path=True)
@quiet_option("Print nothing on success.")
@rerun_options()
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

    from ..loaders import load_robot
    from ..run import RETIMED, run_retime

    started = time.perf_counter()
    model_options, limits, rerun = TorqueModel.from_params(ctx), RetimeLimits.from_params(ctx), Rerun.from_params(ctx)
    ctx.meta["rnecli.stdout_output"] = output == "-"
    outputs = {"-o": output, "-o (its metadata)": sidecar(output), "--rerun": rerun.rerun_path}
    refuse_overwriting({"ROBOT": robot, "PATH": path, "--params": model_options.params}, outputs)
    check_writable_outputs(outputs)  # before retiming, which may take long
    model = load_robot(robot, model_options.params)
    warn_model(robot, model, quiet)
    options = model_options.torque_options(model)
    recorder = rerun.recorder(model, robot, options)  # a viewer that cannot start fails now
    try:
        run = run_retime(robot, path, output, options, limits.settings(), params=model_options.params, model=model)
    except BaseException:
        if recorder is not None:
            recorder.abort()  # no partial recording
        raise
    if not quiet:
        print_retime_summary(model, run.result, time.perf_counter() - started)
        if output != "-":
            click.echo(f"  wrote {output}", err=True)
    if recorder is not None:
        with recorder:
            recorder.record(run.torques(), trajectory_name=Path(path).name, derivatives=RETIMED)
        if not quiet:
            click.echo(f"rnecli: {recorder.description()}", err=True)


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
    width = max(len(n) for n in model.independent_names)
    echo(f"  {'joint':<{width}}  {'velocity':>9} {'accel':>9} {'torque':>9} {'+viscous':>9}")

    def pct(value):
        return f"{'-':>9}" if not math.isfinite(value) else f"{100 * value:9.2f}"
    u = result.utilisation
    for j, name in enumerate(model.independent_names):
        echo(f"  {name:<{width}}  {pct(u['velocity'][j])} {pct(u['acceleration'][j])} {pct(u['torque'][j])} "
             f"{pct(u['torque_with_viscous'][j])}")
