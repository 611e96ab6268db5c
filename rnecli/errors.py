"""The one error type for bad input, and the exit statuses the CLI maps errors to."""

from __future__ import annotations

# Exit statuses (documented in `rnecli --help` and the README).
EXIT_OK = 0
EXIT_INTERNAL = 1  # a bug: an unexpected exception
EXIT_USAGE = 2  # bad command line (click's own status)
EXIT_BAD_INPUT = 3  # a robot, trajectory or parameter file that cannot be used
EXIT_LIMIT_EXCEEDED = 4  # --fail-on-limit and a limit was exceeded
EXIT_INFEASIBLE = 5  # time parameterisation found no feasible trajectory
EXIT_SOME_FAILED = 6  # batch: some inputs failed
EXIT_OUTPUT = 7  # an output cannot be written, or the run ran out of a resource (disk, memory, a ulimit)
EXIT_CLUSTER = 8  # batch --scheduler: the Dask cluster cannot be reached (in --scheduler-timeout)
EXIT_HANGUP = 129  # 128 + SIGHUP (the terminal went away); no partial output is kept
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: standard output was closed early (`-o - | head`)
EXIT_TERMINATED = 143  # 128 + SIGTERM (e.g. a CI job's timeout); no partial output is kept


class InputError(Exception):
    """Bad input: names the file, the place in it (row, field, joint) and what was expected.

    ``str(error)`` is the one line the CLI prints, e.g.
    ``traj.csv: row 12, column 'time': expected strictly increasing values``.
    """

    def __init__(self, source: str | None, location: str | None, message: str):
        self.source = None if source is None else str(source)
        self.location = location
        self.message = message
        super().__init__(str(self))

    def __str__(self) -> str:
        parts = [p for p in (self.source, self.location) if p]
        prefix = ": ".join(parts)
        return f"{prefix}: {self.message}" if prefix else self.message


class UnsupportedModelError(InputError):
    """A robot description that is valid but uses a feature rnecli does not support (floating joints...)."""


class InfeasibleError(Exception):
    """No time parameterisation satisfies the limits (exit status ``EXIT_INFEASIBLE``).

    ``return_code``: the time-parameteriser's code (e.g. toppra's ``FailUncontrollable``);
    ``constraint``: the constraint found to make it fail (``velocity``, ``acceleration``, ``torque``,
    ``combined``); ``str(error)`` is the one line the CLI prints.
    """

    def __init__(self, return_code: str, constraint: str, message: str):
        self.return_code = return_code
        self.constraint = constraint
        self.message = message
        super().__init__(message)

    def __str__(self) -> str:
        return self.message


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP received: handled exactly like Ctrl-C (every ``except KeyboardInterrupt``
    cleanup runs, nothing partial is kept), but the process exits with 128 + the signal's number."""

    def __init__(self, signum: int):
        import signal

        self.signum = signum
        self.signal_name = signal.Signals(signum).name
        super().__init__(self.signal_name)


class OutputError(Exception):
    """An output cannot be written, or the run ran out of a resource (exit status ``EXIT_OUTPUT``):
    ``str(error)`` is one line naming the file and the operating system's reason, e.g.
    ``cannot write 'out.csv': no space left on the device (ENOSPC)``. Distinct from :class:`InputError`:
    nothing is wrong with the inputs, and the same run succeeds where there is room."""

    def __init__(self, path, reason: str, *, verb: str = "cannot write"):
        self.path = None if path is None else str(path)
        self.reason = reason
        where = "standard output" if self.path == "-" else (f"'{self.path}'" if self.path else "")
        text = f"{verb} {where}: {reason}" if where else f"{verb}: {reason}"
        self.message = text
        super().__init__(text)

    def __str__(self) -> str:
        return self.message


class ClusterError(Exception):
    """The Dask scheduler cannot be reached or does not answer as one (exit status ``EXIT_CLUSTER``)."""


#: Why a write failed, in words a user acts on (the errno's name is added for searching).
_OS_REASONS = {
    "ENOSPC": "no space left on the device",
    "EDQUOT": "disk quota exceeded",
    "EROFS": "read-only file system",
    "EACCES": "permission denied",
    "EPERM": "operation not permitted",
    "EFBIG": "file too large (a file-size limit such as `ulimit -f`?)",
    "EISDIR": "is a folder",
    "ENOTDIR": "a part of the path is not a folder",
    "ENOENT": "no such file or folder",
    "EMFILE": "too many open files (`ulimit -n`)",
    "ENFILE": "too many open files in the system",
    "ENOMEM": "out of memory",
    "EIO": "input/output error (a failing device?)",
    "EBADF": "the file is closed",
}


def os_reason(error: BaseException) -> str:
    """``OSError``/``MemoryError`` as a short reason: ``no space left on the device (ENOSPC)``."""
    import errno as _errno

    if isinstance(error, MemoryError):
        return "out of memory (an address-space limit such as `ulimit -v`, or too little RAM)"
    code = getattr(error, "errno", None)
    name = _errno.errorcode.get(code, "") if code is not None else ""
    reason = _OS_REASONS.get(name) or getattr(error, "strerror", None) or str(error) or type(error).__name__
    return f"{reason} ({name})" if name else reason


def output_error(path, error: BaseException) -> OutputError:
    """The :class:`OutputError` for an ``OSError``/``MemoryError`` met while writing ``path``."""
    return OutputError(path, os_reason(error))


#: What libraries say when the process is out of memory or threads in ways that are no MemoryError:
#: an address-space limit (``ulimit -v``) makes thread stacks and shared libraries fail to map.
_RESOURCE_TEXTS = ("failed to map segment", "cannot allocate memory", "failed to launch worker thread",
                   "can't start new thread", "resource temporarily unavailable", "out of memory")


def resource_reason(error: BaseException) -> str | None:
    """The reason, when ``error`` (of any type: ``ImportError`` of a library that could not be mapped,
    pyarrow's ``ArrowException`` for a thread it could not start, ``RuntimeError: can't start new
    thread``) is the process running out of memory or threads; else None."""
    text = str(error).lower()
    if isinstance(error, MemoryError) or any(t in text for t in _RESOURCE_TEXTS):
        return ("out of memory or threads (an address-space limit such as `ulimit -v`, or too little RAM): "
                f"{str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__}")
    return None
