"""Robot descriptions as ROS ships them: ``.xacro`` files, and a bag's ``/robot_description``.

* ``.xacro`` (``robot.urdf.xacro``): expanded by the ``xacro`` package (PyPI; no ROS needed) with
  the arguments ``--xacro-arg NAME:=VALUE`` gives (``<xacro:arg>`` defaults otherwise). ``$(find
  pkg)`` resolves through :mod:`rnecli.loaders.packages` (``--package-path``, ``ROS_PACKAGE_PATH``,
  ``AMENT_PREFIX_PATH``), not through ament. The expansion is then read as any URDF.
* A bag or MCAP log carrying ``/robot_description`` (``std_msgs/msg/String``, as
  ``robot_state_publisher`` publishes it, transient local): its first message's URDF text.

:func:`materialise` writes a description held as text to a ``.urdf`` file in a private temporary
folder, so that everything downstream that wants a robot *file* (the Rerun recording's URDF
loader, the run's provenance and its SHA-256) works unchanged. Units and frames are the URDF's.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

from ..errors import InputError

if TYPE_CHECKING:
    import tempfile

XACRO_SUFFIX = ".xacro"
_XACRO_LOCK = threading.Lock()  # xacro keeps its state in module globals: one expansion at a time


def parse_xacro_args(values: Sequence[str]) -> dict[str, str]:
    """``("prefix:=left_", "arm:=7")`` → ``{"prefix": "left_", "arm": "7"}`` (xacro's NAME:=VALUE).
    Raises :class:`InputError` for anything else."""
    out = {}
    for item in values:
        name, sep, value = item.partition(":=")
        if not sep or not name.strip():
            raise InputError("--xacro-arg", None, f"expected NAME:=VALUE, got {item!r}")
        out[name.strip()] = value
    return out


def expand_xacro(path, args: Mapping[str, str] | None = None, package_paths: Sequence[str] = ()) -> str:
    """The URDF text a ``.xacro`` file expands to with ``args`` (module docstring)."""
    source = str(path)
    if not Path(source).is_file():
        raise InputError(source, None, "no such file")
    try:
        import xacro
        from xacro import substitution_args
    except ImportError:  # pragma: no cover - a dependency of rnecli
        raise InputError(source, None, "expanding .xacro needs the 'xacro' package (pip install xacro)") from None
    from .packages import find_package, search_places

    def find(package):
        folder = find_package(package, package_paths)
        if folder is None:
            raise InputError(source, f"$(find {package})", f"package '{package}' not found (looked in: "
                             f"{search_places(package_paths)}); give its folder with --package-path DIR")
        return str(folder)

    with _XACRO_LOCK:
        original = substitution_args._eval_find
        substitution_args._eval_find = find  # ament's lookup needs ROS installed; rnecli's does not
        try:
            document = xacro.process_file(source, mappings=dict(args or {}))
            return document.toprettyxml(indent="  ")
        except InputError:
            raise
        except Exception as error:  # xacro's XacroException, ArgException, XML errors, a failed ${...}
            import re

            name = type(error).__name__
            message = str(error) or name
            undefined = re.search(r"Undefined substitution argument (\S+)", message)
            if name == "ArgException" or undefined:
                arg = undefined.group(1) if undefined else message
                message = f"undefined argument '{arg}': give it with --xacro-arg {arg}:=VALUE"
            raise InputError(source, None, f"cannot expand xacro: {message}") from None
        finally:
            substitution_args._eval_find = original


@dataclass
class RobotFile:
    """A robot description as a file the rest of rnecli can read: ``path`` (the file itself, or a
    temporary ``.urdf`` holding an expansion or a bag's description) and ``label``: what it is, for
    messages (``robot.urdf.xacro (expanded with prefix:=left_)``, ``/robot_description of bag/``)."""

    path: Path
    label: str
    text: str | None = None
    _folder: tempfile.TemporaryDirectory | None = None

    def close(self) -> None:
        if self._folder is not None:
            self._folder.cleanup()
            self._folder = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def materialise(text: str, name: str, label: str) -> RobotFile:
    """``text`` (URDF) written to ``<temporary folder>/<name>``; removed by :meth:`RobotFile.close`."""
    import tempfile  # (here: a run on a robot file needs none, and tempfile imports shutil, random …)

    folder = tempfile.TemporaryDirectory(prefix="rnecli-robot-")
    path = Path(folder.name) / name
    path.write_text(text, encoding="utf-8")
    return RobotFile(path=path, label=label, text=text, _folder=folder)


def xacro_robot(path, args: Mapping[str, str] | None = None, package_paths: Sequence[str] = ()) -> RobotFile:
    """A ``.xacro`` file expanded into a temporary ``.urdf`` (named after it: ``arm.urdf.xacro`` → ``arm.urdf``)."""
    text = expand_xacro(path, args, package_paths)
    stem = Path(str(path)).name[: -len(XACRO_SUFFIX)]
    name = stem if stem.lower().endswith(".urdf") else f"{stem}.urdf"
    shown = ", ".join(f"{k}:={v}" for k, v in (args or {}).items())
    return materialise(text, name, f"{path} (expanded by xacro{' with ' + shown if shown else ''})")


def bag_robot(trajectory, *, topic: str = "/robot_description") -> RobotFile:
    """The robot description a bag or MCAP log carries on ``topic``, as a temporary ``.urdf``.
    Raises :class:`InputError` saying what to do when the log has none."""
    from ..io.rosbag import open_log_for_description, robot_description

    log = open_log_for_description(trajectory)
    try:
        text = robot_description(log, topic=topic)
    finally:
        close = getattr(log, "close", None)
        if close is not None:
            close()
    if text is None:
        raise InputError(str(trajectory), None, f"no {topic} topic, so no robot to use: give the robot file "
                         "(ROBOT TRAJECTORY)")
    if not text.strip():
        raise InputError(str(trajectory), f"topic {topic}", "the robot description is empty")
    stem = Path(str(trajectory).rstrip("/")).name.split(".")[0] or "bag"
    return materialise(text, f"{stem}.robot_description.urdf", f"{topic} of {trajectory}")
