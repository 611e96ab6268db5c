"""``rnecli torques``: joint torques along a trajectory file, file to file
(:func:`rnecli.run.run_torques`), with the analysis of :mod:`rnecli.session`, an optional
retiming first (``--retime``) and an optional Rerun recording; the summary goes to standard error."""

from __future__ import annotations

import click

from ..errors import EXIT_LIMIT_EXCEEDED
from .common import check_writable_outputs, refuse_overwriting, sidecar, warn_model
from .options import (Analysis, McapInput, McapOutput, Performance, RetimeLimits, Rerun, TorqueModel, ViewerError,
                      analysis_options, flag, mcap_options, output_option, performance_options, quiet_option,
                      rerun_options, retime_limit_options, torque_model_options)
from .options import FilePath
from .retime import print_retime_summary


@click.command()
@click.argument("robot", type=FilePath(dir_okay=False))
@click.argument("trajectory", type=FilePath(dir_okay=False))
@output_option("Result file; its extension chooses the format (.csv or .mcap). '-' writes CSV to standard output.")
@torque_model_options()
@quiet_option("Print nothing on success.")
@mcap_options()
@click.option("--retime", is_flag=True,
              help="TRAJECTORY is a path of waypoints (positions only, any time column ignored): first make it "
                   "the time-optimal trajectory under the limits (as `rnecli retime`), then compute its torques.")
