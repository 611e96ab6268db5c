"""Other tools' CSV exports: their headers read as rnecli's own columns.

rnecli's CSV reader (:mod:`rnecli.io.csv`) knows ``time``, ``position/<joint>`` (or a bare
``<joint>``), ``velocity/…``, ``acceleration/…`` and ``effort/…``. Logs exported by other tools name
the same things differently; :func:`interpret_csv` maps a file's header onto those names once, before
any data is parsed, so the reader's engine is the same for every dialect:

* **PlotJuggler** (and other ROS topic flatteners): ``__time`` (epoch seconds) and
  ``/joint_states/<joint>/position|velocity|effort`` (any topic prefix). The message's other series
  (``/joint_states/header/stamp``…) are ignored.
* **A time column named otherwise**: ``Time``, ``TIME``, ``timestamp``, ``t``; with a unit in the
  name, ``time [ms]``, ``time (ns)``, ``time_us``, ``timestamp_ns``.
* **A units row** under the header (every cell text, none a number: ``s, rad, rad/s``…): skipped; its
  time cell (``s``, ``ms``, ``us``/``µs``, ``ns``) gives the time unit.
* **Time in ms, µs or ns**: ``time_unit`` (``--time-unit``) scales the column to seconds. Given
  nowhere, the unit is seconds; a median step that is implausible in seconds (≥ 1 s, or < 1 µs) is
  a warning naming the unit it more likely is (:func:`time_step_warning`).
* **Joint names that differ from the model's**: ``joint_map`` (``--map FILE_NAME=MODEL_NAME``, or a
  TOML file of ``FILE_NAME = "MODEL_NAME"`` lines) renames them; the renaming itself is done for
  every format at once by :func:`rnecli.io.read_trajectory_chunks`, so here it only resolves the
  option's values (:func:`parse_joint_map`).

Units: the result's time is in seconds, as everywhere in rnecli. Nothing here reads numbers.
"""

from __future__ import annotations

import csv as pycsv
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

from ..errors import InputError

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
_UNIT_ALIASES = {"s": "s", "sec": "s", "secs": "s", "second": "s", "seconds": "s", "ms": "ms", "msec": "ms",
                 "millisecond": "ms", "milliseconds": "ms", "us": "us", "µs": "us", "μs": "us", "usec": "us",
                 "microsecond": "us", "microseconds": "us", "ns": "ns", "nsec": "ns", "nanosecond": "ns",
                 "nanoseconds": "ns"}
_QUANTITIES = ("position", "velocity", "acceleration", "effort")
_TIME_NAMES = ("time", "__time", "timestamp", "t", "stamp")
# "time [ms]", "time (ns)", "time_us", "timestamp_ns", "Time[s]"
_TIME_WITH_UNIT = re.compile(
    r"^(?P<name>__time|time|timestamp|t|stamp)\s*(?:[\[(](?P<u1>[^\])]+)[\])]|_(?P<u2>[a-zµμ]+))$", re.IGNORECASE)


@dataclass(frozen=True)
class CsvDialect:
    """How one CSV file's header maps onto rnecli's columns.

    ``columns``: for each of the file's columns, in order, the name the reader sees (``time``,
    ``position/<joint>``…, or ``ignored/<k>`` for a column no rnecli quantity uses; names that need no
    interpretation are kept). ``skip_lines``: non-data lines after the header (a units row).
    ``time_scale``: seconds per unit of the time column; ``time_unit``: that unit and
    ``time_unit_from``: where it came from (``--time-unit``, the header, the units row) or None when
    seconds were assumed. ``notes``: what was interpreted, one line each."""

    columns: tuple[str, ...]
    original: tuple[str, ...]
    skip_lines: int = 0
    time_scale: float = 1.0
    time_unit: str = "s"
    time_unit_from: str | None = None
    notes: tuple[str, ...] = field(default=())
    integer_time: bool = False  # the first sample's time is an integer literal (nanosecond stamps are exact as int64)

    @property
    def renamed(self) -> dict[str, str]:
        """The file's column → the reader's name, for the columns whose name changed."""
        return {o: c for o, c in zip(self.original, self.columns) if o != c}


