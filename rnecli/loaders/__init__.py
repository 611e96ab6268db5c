"""Robot-description loaders. Each returns a :class:`~rnecli.model.RobotModel`."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..model import RobotDescription, RobotModel, build_model


def read_description(path) -> RobotDescription:
    """Read a robot file by its extension: ``.urdf`` (or ``.xml``) or a DH ``.toml``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(str(path), None, "no such file")
    suffix = path.suffix.lower()
    if suffix in (".urdf", ".xml"):
        from .urdf import read_urdf
        return read_urdf(path)
    if suffix == ".toml":
        from .dh import read_dh
        return read_dh(path)
    hint = ": expand it first, e.g. `xacro robot.urdf.xacro > robot.urdf`" if suffix == ".xacro" else ""
    raise InputError(str(path), None, f"unknown robot file type '{suffix}' (expected .urdf, .xml or a DH .toml){hint}")


def load_robot(path, params=None, *, payloads=()) -> RobotModel:
    """Load a robot file by its extension: ``.urdf`` (or ``.xml``) or a DH ``.toml``.

    ``params``: an optional parameter-override TOML file (see :mod:`rnecli.loaders.params`).
    ``payloads``: more payloads, added after the file's, each a ``[[payload]]`` table as a dict
    (``link``, ``mass`` kg, optional ``offset`` m and ``inertia``; see the params module), e.g. from
    ``--payload LINK MASS [CX CY CZ]``.
    """
    description = read_description(path)
    if params is not None:
        from .params import apply_params
        description = apply_params(description, params)
    if payloads:
        from .params import apply_params_data
        description = apply_params_data(description, {"payload": [dict(p) for p in payloads]}, "--payload",
                                        payload_prefix="cli-payload")
    return build_model(description)
