"""What every command does around the library call: refuse an output that would overwrite an input,
and print the robot model's warnings. Cheap to import (click only)."""

from __future__ import annotations

import os

import click


def warn_model(robot, model, quiet: bool) -> None:
    """The model's sanity warnings (``rnecli info`` lists them), one line each on stderr, before a run."""
    from .. import console

    if quiet:
        return
    for warning in model.warnings:
        console.warn(f"{robot}: {warning}")


def verdict_line(command: str, violations, fail_on_limit: bool) -> str:
    """The last line of a run, as ``batch`` ends with one: passed, or how many limits were exceeded
    and on which joints, and what that does to the exit status."""
    if not violations:
        return f"{command}: PASSED: no limit exceeded"
    where = sorted({f"{v.joint} {v.quantity}" for v in violations})
    status = "exit status 4" if fail_on_limit else "exit status 0 (no --fail-on-limit)"
    return f"{command}: FAILED: {len(violations)} limit(s) exceeded ({', '.join(where)}); {status}"


def refuse_overwriting(inputs: dict, outputs: dict) -> None:
    """A usage error when an output path is an input file or another output: a mistyped
    ``--report motion.csv`` would otherwise replace the trajectory it was run on.
    ``inputs``/``outputs``: {option name: path or None}; '-' (standard output) is no file."""

    def key(path):
        return os.path.normcase(os.path.realpath(str(path)))

    seen = {key(path): name for name, path in inputs.items() if path is not None and str(path) != "-"}
    is_input = set(seen)
    for name, path in outputs.items():
        if path is None or str(path) == "-":
            continue
        other = seen.get(key(path))
        if other is not None:
            what = "the input" if key(path) in is_input else "the output of"
            raise click.BadParameter(f"'{path}' is also {what} {other}: it would be overwritten", param_hint=name)
        seen[key(path)] = name


def sidecar(output):
    """The metadata file written beside ``output`` (a CSV file), or None."""
    from ..provenance import has_sidecar, metadata_sidecar_path

    return metadata_sidecar_path(output) if has_sidecar(output) else None


def table_width() -> int | None:
    """The columns the summary table may take: the terminal's when standard error is one (or
    COLUMNS is set), else None (the whole table, e.g. in a CI log)."""
    import os
    import shutil
    import sys

    if os.environ.get("COLUMNS") or sys.stderr.isatty():
        return shutil.get_terminal_size().columns
    return None
def handle_signals() -> None:
    """SIGTERM and SIGHUP (a CI job's timeout, a closed terminal) act as Ctrl-C: they raise
    :class:`~rnecli.errors.Terminated`, a ``KeyboardInterrupt``, so every cleanup that Ctrl-C runs
    (temporaries removed, workers stopped) runs; the CLI then exits with 128 + the signal.
    SIGXFSZ (a file-size limit, ``ulimit -f``) is ignored so that the write fails with EFBIG, which
    the CLI reports, instead of the process being killed with a core dump and a partial file."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return  # signal handlers can only be set in the main thread (e.g. CliRunner in a thread)

    def terminated(signum, frame):
        from ..errors import Terminated

        # Once: a second signal during the cleanup must not interrupt the cleanup itself.
        signal.signal(signum, signal.SIG_IGN)
        raise Terminated(signum)

    for name in ("SIGTERM", "SIGHUP"):
        number = getattr(signal, name, None)
        if number is not None and signal.getsignal(number) in (signal.SIG_DFL, None):
            signal.signal(number, terminated)
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def detach_stdout() -> None:
    """Point standard output at /dev/null, so that the interpreter's final flush of what could not
    be written (a closed pipe, a full device) raises nothing more at exit."""
    import sys

    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def os_error_line(error: BaseException) -> str:
    """The one line for an operating-system or resource error: the file and the OS's reason."""
    from ..errors import OutputError, os_reason

    if isinstance(error, OutputError):
        return str(error)
    if isinstance(error, MemoryError):
        return os_reason(error)
    name = getattr(error, "filename", None)
    where = f"'{name}': " if name else ""
    return f"{where}{os_reason(error)}"


def check_writable_outputs(outputs: dict) -> None:
    """Every output of the run can be written where it goes, checked before the run (a
    missing folder: bad input; a read-only or full-permission-denied one: the output status),
    and stale temporaries of earlier killed runs on them removed. ``outputs``: {option: path or None}."""
    from ..errors import InputError
    from ..io import result_format
    from ..io.atomic import check_writable

    output = outputs.get("-o")
    if output is not None:
        try:
            result_format(output)
        except InputError as error:  # a name the command line gives: a usage error (2), before any work
            raise click.BadParameter(error.message, param_hint="-o") from None
    for path in outputs.values():
        if path is not None:
            check_writable(path)


def exit_process(status) -> None:
    """End the process with ``status`` (an int, None = 0, or a message = 1) in order: every
    non-daemon thread joined (the CSV writer's formatting threads, executors), the exit handlers
    run (worker pools stopped and reaped, shared memory unlinked, multiprocessing's children
    joined), standard streams flushed — and then ``os._exit``, skipping only the interpreter's
    teardown of modules and the native libraries' static destructors, where a thread pool that a
    library keeps (pyarrow's) can still be running and abort the process."""
    import atexit
    import sys
    import threading

    from ..errors import EXIT_BROKEN_PIPE, EXIT_OUTPUT

    if status is None:
        code = 0
    elif isinstance(status, int):
        code = status
    else:  # sys.exit("message"): the message goes to stderr, status 1, as Python does it
        print(status, file=sys.stderr)
        code = 1
    try:
        threading._shutdown()  # type: ignore[attr-defined]  # what finalisation does first: join the threads
    except Exception:  # noqa: BLE001 - best effort: exiting regardless
        pass
    try:
        atexit._run_exitfuncs()
    except Exception:  # noqa: BLE001
        pass
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError) as error:
            if code == 0 and stream is sys.stdout:  # the output did not all arrive: not a success
                code = EXIT_BROKEN_PIPE if isinstance(error, BrokenPipeError) else EXIT_OUTPUT
    os._exit(code)
