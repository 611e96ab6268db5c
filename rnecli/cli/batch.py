"""``rnecli batch``: the ``torques`` computation over many trajectory files (:mod:`rnecli.batch`),
on local worker processes or a Dask cluster, with a table of the results on standard error."""

from __future__ import annotations

import click

from .. import console, defaults
from ..errors import EXIT_CLUSTER, EXIT_INTERNAL, EXIT_LIMIT_EXCEEDED, EXIT_SOME_FAILED
from .common import warn_model
from .options import (Analysis, FiniteFloatRange, FloatingBase, LogReading, McapInput, McapOutput, McapViewer,
                      TorqueModel, analysis_options, cache_option, flag, floating_base_options, jobs_option,
                      log_reading_options, mcap_options, mcap_viewer_options, model_cache, quiet_option,
                      torque_model_options)
from .options import FilePath


@click.command()
@click.argument("robot", type=FilePath(dir_okay=False))
@click.argument("inputs", nargs=-1, required=True, metavar="INPUTS...")
@click.option("-d", "--output-dir", required=True, metavar="DIR",
              help="Folder (or fsspec URL) for the results: one per input, same base name, plus report.json.")
@click.option("--output-format", default=defaults.BATCH_OUTPUT_FORMAT, show_default=True, metavar="EXT",
              help="Format of each result file, named by its extension as torques -o names it (csv, mcap, or any "
                   "other result format of this build; a leading dot is optional).")
@jobs_option(batch=True)
@click.option("--scheduler", metavar="ADDRESS",
              help="Run on an existing Dask distributed cluster (e.g. tcp://10.0.0.5:8786) instead of local "
                   "processes; needs pip install 'rnecli[dask]'. Inputs and outputs must be paths (or URLs) "
                   "the workers can reach.")
@click.option("--scheduler-timeout", type=FiniteFloatRange(min=0, min_open=True), default=defaults.SCHEDULER_TIMEOUT,
              show_default=True, metavar="SECONDS",
              help="How long to try reaching the --scheduler before giving up (exit status "
                   f"{EXIT_CLUSTER}): a refused connection, a listener that never answers, another protocol.")
@click.option("--skip-existing", is_flag=True,
              help="Leave out inputs whose result is newer than the input, the robot file and the params file.")
