"""``rnecli identify``: inertial and friction parameters from logs with measured effort
(:func:`rnecli.identify.identify_logs`), written as a ``--params`` TOML file, with a report."""

from __future__ import annotations

import click

from .common import refuse_overwriting, warn_model
from .options import (Identify, LogReading, McapInput, Performance, Rerun, TorqueModel, flag, identify_options,
                      log_reading_options, mcap_options, output_option, performance_options, quiet_option,
                      rerun_options, torque_model_options)


@click.command("identify")
@click.argument("robot", type=click.Path(dir_okay=False))
@click.argument("logs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@output_option("The identified parameters as a --params TOML file ('-' = standard output): [link.X] merged = "
               "true (mass, com, inertia of the whole body of X) per identified body, [joint.J] damping and "
               "friction. Use it as it is: rnecli torques ROBOT LOG --params FILE.")
@identify_options()
@torque_model_options(identify=True)
@mcap_options(input_only=True)
@log_reading_options()
@rerun_options(identify=True)
@quiet_option("Print no report table.")
@performance_options()
@click.pass_context
def identify_command(ctx, robot, logs, output, quiet, **_):  # the other values: read back as the groups' objects
    """Identify ROBOT's inertial and friction parameters from LOGs with measured effort.

    LOGs are trajectories with measured effort (CSV 'effort/<joint>' columns, MCAP JointState
    effort), several at once. The model is linear in the parameters, τ = Y(q, q̇, q̈) θ: per moving
    body (bodies merged through fixed joints count as one) its mass, first moment m·c and inertia,
    per joint its viscous and Coulomb friction. The normal equations are summed chunk by chunk, so
    any log length runs in bounded memory.

    \b
    What it does:
      1. base parameters: the combinations the logs determine (numerical rank), listed in the report;
      2. least squares on them, each joint weighted by its noise (estimated from the fit);
      3. physically consistent parameters closest to ROBOT's (mass > 0, inertia positive definite and
         satisfying the triangle inequality), reproducing that fit.
    A log that leaves base parameters undetermined (a joint that never moves) is an error naming them.

    Logged positions alone: use --derive savgol --window N (q̈ from noisy positions needs smoothing).
    Known loads (--wrench, --wrench-on, or wrench/<link>/… columns of a log) are subtracted from the
    measured effort before the fit: they are not identified.

    \b
    Report (standard error; --report FILE.json): base-parameter count, condition number of the base
    regressor, each joint's noise and residual RMS with ROBOT's parameters and with the identified
    ones (on --validate logs too), each base parameter's relative standard deviation, and the poorly
    excited ones (relative std > 10 %).

    \b
    Examples:
      rnecli identify arm.urdf log1.csv log2.mcap -o identified.toml --validate log3.csv
      rnecli identify arm.urdf payload.csv -o payload.toml --only tool0 --report payload.json
      rnecli identify arm.urdf log.csv -o friction.toml --no-inertia
      rnecli torques arm.urdf log3.csv -o out.csv --params identified.toml
    """
    import dataclasses

    import time

    from ..chunking import chunk_rows as automatic_chunk_rows
    from ..identify import identify_logs, params_toml
    from ..loaders import load_robot
    from ..provenance import base_name
    from ..session import write_text

    started = time.perf_counter()
    model_options, settings, performance = TorqueModel.from_params(ctx), Identify.from_params(ctx), \
        Performance.from_params(ctx)
    inputs = {"ROBOT": robot, "--params": model_options.params}
    inputs.update({f"LOG {k + 1}": log for k, log in enumerate(logs)})
    inputs.update({f"--validate {k + 1}": log for k, log in enumerate(settings.validate)})
    rerun = Rerun.from_params(ctx)
    refuse_overwriting(inputs, {"-o": output, "--report": settings.report_path, "--rerun": rerun.rerun_path})
    if output == "-" and settings.report_path == "-":
        raise click.BadParameter("-o and --report cannot both be standard output", param_hint="--report")
    model = load_robot(robot, model_options.params)
    warn_model(robot, model, quiet)
    options = dataclasses.replace(model_options.torque_options(model), threads=performance.threads)
    show = performance.show_progress(quiet)
    done = [0]

    def progress(samples):
        done[0] += samples
        click.echo(f"\rrnecli: identify: {done[0]} samples read", err=True, nl=False)

    reader_options = log_reader_options(McapInput.from_params(ctx), LogReading.from_params(ctx),
                                        [*logs, *settings.validate])
    chunk_size = performance.chunk_size or automatic_chunk_rows(model)
    result = identify_logs(model, logs, options, settings.settings(model_options.friction),
                           validate=settings.validate, chunk_size=chunk_size,
                           progress=progress if show else None, source=robot, reader_options=reader_options)
    if show:
        click.echo("", err=True)
    if rerun.rerun_path is not None:
        from ..identify import record_logs
        from ..recording.identification import IdentificationRecording

        with IdentificationRecording(model, rerun.rerun_path, decimate=rerun.rerun_decimate) as recording:
            record_logs(model, result, [*logs, *settings.validate], options, recording,
                        chunk_size=chunk_size, reader_options=reader_options)
            recording.finish(f"# rnecli identify\n\nRobot `{base_name(robot)}`: {int(result.free.sum())} parameters "
                             f"identified from {result.samples} samples; condition number "
                             f"{result.condition_number:.4g}.")
    write_text(output, params_toml(result, robot=base_name(robot)))
    if settings.report_path:
        write_text(settings.report_path, result.to_json() + "\n")
    if not quiet:
        print_identify_report(result, time.perf_counter() - started)
        if output != "-":
            click.echo(f"  wrote {output}", err=True)
        if rerun.rerun_path is not None:
            click.echo(f"  wrote {rerun.rerun_path} (rerun {rerun.rerun_path})", err=True)



