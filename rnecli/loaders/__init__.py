"""Robot-description loaders. Each returns a :class:`~rnecli.model.RobotModel`."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..model import RobotDescription, RobotModel, build_model


#: Robot file types by extension; a bag or MCAP log carrying /robot_description is one too.
ROBOT_FORMATS = (".urdf", ".xml", ".toml", ".xacro")


def read_description(path, *, xacro_args=None, package_paths=()) -> RobotDescription:
    """Read a robot file by its extension: ``.urdf`` (or ``.xml``), a DH ``.toml``, a ``.xacro``
    (expanded with ``xacro_args``, ``$(find pkg)`` through ``package_paths``), or a bag / MCAP log
    carrying ``/robot_description`` (:mod:`rnecli.loaders.xacro`)."""
    import dataclasses

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".xacro" or (suffix not in ROBOT_FORMATS and _is_log(path)):
        from .xacro import bag_robot, xacro_robot

        with (xacro_robot(path, xacro_args, package_paths) if suffix == ".xacro" else bag_robot(path)) as robot:
            try:
                description = read_description(robot.path)
            except InputError as error:  # name what the user gave, not the temporary file
                raise type(error)(robot.label, error.location, error.message) from None
        return dataclasses.replace(description, source=robot.label)
    if not path.is_file():
        raise InputError(str(path), None, "no such file")
    if suffix in (".urdf", ".xml"):
        from .urdf import read_urdf
        return read_urdf(path)
    if suffix == ".toml":
        from .dh import read_dh
        return read_dh(path)
    raise InputError(str(path), None, f"unknown robot file type '{suffix}' (expected .urdf, .xml, .xacro or a DH "
                     ".toml; or a bag carrying /robot_description)")


def _is_log(path: Path) -> bool:
    """A bag or MCAP log (which may carry /robot_description), by name only."""
    return path.is_dir() or path.name == "metadata.yaml" or path.suffix.lower() in (".mcap", ".db3", ".bag")


def load_robot(path, params=None, *, xacro_args=None, package_paths=(), payloads=(),
               cache: bool | None = None) -> RobotModel:
    """Load a robot file by its extension: ``.urdf`` (or ``.xml``), a DH ``.toml``, a ``.xacro``
    (with ``xacro_args``: NAME → VALUE), or a bag / MCAP log's ``/robot_description``.

    ``params``: an optional parameter-override TOML file (see :mod:`rnecli.loaders.params`).
    ``package_paths``: folders where ROS packages are looked for (:mod:`rnecli.loaders.packages`).
    ``payloads``: more payloads, added after the file's, each a ``[[payload]]`` table as a dict
    (``link``, ``mass`` kg, optional ``offset`` m and ``inertia``; see the params module), e.g. from
    ``--payload LINK MASS [CX CY CZ]``.
    ``cache``: reuse the model built by an earlier run on the same files (:mod:`rnecli.loaders.cache`);
    ``None`` = on unless ``RNECLI_NO_CACHE=1``. The model is the same bit for bit either way. Only a
    robot that is one file (URDF, DH TOML) is cached: a .xacro's includes and a bag's description are
    not keyed by their own bytes, so they are built each time.
    """
    def build():
        return build_robot(path, params, xacro_args=xacro_args, package_paths=package_paths, payloads=payloads)

    if xacro_args or Path(str(path)).suffix.lower() not in (".urdf", ".xml", ".toml"):
        return build()
    from .cache import cached_model

    return cached_model(build, (path, params), {"payloads": [dict(p) for p in payloads]} if payloads else None,
                        use_cache=cache)


def build_robot(path, params=None, *, xacro_args=None, package_paths=(), payloads=()) -> RobotModel:
    """:func:`load_robot` without the cache: read, check and build the model from the files."""
    description = read_description(path, xacro_args=xacro_args, package_paths=package_paths)
    if params is not None:
        from .params import apply_params
        description = apply_params(description, params)
    if payloads:
        from .params import apply_params_data
        description = apply_params_data(description, {"payload": [dict(p) for p in payloads]}, "--payload",
                                        payload_prefix="cli-payload")
    return build_model(description)
