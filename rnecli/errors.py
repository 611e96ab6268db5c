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
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: standard output was closed early (`-o - | head`)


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