def print_identify_report(result, elapsed: float) -> None:
    """The identification's figures on standard error."""
    import math

    echo = lambda line: click.echo(line, err=True)  # noqa: E731
    echo(f"rnecli: identified {int(result.free.sum())} parameters from {result.samples} samples in {elapsed:.3g} s: "
         f"{len(result.base)} base parameters (of {result.structural_rank} the model has), condition number of the "
         f"base regressor {result.condition_number:.4g}")
    for warning in result.warnings:
        echo(f"rnecli: warning: {warning}")
    width = max(len(j.name) for j in result.joints)

    def f(x):
        return f"{'-':>11}" if x is None or not math.isfinite(x) else f"{x:11.4g}"
    echo(f"  residual RMS per joint (N·m or N): {'fit logs':>23} {'validation logs':>23}")
    echo(f"  {'joint':<{width}} {'noise':>11} {'before':>11} {'after':>11} {'before':>11} {'after':>11}")
    for j in result.joints:
        echo(f"  {j.name:<{width}} {f(j.noise)} {f(j.rms_before)} {f(j.rms_after)} {f(j.validate_rms_before)} "
             f"{f(j.validate_rms_after)}")
    if result.poorly_excited:
        shown = result.poorly_excited[:10]
        echo(f"  poorly excited (relative std > 10 %): {len(result.poorly_excited)} base parameter(s): "
             + "; ".join(shown) + (" …" if len(result.poorly_excited) > 10 else ""))


def log_reader_options(mcap_in, log_reading, paths):
    """A log's path → its reader's options: the MCAP ones for message logs (MCAP, bags), --map for all,
    --time-unit for CSV; an MCAP option given where no log is a message log is a usage error."""
    from ..io import is_message_log

    if not any(is_message_log(p) for p in paths):
        for name in McapInput.READER_FIELDS:
            if name in mcap_in.changed:
                raise click.BadParameter("only applies to .mcap and bag logs", param_hint=flag(name))
    if log_reading.time_unit is not None and all(is_message_log(p) for p in paths):
        raise click.BadParameter("only applies to CSV logs (bag and MCAP stamps are nanoseconds)",
                                 param_hint="--time-unit")
    mcap = mcap_in.reader_options(changed_only=True)  # only those given: the reader's defaults stay

    def options(path: str) -> dict:
        if is_message_log(path):  # --time-unit is for CSV logs (stamps of message logs are nanoseconds)
            return {**mcap, **LogReading(joint_maps=log_reading.joint_maps).reader_options(path)}
        return log_reading.reader_options(path)
    return options
