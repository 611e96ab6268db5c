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
