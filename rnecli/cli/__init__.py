"""The ``rnecli`` command line: the group, its error handling, and one module per command
(:mod:`.info`, :mod:`.torques`, :mod:`.batch`, :mod:`.retime`, :mod:`.identify`, :mod:`.excite`);
every option is declared once, in :mod:`.options`. Each command parses its options into typed
objects, calls the library and prints; heavy libraries are imported inside the command that needs
them, so ``rnecli --help`` stays fast."""

from __future__ import annotations

import sys

import click

from .. import __version__
from ..errors import (EXIT_BAD_INPUT, EXIT_BROKEN_PIPE, EXIT_INFEASIBLE, EXIT_INTERNAL, EXIT_INTERRUPTED,
                      EXIT_LIMIT_EXCEEDED, EXIT_SOME_FAILED, EXIT_USAGE, InfeasibleError, InputError)
from .batch import batch as batch_command
from .excite import excite_command
from .identify import identify_command
from .info import info as info_command
from .retime import retime_command
from .torques import torques as torques_command

__all__ = ["main", "RnecliGroup", "EXIT_STATUSES"]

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


for command in (info_command, torques_command, batch_command, retime_command, identify_command,
                excite_command):
    main.add_command(command)
