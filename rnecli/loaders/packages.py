"""ROS package names → folders, without ROS: for ``package://<pkg>/…`` mesh names and xacro's
``$(find pkg)``.

A package ``pkg`` is looked for, in this order, in:

1. each ``--package-path DIR`` (repeatable): ``DIR/pkg``, or ``DIR`` itself when its name is ``pkg``
   (a package's own folder), or ``DIR/share/pkg`` (an install prefix);
2. each entry of ``ROS_PACKAGE_PATH`` (ROS 1; colcon source workspaces): the same three forms;
3. each prefix of ``AMENT_PREFIX_PATH`` (ROS 2 installs): ``PREFIX/share/pkg``.

The first existing folder wins. :func:`search_places` says where it looked, for messages.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence


def search_roots(package_paths: Sequence[str] = ()) -> list[tuple[str, Path]]:
    """(origin, folder) pairs to look in, in order: --package-path, ROS_PACKAGE_PATH, AMENT_PREFIX_PATH."""
    roots = [("--package-path", Path(p)) for p in package_paths]
    roots += [("ROS_PACKAGE_PATH", Path(p)) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    roots += [("AMENT_PREFIX_PATH", Path(p)) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return roots


def find_package(name: str, package_paths: Sequence[str] = ()) -> Path | None:
    """The folder of ROS package ``name`` (module docstring), or None."""
    for origin, root in search_roots(package_paths):
        candidates = [root / "share" / name] if origin == "AMENT_PREFIX_PATH" else [root / name, root,
                                                                                  root / "share" / name]
        for candidate in candidates:
            if candidate is root and root.name != name:
                continue
            if candidate.is_dir():
                return candidate
    return None


def resolve_uri(uri: str, base: Path | None, package_paths: Sequence[str] = ()) -> Path | None:
    """The file a URDF resource name means: ``package://pkg/rest`` through :func:`find_package`,
    ``file:///abs`` as it is, a relative name against ``base`` (the robot file's folder). None when
    the package is not found (the file itself may still not exist: check it)."""
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://"):].partition("/")
        folder = find_package(package, package_paths)
        return None if folder is None else folder / rest
    if uri.startswith("file://"):
        return Path(uri[len("file://"):])
    return Path(uri) if base is None or Path(uri).is_absolute() else base / uri


def search_places(package_paths: Sequence[str] = ()) -> str:
    """Where packages are looked for, for a message: e.g. ``--package-path /ws/src; ROS_PACKAGE_PATH
    (unset); AMENT_PREFIX_PATH (unset)``."""
    parts = [f"--package-path {p}" for p in package_paths] or ["no --package-path"]
    for variable in ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH"):
        value = os.environ.get(variable, "")
        parts.append(f"{variable}={value}" if value else f"{variable} (unset)")
    return "; ".join(parts)
