"""``rnecli excite``: an excitation trajectory for identification (:func:`rnecli.excite.excite`),
written as a CSV trajectory that ``rnecli torques`` and a controller can run."""

from __future__ import annotations

import click

from .common import refuse_overwriting, warn_model
from .options import Excite, excite_options, output_option, params_option, quiet_option


@click.command("excite")
@click.argument("robot", type=click.Path(dir_okay=False))
@output_option("The trajectory as CSV: time, position/…, velocity/…, acceleration/… per joint ('-' = standard "
               "output).")
@excite_options()
@params_option("Parameter overrides (TOML): 'acceleration' per joint sets acceleration limits.")
@quiet_option("Print nothing on success.")
@click.pass_context
def excite_command(ctx, robot, output, quiet, params, **_):
    """An excitation trajectory of ROBOT for `rnecli identify`.

    Each joint follows a periodic finite Fourier series (--harmonics, --period), starting and ending
    at rest at --pose, within the position limits, the velocity limits (× --velocity-scale) and the
    acceleration limits (--params 'acceleration', else --acceleration-limit) at every sample; if
    asked, within --torque-scale × the effort limits (torques by rnecli's own dynamics, a payload
    from --params included) and with every link origin above --floor-height (+ --clearance). The
    series' coefficients minimise the condition number of the base-parameter regressor (columns
    scaled to unit norm) within --budget seconds; the condition number achieved is printed, with the
    median of random Fourier series scaled to the same limits for comparison.

    A start pose that already violates a constraint is an error (nothing is written).

    \b
    Examples:
      rnecli excite arm.urdf -o excitation.csv --acceleration-limit 5 --duration 60
      rnecli excite arm.urdf -o excitation.csv --acceleration-limit 5 --torque-scale 0.8 \\
          --floor-height 0 --clearance 0.05 --params payload.toml
      rnecli torques arm.urdf excitation.csv -o torques.csv        # the torques it needs
      rnecli identify arm.urdf logged_run.csv -o identified.toml   # after running it on the robot
    """
    import time

    import numpy as np

    from ..excite import check_limits, excite
    from ..io.atomic import AtomicOutput
    from ..loaders import load_robot

    started = time.perf_counter()
    settings = Excite.from_params(ctx)
    refuse_overwriting({"ROBOT": robot, "--params": params}, {"-o": output})
    model = load_robot(robot, params)
    warn_model(robot, model, quiet)
    options = settings.settings()
    result = excite(model, options)
    bad = check_limits(model, result, options)
    if bad:  # the amplitude is chosen so that none can happen; say so rather than write it
        raise RuntimeError(f"excitation exceeds limits: {', '.join(bad)}")
    names = model.independent_names
    header = ",".join(["time", *[f"{q}/{n}" for q in ("position", "velocity", "acceleration") for n in names]])
    table = np.column_stack([result.time, result.position, result.velocity, result.acceleration])
    lines = [header] + [",".join(repr(float(v)) for v in row) for row in table]
    text = "\n".join(lines) + "\n"
    if output == "-":
        click.echo(text, nl=False)
    else:
        with AtomicOutput(output) as handle:
            handle.write(text.encode())
    if not quiet:
        click.echo(f"rnecli: excitation of {len(names)} joints, {result.time[-1]:.6g} s at {options.rate:g} Hz, "
                   f"{options.harmonics} harmonics: condition number {result.condition_number:.4g}; random Fourier "
                   f"series under the same limits: {result.random_condition_number:.4g} (median of "
                   f"{len(result.random_condition_numbers)}), "
                   f"{result.random_condition_number / result.condition_number:.3g}× higher; amplitude set by the "
                   f"{result.limited_by}; in {time.perf_counter() - started:.3g} s",
                   err=True)
        if output != "-":
            click.echo(f"  wrote {output}", err=True)
