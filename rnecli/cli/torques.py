"""``rnecli torques``: joint torques along a trajectory file, file to file
(:func:`rnecli.run.run_torques`), with the analysis of :mod:`rnecli.session`, an optional
retiming first (``--retime``) and an optional Rerun recording; the summary goes to standard error."""

from __future__ import annotations

import click

from .. import console
from ..errors import EXIT_LIMIT_EXCEEDED
from .common import check_writable_outputs, refuse_overwriting, sidecar, table_width, verdict_line, warn_model
from .options import (Analysis, FloatingBase, LogReading, McapInput, McapOutput, McapViewer, Performance,
                      Plot, RetimeLimits, Rerun, RobotSource, TorqueModel, ViewerError, Window, analysis_options,
                      cache_option, flag, floating_base_options, log_reading_options, mcap_options,
                      mcap_viewer_options, model_cache, output_option, performance_options, plot_option, quiet_option,
                      rerun_options, retime_limit_options, robot_source_options, torque_model_options, verbose_option,
                      window_options)


@click.command()
@click.argument("robot", type=click.Path(), metavar="[ROBOT]")
@click.argument("trajectory", type=click.Path(allow_dash=True), required=False, metavar="TRAJECTORY")
@output_option("Result file; its extension chooses the format (.csv, .mcap, .parquet, or .feather/.arrow: Arrow "
               "IPC). '-' writes CSV to standard output. Without -o, a check-only run (with --fail-on-limit, "
               "--report or --fit-friction): nothing is written but the report (and the fit).",
               required=False)
@torque_model_options()
@floating_base_options()
@quiet_option("Print nothing on success (no summary, no warnings, no progress); errors and --fail-on-limit "
              "violations still print.")
@verbose_option()
@window_options()
@mcap_options()
@mcap_viewer_options()
@log_reading_options()
@robot_source_options()
@click.option("--retime", is_flag=True,
              help="TRAJECTORY is a path of waypoints (positions only, any time column ignored): first make it "
                   "the time-optimal trajectory under the limits (as `rnecli retime`), then compute its torques.")
