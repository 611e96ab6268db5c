"""Reading TOML with the standard library (tomli on Python 3.10), errors as :class:`InputError`."""

from __future__ import annotations

import sys

from ..errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib


def read_toml(path) -> dict:
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except OSError as error:
        raise InputError(str(path), None, f"cannot read: {error.strerror}") from None
    # tomllib decodes the whole file as UTF-8 and raises UnicodeDecodeError (a traceback) on a binary
    # or Latin-1 file: decode here, so the line can say where the first bad byte is.
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise InputError(str(path), None, f"not UTF-8 text at byte {error.start} (0x{data[error.start]:02x}); "
                         "expected a TOML file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(str(path), None, f"malformed TOML: {error}") from None


def number(source, where, table, key, default=None, *, required=False, finite=True) -> float:
    """A float from a TOML table, with a clear error naming the field. TOML can spell ``inf`` and
    ``nan``: NaN is always refused, infinity unless ``finite=False`` (limits, where it means none)."""
    if key not in table:
        if required:
            raise InputError(source, where, f"missing field '{key}' (expected a number)")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(source, f"{where}, field '{key}'", f"expected a number, got {value!r}")
    value = float(value)
    if value != value:
        raise InputError(source, f"{where}, field '{key}'", "expected a number, got NaN")
    if finite and value in (float("inf"), float("-inf")):
        raise InputError(source, f"{where}, field '{key}'", f"expected a finite number, got {value}")
    return value


def vector(source, where, table, key, length, default=None) -> list[float]:
    """A list of ``length`` finite floats from a TOML table."""
    if key not in table:
        return default
    value = table[key]
    if (not isinstance(value, list) or len(value) != length
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)
            or any(v != v or v in (float("inf"), float("-inf")) for v in value)):
        raise InputError(source, f"{where}, field '{key}'",
                         f"expected a list of {length} finite numbers, got {value!r}")
    return [float(v) for v in value]


def inertia_matrix(values) -> "list[list[float]]":
    """ixx ixy ixz iyy iyz izz (URDF order) to a symmetric 3×3 matrix."""
    ixx, ixy, ixz, iyy, iyz, izz = values
    return [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