def normalise_unit(text: str) -> str | None:
    """``"ms"``, ``"[ms]"``, ``"milliseconds"`` → ``"ms"``; None for anything that is not a time unit."""
    return _UNIT_ALIASES.get(text.strip().strip("[]()").strip().lower())


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _lines_after_header(path) -> tuple[list[str] | None, list[str] | None]:
    """The second and third rows of the file (None where it has none)."""
    with open(path, newline="", encoding="utf-8-sig") as handle:
        reader = pycsv.reader(handle)
        next(reader, None)
        return next(reader, None), next(reader, None)


def _plotjuggler_column(name: str) -> str | None:
    """``/joint_states/<joint>/position`` → ``position/<joint>`` (any topic prefix); None otherwise."""
    if not name.startswith("/"):
        return None
    parts = name.split("/")
    if len(parts) < 4 or parts[-1] not in _QUANTITIES or not parts[-2]:
        return None
    return f"{parts[-1]}/{parts[-2]}"


def interpret_csv(path, header: Sequence[str], *, time_unit: str | None = None, require_time: bool = True
                  ) -> CsvDialect:
    """The :class:`CsvDialect` of the CSV file ``path`` whose header row is ``header`` (module doc).
    ``time_unit``: ``--time-unit`` (one of :data:`TIME_UNITS`), which wins over a unit the file
    names, with a note when they differ. Raises :class:`InputError` for a unit it cannot read."""
    source = str(path)
    header = tuple(header)
    if time_unit is not None and time_unit not in TIME_UNITS:
        raise InputError(source, "--time-unit", f"expected one of {', '.join(TIME_UNITS)}, got {time_unit!r}")
    notes: list[str] = []
    columns = list(header)
    found_columns = {k: _plotjuggler_column(name) for k, name in enumerate(header)}
    plotjuggler = {k: v for k, v in found_columns.items() if v is not None}
    if plotjuggler:
        # A ROS-flattened export: its other series (header stamps, names, covariance...) are not joints,
        # and a bare name there must not be taken for a joint's position.
        for k, name in enumerate(header):
            if k in plotjuggler:
                columns[k] = plotjuggler[k]
            elif name.startswith("/"):
                columns[k] = f"ignored/{k}"
        notes.append(f"ROS topic columns (PlotJuggler style): {len(plotjuggler)} joint series, e.g. "
                     f"'{header[min(plotjuggler)]}' read as '{plotjuggler[min(plotjuggler)]}'")
    header_unit = None
    if "time" not in header:
        time_at = None
        for k, name in enumerate(header):
            match = _TIME_WITH_UNIT.match(name.strip())
            if name.strip().lower() in _TIME_NAMES or match:
                time_at = k
                if match:
                    unit_text = match.group("u1") or match.group("u2")
                    header_unit = normalise_unit(unit_text)
                    if header_unit is None:
                        raise InputError(source, f"header, column '{name}'", f"unknown time unit '{unit_text}' "
                                         f"(expected {', '.join(TIME_UNITS)}; or give --time-unit)")
                break
        if time_at is not None and require_time:
            columns[time_at] = "time"
            notes.append(f"column '{header[time_at]}' read as the time")
    skip_lines = 0
    units_unit = None
    second, third = _lines_after_header(path)
    if second is not None and len(second) == len(header):
        cells = [c.strip() for c in second]
        if any(cells) and not any(_is_number(c) for c in cells if c):
            skip_lines = 1
            if "time" in columns:
                units_unit = normalise_unit(cells[columns.index("time")]) if cells[columns.index("time")] else None
            notes.append(f"line 2 read as a units row ({', '.join(c or '-' for c in cells[:4])}"
                         f"{', …' if len(cells) > 4 else ''})")
    found = header_unit or units_unit
    found_from = "the header" if header_unit else "the units row" if units_unit else None
    unit: str = "s"
    unit_from: str | None = None
    if time_unit is not None:
        unit, unit_from = time_unit, "--time-unit"
        if found is not None and found != time_unit:
            notes.append(f"--time-unit {time_unit} used, although {found_from} says {found}")
    elif found is not None:
        unit, unit_from = found, found_from
    if unit != "s":
        notes.append(f"time in {unit} (from {unit_from}), converted to seconds")
    first_data = third if skip_lines else second
    integer_time = False
    if "time" in columns and first_data is not None and len(first_data) == len(header):
        integer_time = re.fullmatch(r"[+-]?\d+", first_data[columns.index("time")].strip()) is not None
    if len(set(columns)) != len(columns):
        seen: dict[str, int] = {}
        for k, name in enumerate(columns):
            if name in seen and header[k] != header[seen[name]]:  # (the same name twice: parse_header says so)
                raise InputError(source, f"header, column '{header[k]}'", f"means '{name}' as column "
                                 f"'{header[seen[name]]}' does (expected each quantity of each joint once)")
            seen[name] = k
    return CsvDialect(columns=tuple(columns), original=header, skip_lines=skip_lines, time_scale=TIME_UNITS[unit],
                      time_unit=unit, time_unit_from=unit_from, notes=tuple(notes), integer_time=integer_time)


