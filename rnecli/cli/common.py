"""What every command does around the library call: refuse an output that would overwrite an input,
and print the robot model's warnings. Cheap to import (click only)."""

from __future__ import annotations

import os

import click


def warn_model(robot, model, quiet: bool) -> None:
    """The model's sanity warnings (``rnecli info`` lists them), one line each on stderr, before a run."""
    if quiet:
        return
    for warning in model.warnings:
        click.echo(f"rnecli: warning: {robot}: {warning}", err=True)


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