@retime_limit_options()
@rerun_options()
@analysis_options()
@plot_option()
@performance_options()
@cache_option()
@click.pass_context
def torques(ctx, robot, trajectory, output, quiet, verbose, retime, **_):  # the rest: read back as the groups' objects
    """Joint torques (N·m) and forces (N) of ROBOT along TRAJECTORY.

    ROBOT is a .urdf, a .xacro or a DH .toml. TRAJECTORY is a CSV with a 'time' column (s) and
    'position/<joint>' columns (a bare '<joint>' header also means position), optionally
    'velocity/…', 'acceleration/…' and measured 'effort/…'; columns are matched to the model by
    joint name. Missing velocities/accelerations are derived (--derive). '-' reads the CSV from
    standard input (so does a FIFO or /dev/stdin).

    Loads that vary in time: columns 'wrench/<link>/force/x|y|z' (N) and
    'wrench/<link>/moment/x|y|z' (N·m), with the meaning of --wrench (what LINK exerts on its
    environment, link frame, moment about the link origin; any link or fixed frame; added to the
    --wrench loads). A force/torque sensor measures the opposite (the wrench applied to it): negate
    such columns. A humanoid, legged or mobile robot: --floating-base (base/… columns).

    TRAJECTORY may also be an MCAP file (e.g. `ros2 bag record -s mcap`) with a
    sensor_msgs/msg/JointState topic (CDR or JSON) or foxglove.JointStates (JSON or protobuf,
    accelerations used when given); joints are matched by name in every message. Or a ROS bag:
    a rosbag2 folder (or its metadata.yaml; MCAP or sqlite3 storage, split files read in order as
    one stream), a .db3, or a ROS 1 .bag; the MCAP options (--topic, --time-source, ...) apply to
    bags too. TRAJECTORY and OUTPUT may be Parquet or Feather (.parquet, .feather, .arrow) too,
    with the CSV's columns. An .mcap OUTPUT holds plain JointState messages (effort = computed
    torques) that Foxglove, PlotJuggler and `ros2 bag play` open as they are; for a URDF robot
    also /tf, /tf_static and /robot_description, so that Foxglove's 3D panel draws the robot
    moving from the output alone (--no-tf: not).

    ROBOT may also be a .xacro (expanded with --xacro-arg NAME:=VALUE), and may be omitted (or be
    a bag itself) when TRAJECTORY is a bag or MCAP file carrying /robot_description
    (std_msgs/msg/String): the robot is then the bag's, and the run says so on standard error
    ("robot: /robot_description of BAG"). package:// meshes and $(find pkg) are looked up in
    --package-path, ROS_PACKAGE_PATH and AMENT_PREFIX_PATH.
    CSV exports of other tools are read too: PlotJuggler's '__time' and
    '/joint_states/<joint>/position', a 'Time' column, a units row under the header, time in
    ms/us/ns (--time-unit); --map FILE_NAME=MODEL_NAME renames a log's joints to the robot's.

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
      rnecli torques arm.urdf motion.csv -o torques.mcap --start-time 2026-12-16T09:00:00Z   # robot on /tf
      rnecli torques arm.urdf bag.mcap -o torques.csv --absolute-time
      rnecli torques arm.urdf.xacro rosbag2_2024_05_01/ -o torques.mcap --xacro-arg prefix:=left_
      rnecli torques recording_with_robot_description/ -o torques.csv      # the bag's own robot
      rnecli torques arm.urdf plotjuggler_export.csv -o torques.csv --map shoulder=arm_joint1
      rnecli torques arm.urdf path.csv --retime --acceleration-limit 10 -o torques.csv
      rnecli torques arm.urdf motion.csv -o out.csv --fail-on-limit --effort-margin 0.9 --report r.json
      rnecli torques arm.urdf motion.csv --fail-on-limit        # check only: no output file
      rnecli torques arm.urdf log.csv -o part.csv --start 10 --end 20 --every 10
      generate_motion | rnecli torques arm.urdf - -o torques.csv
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
    from pathlib import Path

    from ..floating import floating_extra_columns
    from ..loaders import load_robot
    from ..run import retime_path, retimed_chunk, retimed_options, run_torques
    from ..session import DegreesHint, TorqueAnalysis

    from ..analysis.usage import InputUsage
    from ..provenance import command_line

    console.configure(quiet=quiet, verbose=verbose)
    if trajectory is None:  # one argument: the trajectory, a bag carrying its robot
        robot, trajectory = None, robot
    robot_file = ctx.with_resource(RobotSource.from_params(ctx).open(robot, trajectory))
    if robot is None or str(robot_file.path) != str(robot):
        console.note(f"rnecli: robot: {robot_file.label}")
        robot = str(robot_file.path)
    log_reading = LogReading.from_params(ctx)
    model_options, limits = TorqueModel.from_params(ctx), RetimeLimits.from_params(ctx)
    mcap_in, mcap_out, viewer = McapInput.from_params(ctx), McapOutput.from_params(ctx), McapViewer.from_params(ctx)
    rerun, analysis, performance = Rerun.from_params(ctx), Analysis.from_params(ctx), Performance.from_params(ctx)
    plot = Plot.from_params(ctx)
    plot.check()
    window = Window.from_params(ctx).sample_window()
    if output is None and not (analysis.fail_on_limit or analysis.report_path or analysis.fit_friction_path):
        raise click.UsageError("Missing option '-o' / '--output' (only a check-only run, with --fail-on-limit, "
                               "--report or --fit-friction, writes no output)")
    ctx.meta["rnecli.stdout_output"] = output == "-"  # (--report - is written at the end)
    outputs = {"-o": output, "-o (its metadata)": sidecar(output) if output else None,
               "--report": analysis.report_path,
               "--rerun": rerun.rerun_path, "--fit-friction": analysis.fit_friction_path,
               "--plot": plot.plot_path}
    refuse_overwriting({"ROBOT": robot, "TRAJECTORY": trajectory, "--params": model_options.params}, outputs)
    check_writable_outputs(outputs)  # before loading, retiming or reading anything
    floating = FloatingBase.from_params(ctx)
    model = floating.model(load_robot(robot, model_options.params, payloads=model_options.payloads(),
                                      cache=model_cache(ctx)), robot)
    warn_model(robot, model, quiet)
    options = model_options.torque_options(model)
    read_options, writer_options = format_options(mcap_in, mcap_out, trajectory, output)
    read_options.update(floating.reader_options(trajectory, output))
    viewer.check(trajectory, output)
    if viewer.start_time is not None:
        writer_options["start_time_ns"] = viewer.start_time_ns()
    read_options.update(log_reading.reader_options(trajectory))
    options = dataclasses.replace(options, threads=performance.threads)
    read_options.setdefault("chunk_rows", performance.chunk_size)
    if output is not None and (output == "-" or output.lower().endswith(".csv")):
        writer_options["threads"] = performance.threads  # CSV formatting threads
    chunks = None
    total = None
    if not retime:
        if limits.changed:
            raise click.UsageError(f"{flag(limits.changed[0])} applies only with --retime")
    else:
        from ..resources import resume_garbage_collection

        resume_garbage_collection()  # the time parameterisation is long work of its own, before any chunk
        result = retime_path(model, trajectory, options, limits.settings())
        if not quiet:
            from .retime import print_retime_summary  # here: a run without --retime does not import `retime`

            print_retime_summary(model, result, None)
        chunks = [retimed_chunk(result)]  # as `retime` writes it: with its efforts
        total = result.trajectory.n_samples
        options = retimed_options(options)  # the retimed trajectory is in model units, with its exact q̇ and q̈
    analysis.check_outputs(output)
    record = {"margins": {"effort": analysis.effort_margin, "velocity": analysis.velocity_margin},
              "argv": command_line(ctx.meta.get("rnecli.argv")),
              **({"window": window.record()} if window.selects else {})}
    recorder = None
    session = None
    try:
        # The recording first: Rerun's own log lines (its URDF importer) come before the progress line.
        recorder = rerun.recorder(model, robot, options)
        session = TorqueAnalysis(model, options, analysis.settings(), trajectory=trajectory,
                                 fit_friction=analysis.fit_friction_path is not None,
                                 progress=performance.show_progress(quiet), topics=mcap_in.topics,
                                 total=total if total is not None else (0 if window.selects else None))
        degrees_hint = DegreesHint(model, session.accumulator) if not options.degrees else None
        plotter = plot.plotter(model, effort_margin=analysis.effort_margin, velocity_margin=analysis.velocity_margin,
                               title=f"{model.name}: {Path(str(trajectory)).name}")
        usage = InputUsage(model, trajectory, default_position=options.default_position) if verbose else None
        observers = [*session.observers, *([recorder] if recorder is not None else []),
                     *([degrees_hint] if degrees_hint is not None else []), *([usage] if usage else []),
                     *([plotter] if plotter is not None else [])]
        summary = run_torques(robot, trajectory, output, options, params=model_options.params, model=model,
                              chunks=chunks, extra_series=session.extra_series, observers=observers,
                              read_options=read_options, writer_options=writer_options, record=record,
                              window=window, **viewer.run_options(),
                              extra_columns=floating_extra_columns(model, centroidal=floating.centroidal,
                                                                   components=analysis.components),
                              tf_world_frame=floating.tf_world_frame(model, output))
    except BaseException as error:
        if recorder is not None:
            recorder.abort()  # no partial recording
        if type(error).__name__ == "ViewerUnavailableError":  # the viewer went away at the end
            raise ViewerError(f"{error} (the torque output was written)") from None
        raise
    finally:
        if session is not None:
            session.close()
    for warning in summary.warnings:
        console.warn(warning)
    hint = degrees_hint.message() if degrees_hint is not None else None
    if hint:
        console.warn(f"{trajectory}: {hint}")
    if analysis.report_format != "json":
        metadata = sidecar(output) if output else None
        shown = f" (metadata: {metadata})" if metadata is not None else ""
        wrote = ("checked (no output written)" if output is None else
                 f"wrote {'standard output' if output == '-' else output}{shown}")
        console.note(f"rnecli: {model.dof} joints, derivatives: {summary.info.derivatives}; {wrote} in "
                     f"{summary.elapsed:.3g} s")
        if recorder is not None:
            console.note(f"rnecli: {recorder.description()}")
    report = session.report()
    if not console.is_quiet():  # (the table's text is made only to be shown)
        console.note(report.format(analysis.report_format, width=table_width()))
    if report.friction_fit:
        from ..analysis import fit_warnings

        for warning in fit_warnings(report.friction_fit):
            console.warn(f"--fit-friction: {warning}")
    session.write(report_path=analysis.report_path, fit_path=analysis.fit_friction_path, robot=robot,
                  trajectory=trajectory)
    if plotter is not None:
        plotter.write(plot.plot_path, report=report)
    if analysis.report_format != "json":
        console.note(verdict_line("rnecli", report.violations, analysis.fail_on_limit))
    if analysis.fail_on_limit and not report.passed:
        if quiet or analysis.report_format == "json":  # the table did not list them
            from ..analysis import violation_line

            console.emit(f"rnecli: {len(report.violations)} limit(s) exceeded:")
            for violation in report.violations:
                console.emit(violation_line(violation))
        ctx.exit(EXIT_LIMIT_EXCEEDED)



def format_options(mcap_in: McapInput, mcap_out: McapOutput, trajectory, output) -> tuple[dict, dict]:
    """The reader's and the writer's options for this trajectory and output. An MCAP-only option
    on a CSV run would be silently ignored: it is a usage error instead (unless given with its
    default value, which changes nothing)."""
    from ..io import is_message_log

    mcap_input = is_message_log(trajectory)  # MCAP, or a bag: the same reader options
    mcap_output = output is not None and str(output).lower().endswith(".mcap")
    read_options: dict = {}
    writer_options: dict = {}
    if mcap_out.copy_input and not (str(trajectory).lower().endswith(".mcap") and mcap_output):
        raise click.BadParameter("needs an .mcap trajectory and an .mcap output", param_hint="--copy-input")
    if mcap_input:
        read_options.update(mcap_in.reader_options())
    else:
        for name in McapInput.READER_FIELDS:
            if name in mcap_in.changed:
                raise click.BadParameter("only applies to .mcap and bag trajectories", param_hint=flag(name))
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