def time_step_warning(median_dt_s: float, dialect: CsvDialect | None) -> str | None:
    """A warning when the median time step (s) is implausible for a robot log and the unit was
    not given anywhere (--time-unit, the header, a units row): the unit it most likely is."""
    if dialect is not None and dialect.time_unit_from is not None:
        return None
    if not median_dt_s > 0:
        return None
    if median_dt_s >= 1.0:
        guess = "ns" if median_dt_s >= 1e4 else "us" if median_dt_s >= 1e2 else "ms"
        return (f"the median time step is {median_dt_s:g} s, implausibly long for a robot log: if the time "
                f"column is in {guess}, give --time-unit {guess}")
    if median_dt_s < 1e-6:
        return (f"the median time step is {median_dt_s:g} s, implausibly short: if the time column is not in "
                "seconds, give --time-unit")
    return None


def parse_joint_map(values: Sequence[str], *, source: str = "--map") -> dict[str, str]:
    """``("j_a=joint1", "names.toml")`` → ``{"j_a": "joint1", ...}``: FILE_NAME=MODEL_NAME pairs, or
    TOML files of ``FILE_NAME = "MODEL_NAME"`` (top level, or under ``[map]``). Raises
    :class:`InputError` for anything else, and for two names mapped onto one model joint."""
    out: dict[str, str] = {}
    for item in values:
        pairs: Mapping
        where = source
        if "=" not in item and item.lower().endswith(".toml"):
            from ..loaders.toml_values import read_toml

            table = read_toml(Path(item))
            pairs = table.get("map", table) if isinstance(table.get("map"), dict) else table
            where = item
            for key, value in pairs.items():
                if not isinstance(value, str) or not value:
                    raise InputError(item, f"key '{key}'", f"expected a model joint name (a string), got {value!r}")
        else:
            name, sep, target = item.partition("=")
            if not sep or not name.strip() or not target.strip():
                raise InputError(source, None, f"expected FILE_NAME=MODEL_NAME or a .toml file, got {item!r}")
            pairs = {name.strip(): target.strip()}
        for key, value in pairs.items():
            if key in out and out[key] != value:
                raise InputError(where, f"'{key}'", f"mapped twice ('{out[key]}' and '{value}')")
            out[str(key)] = str(value)
    targets: dict[str, str] = {}
    for key, value in out.items():
        if value in targets:
            raise InputError(source, f"'{key}'", f"maps onto '{value}' as '{targets[value]}' does (expected one file "
                             "name per model joint)")
        targets[value] = key
    return out