@torque_model_options()
@floating_base_options()
@analysis_options(batch=True)
@mcap_options(batch=True)
@mcap_viewer_options(batch=True)
@log_reading_options()
@quiet_option("Print only failures (and no progress).")
@cache_option()
@click.pass_context
def batch(ctx, robot, inputs, output_dir, output_format, jobs, scheduler, scheduler_timeout, skip_existing, quiet,
          **_):  # the torque model, analysis and MCAP values: read back as the groups' objects
    """Joint torques of ROBOT along each of many trajectory files, in parallel.

    INPUTS are files, folders (their *.csv, *.mcap, *.parquet, *.feather, *.arrow, *.db3 and *.bag
    files, and the rosbag2 folders in them; a rosbag2 folder is one input) and glob patterns (quote them;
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
    matches nothing, clashing output names); 7 DIR cannot be written; 8 the --scheduler
    cannot be reached; 130 interrupted (Ctrl-C), 143 SIGTERM, 129 SIGHUP.
    """
    import sys

    from .. import batch as batch_lib
    from ..io import RESULT_FORMATS
    from ..provenance import command_line

    console.configure(quiet=quiet)
    model_options, analysis = TorqueModel.from_params(ctx), Analysis.from_params(ctx)
    mcap_in, mcap_out = McapInput.from_params(ctx), McapOutput.from_params(ctx)
    # Every format a result file's extension can name (the registry of rnecli.io), not a list of its own.
    extension = "." + output_format.lower().lstrip(".")
    if extension not in RESULT_FORMATS:
        raise click.BadParameter(f"expected one of {', '.join(f[1:] for f in RESULT_FORMATS)} (the result formats "
                                 f"of this build), got {output_format!r}", param_hint="--output-format")
    given = [name for name in ("payload_values", "payload_at_values") if name in model_options.changed]
    if given:
        raise click.BadParameter("is not a batch option (yet): put the payload in a --params file",
                                 param_hint="--payload" if given[0] == "payload_values" else "--payload-at")
        raise click.BadParameter(f"this build writes {', '.join(RESULT_FORMATS)} only", param_hint="--output-format")
    if model_cache(ctx) is False:  # --no-cache: this process and the local workers it starts (they inherit it)
        import os

        from ..loaders.cache import ENVIRONMENT_OFF
        os.environ[ENVIRONMENT_OFF] = "1"
    floating = FloatingBase.from_params(ctx)
    model = floating.model(batch_lib.load_model(robot, model_options.params), robot)  # checked once, up front
    warn_model(robot, model, quiet)
    options = model_options.torque_options(model)
    files = batch_lib.expand_inputs(inputs)
    # MCAP reader options go to the .mcap inputs only (a batch may mix formats); only those given,
    # so the reader's own defaults stay the defaults.
    mcap_read = mcap_in.reader_options(changed_only=True)
    from ..io import COLUMNAR_FORMATS, MESSAGE_LOG_FORMATS, is_message_log

    # A floating base's and the loads' MCAP/bag topics (an error when no input is an MCAP file or a bag).
    has_mcap = any(is_message_log(f) for f in files)
    auxiliary = floating.reader_options("inputs.mcap" if has_mcap else "inputs.csv", f"results{extension}")
    if any(auxiliary.get(key) for key in ("base_topic", "base_frame", "wrench_topics", "exerted_topics")):
        mcap_read.update(auxiliary)
    if mcap_read and not any(is_message_log(f) for f in files):
        raise click.UsageError("--topic, --time-source, --salvage and --reorder-window apply to .mcap inputs, "
                               "and there are none (nor rosbag2, .db3 or .bag inputs)")
    writer_options = {}
    if mcap_in.absolute_time:
        if extension not in (".csv", ".parquet", ".feather"):
            raise click.BadParameter("applies to CSV (or Parquet/Feather) results", param_hint="--absolute-time")
        writer_options["absolute_time"] = True
    if "output_topic" in mcap_out.changed:
        if extension != ".mcap":
            raise click.BadParameter("applies to MCAP results (--output-format mcap)", param_hint="--output-topic")
        writer_options["output_topic"] = mcap_out.output_topic
    world_frame = floating.tf_world_frame(model, f"results{extension}")  # a floating base's /tf parent
    if world_frame:
        writer_options["tf_world_frame"] = world_frame
    viewer = McapViewer.from_params(ctx)
    for name in viewer.changed:
        if extension != ".mcap":
            raise click.BadParameter("applies to MCAP results (--output-format mcap)", param_hint=flag(name))
        writer_options[name] = getattr(viewer, name)  # run_torques takes the link-pose choices from here
    read_options = {key: dict(mcap_read) for key in MESSAGE_LOG_FORMATS} if mcap_read else {}
    reading = LogReading.from_params(ctx)
    if reading.time_unit is not None and not any(f.lower().endswith(".csv") for f in files):
        raise click.BadParameter("applies to CSV inputs, and there are none", param_hint="--time-unit")
    for key, value in LogReading(joint_maps=reading.joint_maps).reader_options("x.csv").items():
        for fmt in (".csv", *COLUMNAR_FORMATS, *MESSAGE_LOG_FORMATS):  # --map: every format
            read_options.setdefault(fmt, {})[key] = value
    if reading.time_unit is not None:
        read_options.setdefault(".csv", {})["time_unit"] = reading.time_unit
    job = batch_lib.BatchJob(robot=robot, params=model_options.params, options=options, output_dir=output_dir,
                             extension=extension, read_options=read_options,
                             writer_options=writer_options, analysis=analysis.settings(),
                             record={"margins": {"effort": analysis.effort_margin,
                                                 "velocity": analysis.velocity_margin},
                                     "argv": command_line(ctx.meta.get("rnecli.argv"))},
                             floating_base=floating.floating_base, centroidal=floating.centroidal)
    show = sys.stderr.isatty() and not quiet
    # Progress within files, by samples, when a terminal shows it (local runs; Dask reports files only).
    counter = batch_lib.sample_counter() if show and scheduler is None else None
    total_samples = None
    if counter is not None:
        from ..analysis import estimate_samples

        estimates = [estimate_samples(f) if not batch_lib.is_url(f) else None for f in files]
        total_samples = sum(e for e in estimates if e) if all(estimates) else None
    progress = batch_lib.Progress(len(files), enabled=show, samples=counter, total_samples=total_samples)
    # A SIGTERM or SIGHUP (a CI job's timeout, `kill`) stops the batch as Ctrl-C does (workers stopped, no
    # partial files): the CLI's handler raises Terminated, a KeyboardInterrupt (cli.common.handle_signals).
    try:
        outcome = batch_lib.run_batch(job, files, workers=jobs, scheduler=scheduler, skip_existing=skip_existing,
                                      on_result=progress.update, sample_counter=counter,
                                      scheduler_timeout=scheduler_timeout)
    finally:
        progress.close()
    shown = outcome.results if not quiet else [r for r in outcome.results if r.status == batch_lib.FAILED]
    if shown:
        click.echo("\n".join(batch_lib.format_table(shown)), err=True)
    for r in outcome.results:
        for warning in r.warnings:
            console.warn(f"{r.input}: {warning}")
    if not quiet or outcome.failed:
        click.echo(f"rnecli batch: {outcome.count(batch_lib.OK)} ok, {outcome.failed} failed, "
                   f"{outcome.count(batch_lib.SKIPPED)} skipped of {len(files)} in {outcome.elapsed:.3g} s; "
                   f"report: {outcome.report_path}", err=True)
    if outcome.internal_errors:
        first = next(r for r in outcome.results if r.internal)
        click.echo(f"rnecli: {outcome.internal_errors} internal error(s) (a bug: please report it); the first, "
                   f"on {first.input} (all are in the report):\n{first.error}", err=True)
        ctx.exit(EXIT_INTERNAL)
    if outcome.failed:
        ctx.exit(EXIT_SOME_FAILED)
    over = [r for r in outcome.results if r.violations]
    if analysis.fail_on_limit and over:
        click.echo(f"rnecli: limits exceeded in {len(over)} of {len(files)} files", err=True)
        ctx.exit(EXIT_LIMIT_EXCEEDED)
