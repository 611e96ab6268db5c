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


def load_robot(path, params=None, *, cache: bool | None = None) -> RobotModel:
    """Load a robot file by its extension: ``.urdf`` (or ``.xml``) or a DH ``.toml``.

    ``params``: an optional parameter-override TOML file (see :mod:`rnecli.loaders.params`).
    ``cache``: reuse the model built by an earlier run on the same files (:mod:`rnecli.loaders.cache`);
    ``None`` = on unless ``RNECLI_NO_CACHE=1``. The model is the same bit for bit either way.
    """
    from .cache import cached_model

    return cached_model(lambda: build_robot(path, params), (path, params), use_cache=cache)


def build_robot(path, params=None) -> RobotModel:
    """:func:`load_robot` without the cache: read, check and build the model from the files."""
    description = read_description(path)
    if params is not None:
        from .params import apply_params
        description = apply_params(description, params)
    return build_model(description)
