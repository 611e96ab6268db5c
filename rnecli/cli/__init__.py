"""The ``rnecli`` command line: the group, its error handling, and one module per command
(:mod:`.info`, :mod:`.torques`, :mod:`.batch`, :mod:`.retime`, :mod:`.identify`, :mod:`.excite`);
every option is declared once, in :mod:`.options`. Each command parses its options into typed
objects, calls the library and prints; heavy libraries are imported inside the command that needs
them, so ``rnecli --help`` stays fast."""

from __future__ import annotations

import sys
from collections.abc import MutableMapping

import click

from .. import __version__
from ..errors import (EXIT_BAD_INPUT, EXIT_BROKEN_PIPE, EXIT_CLUSTER, EXIT_HANGUP, EXIT_INFEASIBLE, EXIT_INTERNAL,
                      EXIT_INTERRUPTED, EXIT_LIMIT_EXCEEDED, EXIT_OUTPUT, EXIT_SOME_FAILED, EXIT_TERMINATED,
                      EXIT_USAGE, ClusterError, InfeasibleError, InputError, OutputError, Terminated,
                      resource_reason)
from .common import detach_stdout, exit_process, handle_signals, os_error_line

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
  {EXIT_OUTPUT}  cannot write an output (missing or read-only folder, disk full, permission, file-size
     limit, closed standard output) or out of memory; nothing is left half-written
  {EXIT_CLUSTER}  batch --scheduler: the Dask cluster cannot be reached
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C); no partial output is kept
  {EXIT_HANGUP}/{EXIT_TERMINATED}  hung up (SIGHUP) / terminated (SIGTERM): as Ctrl-C
  {EXIT_BROKEN_PIPE}  standard output closed early (e.g. '-o - | head')"""


class RnecliGroup(click.Group):
    """Maps library errors to one line on standard error and a distinct exit status."""

    def parse_args(self, ctx, args):
        # The command line as given (after the program name), for the results' provenance: sys.argv
        # is not it when rnecli is called in process (click's main(args=...), a test runner).
        ctx.meta["rnecli.argv"] = list(args)
        return super().parse_args(ctx, args)

    def __call__(self, *args, **kwargs):
        """The console script (and ``python -m rnecli.cli``): run the command, then leave in order
        (:func:`.common.exit_process`) instead of through the interpreter's finalisation, during
        which native thread pools (pyarrow's) that are still alive could abort the process
        ("terminate called without an active exception", status 134) after the right error line."""
        handle_signals()  # the process's own: not in a test runner's process (CliRunner calls main())
        import os

        from ..resources import pause_garbage_collection

        pause_garbage_collection()  # until the start-up's imports are done (see rnecli.resources)

        # Before numpy is imported: one OpenBLAS thread. rnecli's hot paths are element-wise numpy (no
        # BLAS) or its own worker processes (-j), and each OpenBLAS thread reserves its buffers at
        # import, which under an address-space limit (`ulimit -v`) made OpenBLAS itself print and exit 1
        # instead of rnecli reporting status 7. A value the user set is kept.
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        # Also before numpy: no transparent-huge-page advice on its large arrays. With the kernel's
        # THP defrag set to "madvise" (the common default), a fault on an advised region compacts
        # memory synchronously, and a run's first touch of its fresh chunk arrays then cost
        # 0.2-0.7 s of system time here (MCAP → MCAP at 200 000 messages: 0.55 s of system time
        # against 0.33 s without; a 300 000-sample CSV → CSV likewise, 3.1 s against 2.1 s, medians
        # of interleaved runs); rnecli's arrays are streamed in cache-sized blocks, where huge pages
        # save little. A value the user set is kept.
        os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
        # Before pyarrow: its buffers from the C library's allocator, not its bundled mimalloc, which
        # gives freed memory back to the system within milliseconds and then faults in fresh (here
        # transparent huge) pages for the next chunk: 12 % of all CPU samples of a 1e6-sample Parquet
        # run were mimalloc's page faults zeroing huge pages (perf). A value the user set is kept.
        os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")
        from ..resources import fit_to_address_space_limit

        fit_to_address_space_limit()  # under `ulimit -v`: reserve less of it, before the libraries load
        try:
            status = self.main(*args, **kwargs)
        except SystemExit as exit:
            status = exit.code
        exit_process(status)

    def resolve_command(self, ctx, args):
        name, command, rest = super().resolve_command(ctx, args)
        if name != "torques":  # (torques resumes after its first chunk, when its imports are done)
            from ..resources import resume_garbage_collection

            resume_garbage_collection()
        return name, command, rest

    def invoke(self, ctx):
        from ..resources import START_NEED, address_space_headroom

        headroom = address_space_headroom()
        if headroom is not None and headroom < START_NEED:
            # Before numpy and pyarrow load (see rnecli.resources): too little to load them is a
            # resource error like any other, not OpenBLAS's own message and status 1.
            click.echo(f"rnecli: error: out of memory (an address-space limit such as `ulimit -v`): "
                       f"{max(headroom, 0) >> 20} MiB left under it, rnecli needs about {START_NEED >> 20} MiB",
                       err=True)
            ctx.exit(EXIT_OUTPUT)
        if headroom is not None:
            # OpenBLAS maps its 32 MiB work buffer at its first real matrix product and exits the
            # process if it cannot: have it mapped now, while the room checked above is there.
            import numpy as np

            work = np.ones((256, 256))
            work @ work
        from ..io.atomic import OutputTransaction

        try:
            # Every output of the command (result, sidecar, report, fit, recording) is committed
            # together when it ends, or none: also when it ends with a status it chose (ctx.exit(4)).
            with OutputTransaction(commit_on=(click.exceptions.Exit,)):
                return super().invoke(ctx)
        except InputError as error:
            click.echo(f"rnecli: error: {error}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except InfeasibleError as error:
            click.echo(f"rnecli: infeasible: {error}", err=True)
            ctx.exit(EXIT_INFEASIBLE)
        except ClusterError as error:
            click.echo(f"rnecli: error: {error}", err=True)
            ctx.exit(EXIT_CLUSTER)
        except KeyboardInterrupt as error:
            compiled = sys.modules.get("rnecli.dynamics.compiled")  # only if a kernel was compiled or loaded
            if compiled is not None:
                compiled.cancel_builds()
            what = f"interrupted ({error.signal_name})" if isinstance(error, Terminated) else "interrupted"
            if ctx.meta.get("rnecli.stdout_output"):  # what went to a pipe cannot be taken back
                click.echo(f"rnecli: {what}; the CSV on standard output is incomplete (no partial "
                           "output file was kept)", err=True)
            else:
                click.echo(f"rnecli: {what}; no partial output was kept", err=True)
            if isinstance(error, Terminated):
                import signal

                ctx.exit(EXIT_HANGUP if error.signum == signal.SIGHUP else EXIT_TERMINATED)
            ctx.exit(EXIT_INTERRUPTED)
        except BrokenPipeError:
            # `-o - | head`: the reader stopped early, nothing is wrong with the input. Exit as a
            # process killed by SIGPIPE would (128 + 13), not with 1 (which means a bug here).
            detach_stdout()
            ctx.exit(EXIT_BROKEN_PIPE)
        except (OutputError, OSError, MemoryError) as error:
            # One mapping of operating-system and resource errors: a full disk, a read-only folder,
            # a file-size or memory limit is no bug (status 1) and no bad input (3).
            if isinstance(error, OutputError) and error.path == "-" or isinstance(error, OSError):
                detach_stdout()  # no second flush error when the interpreter exits
            click.echo(f"rnecli: error: {os_error_line(error)}", err=True)
            ctx.exit(EXIT_OUTPUT)
        except Exception as error:  # noqa: BLE001 - only resource exhaustion is handled here
            reason = resource_reason(error)
            if reason is None or isinstance(error, click.exceptions.ClickException):
                raise  # a bug: the traceback, status 1
            click.echo(f"rnecli: error: {reason}", err=True)
            ctx.exit(EXIT_OUTPUT)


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


class LazyCommands(MutableMapping):
    """The group's commands by name, each one's module imported the first time it is asked for.

    Why: a run of one command then imports that command's module and what it needs, not every
    other command's too (~15 ms of a small run, issue 17's start-up budget); ``--help`` asks for
    every command's short help and so imports them all, as before. Entries: name → (module in
    this package, attribute)."""

    def __init__(self, specs: dict[str, tuple[str, str]]):
        self._specs: dict[str, tuple[str, str] | None] = dict(specs)
        self._loaded: dict[str, click.Command] = {}

    def __getitem__(self, name: str) -> click.Command:
        if name not in self._loaded:
            spec = self._specs[name]  # KeyError for a name that is no command (click: "No such command")
            assert spec is not None
            import importlib

            self._loaded[name] = getattr(importlib.import_module(spec[0], __name__), spec[1])
        return self._loaded[name]

    def __setitem__(self, name: str, command: click.Command) -> None:
        self._specs[name] = None
        self._loaded[name] = command

    def __delitem__(self, name: str) -> None:
        del self._specs[name]
        self._loaded.pop(name, None)

    def __iter__(self):
        return iter(self._specs)

    def __len__(self) -> int:
        return len(self._specs)


main.commands = LazyCommands({"info": (".info", "info"), "torques": (".torques", "torques"),
                              "batch": (".batch", "batch"), "retime": (".retime", "retime_command"),
                              "identify": (".identify", "identify_command"),
                              "excite": (".excite", "excite_command")})
