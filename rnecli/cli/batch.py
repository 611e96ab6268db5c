"""``rnecli batch``: the ``torques`` computation over many trajectory files (:mod:`rnecli.batch`),
on local worker processes or a Dask cluster, with a table of the results on standard error."""

from __future__ import annotations

import click

from .. import defaults
from ..errors import EXIT_CLUSTER, EXIT_INTERNAL, EXIT_LIMIT_EXCEEDED, EXIT_SOME_FAILED
from .common import warn_model
from .options import (Analysis, FiniteFloatRange, McapInput, McapOutput, TorqueModel, analysis_options,
                      mcap_options, quiet_option, torque_model_options)
from .options import FilePath


@click.command()
@click.argument("robot", type=FilePath(dir_okay=False))
@click.argument("inputs", nargs=-1, required=True, metavar="INPUTS...")
@click.option("-d", "--output-dir", required=True, metavar="DIR",
              help="Folder (or fsspec URL) for the results: one per input, same base name, plus report.json.")
@click.option("--output-format", type=click.Choice(defaults.BATCH_OUTPUT_FORMATS), default=defaults.BATCH_OUTPUT_FORMAT,
              show_default=True, help="Format (and extension) of each result file.")
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=None,
              help="Local worker processes (default: the number of cores; 1 runs in this process).")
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
@analysis_options(batch=True)
@mcap_options(batch=True)
@quiet_option("Print only failures (and no progress).")
@click.pass_context
def batch(ctx, robot, inputs, output_dir, output_format, jobs, scheduler, scheduler_timeout, skip_existing, quiet,
          **_):  # the torque model, analysis and MCAP values: read back as the groups' objects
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
    matches nothing, clashing output names); 7 DIR cannot be written; 8 the --scheduler
    cannot be reached; 130 interrupted (Ctrl-C), 143 SIGTERM, 129 SIGHUP.
    """
    from .. import batch as batch_lib
    from ..io import RESULT_FORMATS

    model_options, analysis = TorqueModel.from_params(ctx), Analysis.from_params(ctx)
    mcap_in, mcap_out = McapInput.from_params(ctx), McapOutput.from_params(ctx)
    extension = "." + output_format
    if extension not in RESULT_FORMATS:
        raise click.BadParameter(f"this build writes {', '.join(RESULT_FORMATS)} only", param_hint="--output-format")
    model = batch_lib.load_model(robot, model_options.params)
    warn_model(robot, model, quiet)
    options = model_options.torque_options(model)
    files = batch_lib.expand_inputs(inputs)
    # MCAP reader options go to the .mcap inputs only (a batch may mix formats); only those given,
    # so the reader's own defaults stay the defaults.
    mcap_read = mcap_in.reader_options(changed_only=True)
    if mcap_read and not any(f.lower().endswith(".mcap") for f in files):
        raise click.UsageError("--topic, --time-source, --salvage and --reorder-window apply to .mcap inputs, "
                               "and there are none")
    writer_options = {}
    if mcap_in.absolute_time:
        if extension != ".csv":
            raise click.BadParameter("applies to CSV results", param_hint="--absolute-time")
        writer_options["absolute_time"] = True
    if "output_topic" in mcap_out.changed:
        if extension != ".mcap":
            raise click.BadParameter("applies to MCAP results (--output-format mcap)", param_hint="--output-topic")
        writer_options["output_topic"] = mcap_out.output_topic
    job = batch_lib.BatchJob(robot=robot, params=model_options.params, options=options, output_dir=output_dir,
                             extension=extension, read_options={".mcap": mcap_read} if mcap_read else {},
                             writer_options=writer_options, analysis=analysis.settings())
    progress = batch_lib.Progress(len(files), enabled=None if not quiet else False)
    # A SIGTERM or SIGHUP (a CI job's timeout, `kill`) stops the batch as Ctrl-C does (workers stopped, no
    # partial files): the CLI's handler raises Terminated, a KeyboardInterrupt (cli.common.handle_signals).
    try:
        outcome = batch_lib.run_batch(job, files, workers=jobs, scheduler=scheduler, skip_existing=skip_existing,
                                      on_result=progress.update, scheduler_timeout=scheduler_timeout)
    finally:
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
        ctx.exit(EXIT_INTERNAL)
    if outcome.failed:
        ctx.exit(EXIT_SOME_FAILED)
    over = [r for r in outcome.results if r.violations]
    if analysis.fail_on_limit and over:
        click.echo(f"rnecli: limits exceeded in {len(over)} of {len(files)} files", err=True)
        ctx.exit(EXIT_LIMIT_EXCEEDED)