@retime_limit_options()
@rerun_options()
@analysis_options()
@performance_options()
@click.pass_context
def torques(ctx, robot, trajectory, output, quiet, retime, **_):  # the other values: read back as the groups' objects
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
    1 internal error; 7 an output cannot be written or out of resources (disk full, read-only,
    file-size limit, out of memory); 143/129 SIGTERM/SIGHUP (as Ctrl-C, 130: nothing partial
    is kept). With --retime: 5 no feasible time parameterisation (nothing written).
    """
    import dataclasses

    from ..loaders import load_robot
    from ..run import retime_path, retimed_options, run_torques
    from ..session import DegreesHint, TorqueAnalysis

    model_options, limits = TorqueModel.from_params(ctx), RetimeLimits.from_params(ctx)
    mcap_in, mcap_out = McapInput.from_params(ctx), McapOutput.from_params(ctx)
    rerun, analysis, performance = Rerun.from_params(ctx), Analysis.from_params(ctx), Performance.from_params(ctx)
    ctx.meta["rnecli.stdout_output"] = output == "-"  # (--report - is written at the end)
    outputs = {"-o": output, "-o (its metadata)": sidecar(output), "--report": analysis.report_path,
               "--rerun": rerun.rerun_path, "--fit-friction": analysis.fit_friction_path}
    refuse_overwriting({"ROBOT": robot, "TRAJECTORY": trajectory, "--params": model_options.params}, outputs)
    check_writable_outputs(outputs)  # before loading, retiming or reading anything
    model = load_robot(robot, model_options.params)
    warn_model(robot, model, quiet)
    options = model_options.torque_options(model)
    read_options, writer_options = format_options(mcap_in, mcap_out, trajectory, output)
    options = dataclasses.replace(options, threads=performance.threads)
    read_options.setdefault("chunk_rows", performance.chunk_size)
    if output == "-" or output.lower().endswith(".csv"):
        writer_options["threads"] = performance.threads  # CSV formatting threads
    chunks = None
    if not retime:
        if limits.changed:
            raise click.UsageError(f"{flag(limits.changed[0])} applies only with --retime")
    else:
        result = retime_path(model, trajectory, options, limits.settings())
        if not quiet:
            print_retime_summary(model, result, None)
        chunks = [result.trajectory]
        options = retimed_options(options)  # the retimed trajectory is in model units, with its exact q̇ and q̈
    analysis.check_outputs(output)
    session = TorqueAnalysis(model, options, analysis.settings(), trajectory=trajectory,
                             fit_friction=analysis.fit_friction_path is not None,
                             progress=performance.show_progress(quiet))
    recorder = None
    try:
        recorder = rerun.recorder(model, robot, options)
        degrees_hint = DegreesHint(model) if not options.degrees else None
        observers = [*session.observers, *([recorder] if recorder is not None else []),
                     *([degrees_hint] if degrees_hint is not None else [])]
        summary = run_torques(robot, trajectory, output, options, params=model_options.params, model=model,
                              chunks=chunks, extra_series=session.extra_series, observers=observers,
                              read_options=read_options, writer_options=writer_options)
    except BaseException as error:
        if recorder is not None:
            recorder.abort()  # no partial recording
        if type(error).__name__ == "ViewerUnavailableError":  # the viewer went away at the end
            raise ViewerError(f"{error} (the torque output was written)") from None
        raise
    finally:
        session.close()
    for warning in summary.warnings if not quiet else ():
        click.echo(f"rnecli: warning: {warning}", err=True)
    hint = degrees_hint.message() if degrees_hint is not None and not quiet else None
    if hint:
        click.echo(f"rnecli: warning: {trajectory}: {hint}", err=True)
    if not quiet and analysis.report_format != "json":
        metadata = sidecar(output)
        shown = f" (metadata: {metadata})" if metadata is not None else ""
        click.echo(f"rnecli: {model.dof} joints, derivatives: {summary.info.derivatives}; wrote "
                   f"{'standard output' if output == '-' else output}{shown} in {summary.elapsed:.3g} s", err=True)
        if recorder is not None:
            click.echo(f"rnecli: {recorder.description()}", err=True)
    report = session.report()
    if not quiet:
        click.echo(report.format(analysis.report_format), err=True)
        if report.friction_fit:
            from ..analysis import fit_warnings

            for warning in fit_warnings(report.friction_fit):
                click.echo(f"rnecli: warning: --fit-friction: {warning}", err=True)
    session.write(report_path=analysis.report_path, fit_path=analysis.fit_friction_path, robot=robot,
                  trajectory=trajectory)
    if analysis.fail_on_limit and not report.passed:
        if quiet or analysis.report_format == "json":  # the table did not list them
            from ..analysis import violation_line

            click.echo(f"rnecli: {len(report.violations)} limit(s) exceeded:", err=True)
            for violation in report.violations:
                click.echo(violation_line(violation), err=True)
        ctx.exit(EXIT_LIMIT_EXCEEDED)


def format_options(mcap_in: McapInput, mcap_out: McapOutput, trajectory, output) -> tuple[dict, dict]:
    """The reader's and the writer's options for this trajectory and output. An MCAP-only option
    on a CSV run would be silently ignored: it is a usage error instead (unless given with its
    default value, which changes nothing)."""
    mcap_input = str(trajectory).lower().endswith(".mcap")
    mcap_output = str(output).lower().endswith(".mcap")
    read_options: dict = {}
    writer_options: dict = {}
    if mcap_out.copy_input and not (mcap_input and mcap_output):
        raise click.BadParameter("needs an .mcap trajectory and an .mcap output", param_hint="--copy-input")
    if mcap_input:
        read_options.update(mcap_in.reader_options())
    else:
        for name in McapInput.READER_FIELDS:
            if name in mcap_in.changed:
                raise click.BadParameter("only applies to .mcap trajectories", param_hint=flag(name))
    if mcap_in.absolute_time and not (mcap_input and not mcap_output):
        raise click.BadParameter("only applies to CSV output from an .mcap trajectory (a CSV trajectory's "
                                 "time is kept as it is; MCAP output keeps the stamps)", param_hint="--absolute-time")
    if mcap_output:
        writer_options.update(output_topic=mcap_out.output_topic, format=mcap_out.mcap_format,
                              copy_input=trajectory if mcap_out.copy_input else None, salvage=mcap_in.salvage)
    else:
        for name in ("output_topic", "mcap_format"):
            if name in mcap_out.changed:
                raise click.BadParameter("only applies to an .mcap output", param_hint=flag(name))
        writer_options["absolute_time"] = mcap_in.absolute_time
    return read_options, writer_options
