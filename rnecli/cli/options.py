"""Every command-line option of rnecli, declared once, in groups.

Each group is one decorator (``torque_model_options``, ``mcap_options``, ``retime_limit_options``,
``rerun_options``, ``analysis_options``, ``performance_options``) and one typed, read-only :class:`OptionGroup`
(:class:`TorqueModel`, :class:`McapInput`, :class:`McapOutput`, :class:`RetimeLimits`,
:class:`Rerun`, :class:`Analysis`, :class:`Performance`) that a command builds from what click
parsed with ``from_params(ctx)``; a field's name is its click parameter's name, and its default is
the option's, from :mod:`rnecli.defaults`. Where a command shows an option with its own wording
(``retime --params``, ``batch --topic``), the one declaration takes that help text as an argument.

"Was this option given?" is ``changed``: the options given on the command line (click's
``get_parameter_source``) with a value other than their default. An option given with its default
value changes nothing, so it is accepted where it does not apply (``--time-source auto`` on a CSV
trajectory, ``--window 11`` without ``--derive savgol``).

Cheap to import (click and :mod:`rnecli.defaults` only): ``rnecli --help`` imports it; the library
is imported inside the methods that need it. Units are SI and radians, as everywhere in rnecli.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import TYPE_CHECKING, Callable, ClassVar, TypeVar

import click
from click.core import ParameterSource

from .. import defaults
from ..errors import EXIT_LIMIT_EXCEEDED, EXIT_USAGE

if TYPE_CHECKING:
    from ..model import RobotModel
    from ..pipeline import TorqueOptions
    from ..retime import RetimeOptions
    from ..recording import RerunRecorder
    from ..session import AnalysisOptions

Decorator = Callable[[Callable], Callable]
G = TypeVar("G", bound="OptionGroup")



class FiniteFloat(click.types.FloatParamType):
    """A float option value that must be finite: ``nan``/``inf`` parse as floats, but no gravity, load,
    margin or step is meaningful as one, and would only give NaN torques reported as a result."""

    name = "finite float"

    def convert(self, value, param, ctx):
        import math

        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"expected a finite number, got {value!r}", param, ctx)
        return number


class FiniteFloatRange(click.FloatRange):
    """:class:`click.FloatRange` refusing NaN (which compares false with every bound) and infinity."""

    def convert(self, value, param, ctx):
        import math

        number = click.types.FloatParamType.convert(self, value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"expected a finite number, got {value!r}", param, ctx)
        return super().convert(value, param, ctx)


class FilePath(click.Path):
    """A file argument or option (``dir_okay=False``). A folder where a file is expected is reported
    as bad input (status 3, like a missing file: the file system, not the command line's form, is
    wrong), not as a usage error (2): one rule for every path, in the README's status table."""

    def convert(self, value, param, ctx):
        import os

        from ..errors import InputError

        if not self.dir_okay and value != "-" and os.path.isdir(value):
            raise InputError(str(value), None, "is a folder (expected a file)")
        return super().convert(value, param, ctx)


FINITE = FiniteFloat()
_POSITIVE = FiniteFloatRange(min=0, min_open=True)
_NOT_GIVEN = (ParameterSource.DEFAULT, ParameterSource.DEFAULT_MAP)


def options(*decorators: Decorator) -> Decorator:
    """One decorator applying ``decorators`` so that ``--help`` lists their options in this order."""
    def apply(f):
        for decorator in reversed(decorators):
            f = decorator(f)
        return f
    return apply


def flag(name: str) -> str:
    """The first flag of the running command's parameter ``name`` (``window`` → ``--window``), for a message."""
    return next(p.opts[0] for p in click.get_current_context().command.params if p.name == name)


class OptionGroup:
    """A group's values as a command parsed them. A subclass declares its fields as annotated class
    attributes with their defaults (a field's name is its click parameter's name), the last one
    ``changed``; an instance is made with keywords (a field not given keeps its default), its fields
    are read-only, and it compares and hashes by value, like a frozen dataclass.

    Why not ``@dataclass(frozen=True)``: a dataclass writes and compiles the source of its
    ``__init__``, ``__repr__``, ``__eq__``, ``__setattr__`` … when its class is created, ~0.9 ms per
    group here, ~13 ms of every run's start-up for the 15 groups (issue 17's small-run budget). The
    groups need none of it: they are built once per command, from keywords, and all their defaults
    are immutable values."""

    #: The fields' names, in declaration order (set for each subclass).
    FIELDS: ClassVar[tuple[str, ...]] = ()

    changed: tuple[str, ...]

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        names = tuple(name for name, kind in cls.__dict__.get("__annotations__", {}).items()
                      if not str(kind).startswith("ClassVar"))
        missing = [name for name in names if name not in cls.__dict__]
        if missing or not names or names[-1] != "changed":
            raise TypeError(f"{cls.__name__}: every field needs a default and the last one is 'changed' "
                            f"(no default: {missing})")
        cls.FIELDS = names

    def __init__(self, **values) -> None:
        unknown = [name for name in values if name not in self.FIELDS]
        if unknown:
            raise TypeError(f"{type(self).__name__}() got an unexpected keyword argument '{unknown[0]}'")
        cls = type(self)
        for name in self.FIELDS:
            object.__setattr__(self, name, values[name] if name in values else getattr(cls, name))

    def _values(self) -> tuple:
        return tuple(getattr(self, name) for name in self.FIELDS)

    def replace(self: G, **changes) -> G:
        """A copy with ``changes`` (as :func:`dataclasses.replace`)."""
        return type(self)(**{**{name: getattr(self, name) for name in self.FIELDS}, **changes})

    def __setattr__(self, name: str, value) -> None:
        raise AttributeError(f"cannot assign to field '{name}' of {type(self).__name__} (its values are fixed)")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"cannot delete field '{name}' of {type(self).__name__}")

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other._values() == self._values()

    def __hash__(self) -> int:
        return hash((type(self).__name__, self._values()))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{name}={getattr(self, name)!r}' for name in self.FIELDS)})"

    @classmethod
    def from_params(cls: type[G], ctx: click.Context) -> G:
        """The group from ``ctx.params``; a field the command has no option for keeps its default.
        ``changed``: the fields given on the command line with a value other than the default."""
        values, changed = {}, []
        for name in cls.FIELDS:
            if name == "changed" or name not in ctx.params:
                continue
            value = ctx.params[name]
            values[name] = value
            # Given (click knows the source) and not its default: an option given with its default
            # value changes nothing, and the commands have always accepted it where it does not apply.
            if ctx.get_parameter_source(name) not in _NOT_GIVEN and value != getattr(cls, name):
                changed.append(name)
        values["changed"] = tuple(changed)
        return cls(**values)


# ----- options of a command's own, declared once ---------------------------------------------------


def output_option(help: str, *, required: bool = True) -> Decorator:
    """-o/--output. ``required=False``: a command that may run check-only (``torques``)."""
    return click.option("-o", "--output", required=required, default=None,
                        type=FilePath(dir_okay=False, allow_dash=True), help=help)


def verbose_option() -> Decorator:
    return click.option("-v", "--verbose", is_flag=True,
                        help="Also say what was used from the input: the columns (or topics) read, the model joints "
                             "matched, the columns and joints ignored.")


def jobs_option(*, batch: bool = False) -> Decorator:
    """-j/--jobs, the one name for parallelism. ``batch``: files in parallel (parameter ``jobs``,
    default the number of cores); else the dynamics' worker processes (parameter ``threads``, as
    the hidden alias --threads of :func:`performance_options` names it too)."""
    return click.option(
        "-j", "--jobs", "jobs" if batch else "threads", type=click.IntRange(min=1),
        default=None if batch else defaults.THREADS, show_default=not batch, metavar="N",
        help="Local worker processes (default: the number of cores; 1 runs in this process)." if batch else
             "Parallel workers: the dynamics run in N processes (this one and N-1 workers sharing memory) and CSV "
             "output is formatted on N threads (2 at least); results are identical for any N. Example: -j 2 on a "
             "2-core machine.")


def quiet_option(help: str) -> Decorator:
    return click.option("-q", "--quiet", is_flag=True, help=help)


def report_option(help: str) -> Decorator:
    return click.option("--report", "report_path", type=FilePath(dir_okay=False, allow_dash=True),
                        metavar="FILE.json", help=help)


def params_option(help: str = "Parameter overrides and payloads (TOML).") -> Decorator:
    return click.option("--params", type=FilePath(dir_okay=False), help=help)


# ----- the torque model ----------------------------------------------------------------------------


class TorqueModel(OptionGroup):
    """How torques are computed (``torques``, ``batch``; ``retime`` has those that apply to a path).
    ``wrench_values``: (LINK, FX, FY, FZ, MX, MY, MZ) per --wrench; ``default_positions``: the
    JOINT=VALUE texts of --default-position (parsed, and checked against the model, by
    :meth:`torque_options`)."""

    gravity: tuple[float, ...] = defaults.GRAVITY
    wrench_values: tuple = ()
    params: str | None = None
    friction: bool = defaults.FRICTION
    wrenches: bool = False
    derive: str = defaults.DERIVE
    window: int = defaults.SAVGOL_WINDOW
    savgol_order: int = defaults.SAVGOL_ORDER
    degrees: bool = False
    default_positions: tuple[str, ...] = ()
    coulomb_velocity: float = defaults.COULOMB_VELOCITY
    wrench_on_values: tuple = ()
    payload_values: tuple = ()
    payload_at_values: tuple = ()
    changed: tuple[str, ...] = ()

    def payloads(self) -> tuple[dict, ...]:
        """--payload and --payload-at as ``[[payload]]`` tables (point masses; see
        :func:`rnecli.loaders.load_robot`), in the order given: --payload first."""
        out = [{"link": link, "mass": mass} for link, mass in self.payload_values]
        out += [{"link": link, "mass": mass, "offset": [cx, cy, cz]}
                for link, mass, cx, cy, cz in self.payload_at_values]
        return tuple(out)

    def torque_options(self, model: RobotModel) -> TorqueOptions:
        """The library's :class:`~rnecli.pipeline.TorqueOptions`, checked against ``model`` (an
        unknown --wrench link is an error now, not in the middle of a run)."""
        from ..pipeline import TorqueOptions

        given = [name for name in ("window", "savgol_order") if name in self.changed]
        if self.derive != "savgol" and given:  # would be silently ignored
            raise click.BadParameter(f"applies only with --derive savgol (this run derives with {self.derive})",
                                     param_hint=flag(given[0]))
        if self.derive == "savgol" and (self.window < 3 or self.window % 2 == 0):
            raise click.BadParameter(f"expected an odd number ≥ 3, got {self.window}", param_hint="--window")
        if self.derive == "savgol" and not 2 <= self.savgol_order < self.window:
            raise click.BadParameter(f"expected 2 ≤ order < window, got {self.savgol_order}",
                                     param_hint="--savgol-order")
        external = external_wrenches(model, self.wrench_values) + external_wrenches(model, self.wrench_on_values,
                                                                                   applied=True)
        return TorqueOptions(gravity=tuple(self.gravity), external_wrenches=external, friction=self.friction,
                             wrenches=self.wrenches, derive=self.derive, window=self.window, order=self.savgol_order,
                             degrees=self.degrees, default_position=parse_default_positions(self.default_positions),
                             coulomb_velocity=self.coulomb_velocity)


def torque_model_options(*, path: bool = False, identify: bool = False) -> Decorator:
    """--gravity … --default-position. ``path``: for ``retime``, whose input is a path of positions
    (no derivatives to estimate, no reaction wrenches to write), with its own wording. ``identify``:
    for ``identify`` (no loads, no reaction wrenches; --friction and --derive worded for it)."""
    gravity = click.option("--gravity", nargs=3, type=FINITE, default=defaults.GRAVITY, show_default=True,
                           metavar="GX GY GZ", help="Gravity in the base frame, m/s².")
    wrench = click.option("--wrench", "wrench_values", multiple=True, nargs=7,
                          type=(str, FINITE, FINITE, FINITE, FINITE, FINITE, FINITE), metavar="LINK FX FY FZ MX MY MZ",
                          help="A constant load that LINK exerts on its environment (N, N·m; link frame, moment "
                               "about the link origin). Repeatable.")
    friction = click.option(
        "--friction/--no-friction", default=defaults.FRICTION, show_default=True,
        help=IDENTIFY_FRICTION_HELP if identify else
        "Include Coulomb friction in the torque constraint (and viscous damping in the report)." if path else
             "Add viscous (b·q̇) and Coulomb (friction·sign q̇) joint friction.")
    degrees = click.option(
        "--degrees", is_flag=True,
        help="The path's revolute positions are in degrees (output is in radians)." if path else
             "Angles (revolute positions, velocities, accelerations) are in degrees.")
    default_position = click.option(
        "--default-position", "default_positions", multiple=True, metavar="JOINT=VALUE",
        help="Hold a joint missing from the path still at VALUE (rad or m; degrees with --degrees). Repeatable."
        if path else
        "Hold a joint still at VALUE (rad or m; degrees with --degrees): for a joint missing from the trajectory; "
        "if the file has it too, VALUE wins (with a warning). Repeatable, e.g. --default-position gripper=0.02.")
    wrench_on = click.option(
        "--wrench-on", "wrench_on_values", multiple=True, nargs=7,
        type=(str, float, float, float, float, float, float), metavar="LINK FX FY FZ MX MY MZ",
        help="A constant load applied TO LINK by its environment (Pinocchio's fext sign; N, N·m; link frame, moment "
             "about the link origin): the same as --wrench with every value negated. Repeatable.")
    payload = click.option(
        "--payload", "payload_values", multiple=True, nargs=2, type=(str, click.FloatRange(min=0, min_open=True)),
        metavar="LINK MASS",
        help="Add a point mass of MASS kg at LINK's origin (as a [[payload]] of --params without offset or inertia). "
             "Repeatable.")
    payload_at = click.option(
        "--payload-at", "payload_at_values", multiple=True, nargs=5,
        type=(str, click.FloatRange(min=0, min_open=True), float, float, float), metavar="LINK MASS CX CY CZ",
        help="Add a point mass of MASS kg at (CX, CY, CZ) m in LINK's frame. Repeatable.")
    if path:
        params = params_option("Parameter overrides and payloads (TOML); 'acceleration' per joint sets "
                               "acceleration limits.")
        return options(gravity, wrench, wrench_on, params, payload, payload_at, friction, degrees, default_position)
    if identify:  # loads are known: subtracted from the measured effort before the fit
        return options(gravity, wrench, wrench_on,
                       params_option("Parameter overrides and payloads (TOML) applied to ROBOT first: "
                                     "the prior, and the values of what is not identified."),
                       friction, _identify_derive(), _savgol_window(), _savgol_order(), degrees,
                       default_position)
    wrenches = click.option("--wrenches", is_flag=True,
                            help="Also write each joint's reaction force and moment (child link frame).")
    derive = _derive_option("How to estimate missing velocities/accelerations from positions: second-order finite "
                            "differences, cubic spline, or Savitzky–Golay smoothing (for noisy logs).")
    window = _savgol_window()
    savgol_order = _savgol_order()
    coulomb_velocity = click.option(
        "--coulomb-velocity", type=click.FloatRange(min=0.0), default=defaults.COULOMB_VELOCITY, show_default=True,
        metavar="V",
        help="Smooth Coulomb friction: friction·tanh(q̇/V) instead of friction·sign(q̇) (V in rad/s, m/s for "
             "sliding joints; 0 = sign). Near zero velocity, noise that flips the sign of q̇ then no longer makes "
             "the friction jump by 2·friction. E.g. --coulomb-velocity 0.01.")
    return options(gravity, wrench, wrench_on, params_option(), payload, payload_at, friction, wrenches, derive, window,
                   savgol_order, degrees, default_position, coulomb_velocity)


def _derive_option(help: str) -> Decorator:
    return click.option("--derive", type=click.Choice(defaults.DERIVE_METHODS), default=defaults.DERIVE,
                        show_default=True, help=help)


def _identify_derive() -> Decorator:
    return _derive_option("How to estimate velocities/accelerations a log lacks. From logged positions alone use "
                          "savgol (with a --window wide enough to smooth the noise; central differences amplify "
                          "position noise in q̈ by 1/dt² and bias the fit); a warning says when the q̈ noise "
                          "makes the result doubtful.")


IDENTIFY_FRICTION_HELP = ("The model has viscous and Coulomb joint friction (identified, unless --only). "
                          "--no-friction: none, neither identified nor in the model.")


def _savgol_window() -> Decorator:
    return click.option("--window", type=int, default=defaults.SAVGOL_WINDOW, show_default=True,
                        help="Savitzky–Golay window (odd number of samples).")


def _savgol_order() -> Decorator:
    return click.option("--savgol-order", type=int, default=defaults.SAVGOL_ORDER, show_default=True,
                        help="Savitzky–Golay polynomial degree.")


def parse_default_positions(values) -> dict[str, float]:
    """``("gripper=0.02", ...)`` → ``{"gripper": 0.02}``; a usage error for anything but JOINT=VALUE."""
    out = {}
    for item in values:
        name, sep, number = item.partition("=")
        try:
            if not sep or not name:
                raise ValueError
            out[name] = float(number)
        except ValueError:
            raise click.BadParameter(f"expected JOINT=VALUE, got {item!r}", param_hint="--default-position") from None
        if out[name] != out[name] or out[name] in (float("inf"), float("-inf")):
            raise click.BadParameter(f"expected a finite VALUE, got {item!r}", param_hint="--default-position")
    return out


def external_wrenches(model: RobotModel, wrench_values, *, applied: bool = False) -> tuple:
    """The --wrench values as :class:`~rnecli.dynamics.ExternalWrench` loads (an unknown link is bad
    input). ``applied``: --wrench-on values, the load applied *to* the link, which is the opposite of
    what the formulation's f_{n+1}, n_{n+1} (what the link exerts) hold: negated."""
    import numpy as np

    from ..dynamics import ExternalWrench

    sign = -1.0 if applied else 1.0
    external = []
    for link, fx, fy, fz, mx, my, mz in wrench_values:
        model.frame(link)  # unknown link: a clear error now
        external.append(ExternalWrench(link, sign * np.array([fx, fy, fz]), sign * np.array([mx, my, mz])))
    return tuple(external)


def format_option(name: str, choices, default, help: str) -> Decorator:
    """--format, declared once: its choices, default and meaning are the command's (``torques``: the
    MCAP output's encoding; ``info``: text or JSON)."""
    return click.option("--format", name, type=click.Choice(choices), default=default, show_default=True, help=help)


# ----- MCAP input and output -----------------------------------------------------------------------


class McapInput(OptionGroup):
    """How an MCAP trajectory is read (and ``absolute_time``: a CSV result of one keeps its stamps)."""

    topics: tuple[str, ...] = ()
    time_source: str = defaults.TIME_SOURCE
    salvage: bool = False
    reorder_window: float = defaults.REORDER_WINDOW
    absolute_time: bool = False
    changed: tuple[str, ...] = ()

    READER_FIELDS = ("topics", "time_source", "salvage", "reorder_window")

    def reader_options(self, *, changed_only: bool = False) -> dict:
        """The MCAP reader's keyword options (see :func:`rnecli.io.read_trajectory_chunks`);
        ``changed_only``: only those given, so that the reader's own defaults stay the defaults."""
        return {name: getattr(self, name) for name in self.READER_FIELDS
                if not changed_only or name in self.changed}


class McapOutput(OptionGroup):
    """How an MCAP result is written: the JointState topic, a copy of the input's channels, the encoding."""

    output_topic: str = defaults.OUTPUT_TOPIC
    copy_input: bool = False
    mcap_format: str = defaults.MCAP_FORMAT
    changed: tuple[str, ...] = ()


def mcap_options(*, batch: bool = False, input_only: bool = False) -> Decorator:
    """The MCAP input and output options (:class:`McapInput`, :class:`McapOutput`), listed together
    as ``--help`` always has. ``batch``: a batch's (its inputs may mix formats; its results' format
    is --output-format, so no --format and no --copy-input), with its own wording. ``input_only``:
    the reader's options alone, worded for several inputs (``identify``)."""
    topic = click.option(
        "--topic", "topics", multiple=True, metavar="NAME",
        help="MCAP inputs: the JointState topic to read (default: the only one). Repeatable (as torques --topic)."
        if batch or input_only else
        "MCAP input: the JointState topic to read (default: the only one). Repeat to merge joints split over "
        "several topics (matched by time stamp).")
    time_source = click.option(
        "--time-source", type=click.Choice(defaults.TIME_SOURCES), default=defaults.TIME_SOURCE, show_default=True,
        help="MCAP inputs: sample times from header.stamp, the log time, or auto (as torques --time-source)."
        if batch or input_only else
        "MCAP input: sample times from header.stamp, the message log time, or auto (header.stamp when non-zero, "
        "else log time).")
    salvage = click.option(
        "--salvage", is_flag=True,
        help="MCAP inputs cut off or damaged: use the messages before the damage (as torques --salvage)."
        if batch or input_only else
        "MCAP input cut off or damaged: process the messages before the damage instead of failing.")
    reorder_window = click.option(
        "--reorder-window", type=FiniteFloatRange(min=0), default=defaults.REORDER_WINDOW, show_default=True,
        metavar="SECONDS",
        help="MCAP inputs: how far out of order messages may be (as torques --reorder-window)."
        if batch or input_only else
             "MCAP input: messages are sorted by time within this much stamp time (memory grows with it); one "
             "later than that is an error.")
    absolute_time = click.option(
        "--absolute-time", is_flag=True,
        help="CSV results of MCAP inputs: absolute stamps (s since the epoch) in 'time' (as torques "
             "--absolute-time)." if batch else
             "CSV output from MCAP input: write absolute stamps (s since the epoch) in the 'time' column instead "
             "of seconds from the first sample.")
    output_topic = click.option(
        "--output-topic", default=defaults.OUTPUT_TOPIC, show_default=True, metavar="TOPIC",
        help="MCAP results: the topic of the JointState results (as torques --output-topic)." if batch else
             "MCAP output: the topic of the JointState results (effort = computed torques).")
    if batch:
        return options(topic, time_source, salvage, reorder_window, absolute_time, output_topic)
    if input_only:  # identify: its logs are read, nothing is written as MCAP
        return options(topic, time_source, salvage, reorder_window)
    copy_input = click.option("--copy-input", is_flag=True,
                              help="MCAP output: also copy every channel of the MCAP input, for one self-contained "
                                   "file.")
    mcap_format = format_option("mcap_format", defaults.MCAP_FORMATS, defaults.MCAP_FORMAT,
                                "MCAP output encoding: ROS 2 CDR (profile ros2) or JSON messages with a JSON schema.")
    return options(topic, time_source, absolute_time, output_topic, copy_input, mcap_format, salvage, reorder_window)


# ----- retime limits -------------------------------------------------------------------------------


class RetimeLimits(OptionGroup):
    """The time-parameterisation options of ``retime`` and ``torques --retime``."""

    velocity_scale: float = defaults.VELOCITY_SCALE
    acceleration_limit: float | None = None
    effort_scale: float = defaults.EFFORT_SCALE
    torque_limits: bool = defaults.TORQUE_LIMITS
    dt: float = defaults.RETIME_DT
    start_velocity: float = defaults.START_VELOCITY
    end_velocity: float = defaults.END_VELOCITY
    changed: tuple[str, ...] = ()

    def settings(self) -> RetimeOptions:
        """The library's :class:`~rnecli.retime.RetimeOptions`."""
        from ..retime import RetimeOptions

        return RetimeOptions(**{f.name: getattr(self, f.name) for f in dataclasses.fields(RetimeOptions)})


def velocity_scale_option() -> Decorator:
    return click.option("--velocity-scale", type=_POSITIVE, default=defaults.VELOCITY_SCALE, show_default=True,
                        help="Scale the joint velocity limits (URDF/DH 'velocity') by this factor.")


def acceleration_limit_option() -> Decorator:
    return click.option("--acceleration-limit", type=_POSITIVE, default=None, metavar="VALUE",
                        help="Joint acceleration limit (rad/s², m/s² for prismatic joints) for every joint whose "
                             "--params file sets none. URDF has no acceleration limits: one of the two is needed.")


def retime_limit_options() -> Decorator:
    return options(
        velocity_scale_option(),
        acceleration_limit_option(),
        click.option("--effort-scale", type=_POSITIVE, default=defaults.EFFORT_SCALE, show_default=True,
                     help="Scale the joint torque/force limits (URDF/DH 'effort') by this factor."),
        click.option("--torque-limits/--no-torque-limits", "torque_limits", default=defaults.TORQUE_LIMITS,
                     show_default=True,
                     help="Constrain joint torques to the effort limits, through the robot's dynamics (gravity, "
                          "--wrench loads, payloads and Coulomb friction as set for the run). Viscous damping "
                          "cannot be part of this constraint (toppra handles only dry friction): it is excluded "
                          "from the constraint but included in the reported torques."),
        click.option("--dt", type=_POSITIVE, default=defaults.RETIME_DT, show_default=True,
                     help="Output sample period, s (the last step, onto the end of the path, may be shorter)."),
        click.option("--start-velocity", type=FiniteFloatRange(0, 1), default=defaults.START_VELOCITY,
                     show_default=True,
                     help="Path speed at the start as a fraction in [0, 1] of the fastest the velocity limits "
                          "allow there (0: start at rest)."),
        click.option("--end-velocity", type=FiniteFloatRange(0, 1), default=defaults.END_VELOCITY, show_default=True,
                     help="Path speed at the end, as --start-velocity (0: stop at rest)."),
    )


# ----- Rerun recordings ----------------------------------------------------------------------------


class ViewerError(click.ClickException):
    """``--spawn``: no Rerun viewer could be started, or it went away (exit status 2)."""

    exit_code = EXIT_USAGE


class Rerun(OptionGroup):
    """A Rerun recording of the run: to a file (``rerun_path``), to a new viewer (``rerun_spawn``) or both."""

    rerun_path: str | None = None
    rerun_spawn: bool = False
    rerun_wrenches: bool = False
    rerun_max_rate: float = defaults.RERUN_MAX_RATE
    rerun_decimate: int = defaults.RERUN_DECIMATE
    changed: tuple[str, ...] = ()

    def recorder(self, model: RobotModel, robot, options: TorqueOptions) -> RerunRecorder | None:
        """A :class:`~rnecli.recording.RerunRecorder` as asked, or ``None``; a viewer that cannot start
        is a :class:`ViewerError` now, before any work."""
        if self.rerun_path is None and not self.rerun_spawn:
            if self.rerun_wrenches:
                raise click.BadParameter("needs --rerun FILE.rrd or --spawn", param_hint="--rerun-wrenches")
            return None
        from ..recording import RerunRecorder, ViewerUnavailableError
        try:
            return RerunRecorder(model, robot, path=self.rerun_path, spawn=self.rerun_spawn, options=options,
                                 wrenches=self.rerun_wrenches, max_rate=self.rerun_max_rate,
                                 decimate=self.rerun_decimate)
        except ViewerUnavailableError as error:
            raise ViewerError(str(error)) from None


def rerun_options(*, identify: bool = False) -> Decorator:
    """--rerun, --spawn, --rerun-wrenches, --rerun-max-rate, --rerun-decimate (:class:`Rerun`).
    ``identify``: --rerun and --rerun-decimate alone, worded for ``identify`` (series, no robot drawn)."""
    rerun_path = click.option(
        "--rerun", "rerun_path", type=FilePath(dir_okay=False), metavar="FILE.rrd",
        help="Also write a Rerun recording of the fit: per joint over time, the measured effort, the torques "
             "of ROBOT's model (before) and of the identified one (after), and both residuals (a second pass "
             "over the logs). Open it with: rerun FILE.rrd" if identify else
             "Also write a Rerun recording: the robot moving, and every joint's position, "
             "velocity, acceleration, effort (computed, measured, residual, friction, limits) "
             "over time. Open it with: rerun FILE.rrd")
    rerun_decimate = click.option(
        "--rerun-decimate", type=click.IntRange(min=1), default=defaults.RERUN_DECIMATE, show_default=True,
        metavar="N", help="Log every N-th sample of the time series (1 = all): for long logs.")
    if identify:
        return options(rerun_path, rerun_decimate)
    return options(
        rerun_path,
        click.option("--spawn", "rerun_spawn", is_flag=True,
                     help="Stream the recording to a newly started Rerun viewer (needs a display)."),
        click.option("--rerun-wrenches", is_flag=True,
                     help="Draw each joint's reaction force and moment as arrows in the recording."),
        click.option("--rerun-max-rate", type=FiniteFloatRange(min=0.0, min_open=True), default=defaults.RERUN_MAX_RATE,
                     show_default=True, metavar="HZ",
                     help="Robot poses (and wrench arrows) per second of trajectory time in the recording."),
        rerun_decimate,
    )


# ----- analysis ------------------------------------------------------------------------------------


class Analysis(OptionGroup):
    """The run's analysis: the report (file, table layout, limit gating), the limit margins, the
    torque components and the friction fit."""

    report_path: str | None = None
    report_format: str = defaults.TABLE_FORMAT
    fail_on_limit: bool = False
    effort_margin: float = defaults.EFFORT_MARGIN
    velocity_margin: float = defaults.VELOCITY_MARGIN
    components: bool = False
    fit_friction_path: str | None = None
    changed: tuple[str, ...] = ()

    def settings(self) -> AnalysisOptions:
        """What the library's analysis computes (:class:`~rnecli.session.AnalysisOptions`)."""
        from ..session import AnalysisOptions

        return AnalysisOptions(components=self.components, effort_margin=self.effort_margin,
                               velocity_margin=self.velocity_margin)

    def check_outputs(self, output) -> None:
        """Usage errors now, not after the whole run: two outputs on standard output, a report or
        fit file in a folder that does not exist."""
        from pathlib import Path

        stdout_users = [name for name, path in (("-o", output), ("--report", self.report_path),
                                                ("--fit-friction", self.fit_friction_path)) if path == "-"]
        if len(stdout_users) > 1:
            raise click.UsageError(f"{' and '.join(stdout_users)} cannot both write to standard output ('-')")
        from ..io.atomic import check_writable

        for path in (self.report_path, self.fit_friction_path):
            if path and path != "-":
                check_writable(Path(path))  # missing folder: bad input (3), as for -o; read-only: 7


def analysis_options(*, batch: bool = False, retime: bool = False) -> Decorator:
    """--report … --fit-friction (:class:`Analysis`). ``batch``: the margins, --components and
    --fail-on-limit (each file's report goes into the batch's report.json), with its own wording.
    ``retime``: the report of the retimed trajectory (--report, --table-format, --fail-on-limit and
    the margins; no components or friction fit, which need a logged motion)."""
    fail_on_limit = click.option(
        "--fail-on-limit", is_flag=True,
        help=f"Exit with status {EXIT_LIMIT_EXCEEDED} if any file exceeds an effort, velocity or position limit "
             "(and none failed)." if batch else
             f"Exit with status {EXIT_LIMIT_EXCEEDED} if any effort, velocity or position limit is exceeded (the "
             "output is still written), listing each violation on standard error.")
    effort_margin = click.option(
        "--effort-margin", type=_POSITIVE, default=defaults.EFFORT_MARGIN, show_default=True,
        help="Fraction of each effort limit that counts as exceeded: 0.9 flags |τ| > 90 % of the limit.")
    velocity_margin = click.option("--velocity-margin", type=_POSITIVE, default=defaults.VELOCITY_MARGIN,
                                   show_default=True, help="Fraction of each velocity limit that counts as exceeded.")
    components = click.option(
        "--components", is_flag=True,
        help="Also write the torque split gravity/, inertial/ (M q̈, armature included), coriolis/ (C q̇), "
             "friction/ and external/ (wrenches) per joint; they sum to effort/.")
    if batch:
        return options(effort_margin, velocity_margin, components, fail_on_limit)
    report = report_option("Also write the run's report as JSON (schema rnecli.report/1, see the README); "
                           "'-' = stdout.")
    table_format = click.option("--table-format", "report_format", type=click.Choice(defaults.TABLE_FORMATS),
                                default=defaults.TABLE_FORMAT, show_default=True,
                                help="Layout of the summary table printed on standard error (json: the --report "
                                     "document).")
    fit_friction = click.option("--fit-friction", "fit_friction_path", type=FilePath(dir_okay=False, allow_dash=True),
                                metavar="FILE.toml",
                                help="Fit each joint's viscous and Coulomb friction (and an offset) to measured − "
                                     "computed effort by least squares; write them as a --params TOML file ('-' = "
                                     "stdout).")
    if retime:
        return options(report, table_format, fail_on_limit, effort_margin, velocity_margin)
    return options(report, table_format, fail_on_limit, effort_margin, velocity_margin, components, fit_friction)


# ----- performance ---------------------------------------------------------------------------------


class Performance(OptionGroup):
    """How the run uses the machine: the progress bar, worker processes, samples per chunk. None of
    them changes a result."""

    progress: bool | None = None  # None: only when standard error is a terminal
    threads: int = defaults.THREADS
    chunk_size: int | None = None  # None: scaled to the run's width (rnecli.chunking)
    threads_alias: int | None = None  # --threads, the hidden old name of -j/--jobs
    changed: tuple[str, ...] = ()

    @classmethod
    def from_params(cls, ctx: click.Context) -> "Performance":
        """As :meth:`OptionGroup.from_params`, with the old --threads N folded into ``threads``
        (-j wins when both are given)."""
        group = super().from_params(ctx)
        if group.threads_alias is not None and "threads" not in group.changed:
            changed = tuple(c for c in group.changed if c != "threads_alias") + ("threads",)
            return group.replace(threads=group.threads_alias, changed=changed)
        return group

    def show_progress(self, quiet: bool) -> bool:
        show = self.progress if self.progress is not None else sys.stderr.isatty()
        return bool(show) and not quiet


def performance_options() -> Decorator:
    return options(
        click.option("--progress/--no-progress", default=None,
                     help="Progress bar on standard error [default: only when it is a terminal, never with --quiet]."),
        jobs_option(),
        click.option("--threads", "threads_alias", type=click.IntRange(min=1), default=None, hidden=True,
                     help="The old name of -j/--jobs."),
        click.option("--chunk-size", type=click.IntRange(min=1), default=None,
                     metavar="SAMPLES",
                     help="Samples read, computed and written at a time: memory stays bounded whatever the "
                          "file's length (results do not depend on it) [default: "
                          f"{defaults.CHUNK_SAMPLES}, fewer for wide runs (many joints, a floating base, "
                          f"--wrenches) so a chunk needs about {defaults.CHUNK_BYTES >> 20} MiB]."),
    )


# ----- MCAP results for viewers: the robot (/tf, /tf_static, /robot_description) and log times ----


class McapViewer(OptionGroup):
    """What an MCAP result carries for a viewer beyond the JointStates: the robot's link poses
    (``tf``: None = for URDF robots, at most ``tf_max_rate`` per s) and the log time of the
    trajectory's time 0 (``start_time``: the text given, ISO 8601 or epoch seconds)."""

    tf: bool | None = None
    tf_max_rate: float = defaults.TF_MAX_RATE
    start_time: str | None = None
    changed: tuple[str, ...] = ()

    def run_options(self) -> dict:
        """:func:`rnecli.run.run_torques`' keywords for the link poses."""
        return {"tf": self.tf, "tf_max_rate": self.tf_max_rate}

    def start_time_ns(self) -> int | None:
        """--start-time in ns since the epoch (None when not given); a usage error when unreadable."""
        return None if self.start_time is None else parse_start_time(self.start_time)

    def check(self, trajectory, output) -> None:
        """Usage errors for options that would be silently ignored: they need an .mcap output;
        --start-time also needs a trajectory without stamps of its own (not .mcap)."""
        mcap_output = str(output).lower().endswith(".mcap")
        for name in ("tf", "tf_max_rate", "start_time"):
            if name in self.changed and not mcap_output:
                raise click.BadParameter("only applies to an .mcap output", param_hint=flag(name))
        from ..io import is_message_log

        if self.start_time is not None and is_message_log(trajectory):
            raise click.BadParameter("an MCAP or bag trajectory has its own time stamps, which the output keeps",
                                     param_hint="--start-time")
        if "tf_max_rate" in self.changed and self.tf is False:
            raise click.BadParameter("applies only with --tf", param_hint="--tf-max-rate")
        self.start_time_ns()


def parse_start_time(text: str) -> int:
    """``2026-12-16T09:00:00.5Z`` (ISO 8601; no zone = UTC) or ``1765875600.5`` (s since the epoch)
    → int ns since the epoch, exact to the nanosecond (no float rounding)."""
    import datetime
    import re
    from decimal import Decimal, InvalidOperation

    value = text.strip()
    try:
        seconds = Decimal(value)
        if seconds.is_finite():
            return int(seconds * 1_000_000_000)
    except InvalidOperation:
        pass
    match = re.fullmatch(r"(\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(?::\d{2})?)(?:\.(\d{1,9}))?(Z|[+-]\d{2}:?\d{2})?", value)
    if match:
        head, fraction, zone = match.groups()
        zone = "+00:00" if zone in (None, "Z") else zone
        try:
            moment = datetime.datetime.fromisoformat(head.replace(" ", "T") + zone)
        except ValueError:
            moment = None
        if moment is not None:
            whole = int(moment.timestamp())
            return whole * 1_000_000_000 + int((fraction or "0").ljust(9, "0"))
    raise click.BadParameter(f"expected an ISO 8601 time (e.g. 2026-12-16T09:00:00Z; no zone = UTC) or seconds "
                             f"since the epoch (e.g. 1765875600.25), got {text!r}", param_hint="--start-time")


def mcap_viewer_options(*, batch: bool = False) -> Decorator:
    """--tf/--no-tf, --tf-max-rate, --start-time (:class:`McapViewer`). ``batch``: the first two
    (each input keeps its own time)."""
    tf = click.option("--tf/--no-tf", "tf", default=None,
                     help="MCAP output: also write the robot's link poses (rnecli's forward kinematics) on /tf, the "
                          "fixed joints' on /tf_static and the URDF on /robot_description, so that Foxglove's 3D "
                          "panel shows the robot moving and the wrench frames attach [default: for URDF robots; "
                          "--tf with a DH robot writes its frames only].")
    max_rate = click.option("--tf-max-rate", type=_POSITIVE, default=defaults.TF_MAX_RATE, show_default=True,
                            metavar="HZ",
                            help="MCAP output: /tf messages per second of trajectory time at most (the first sample "
                                 "of each 1/HZ slot), as --rerun-max-rate for the Rerun recording.")
    if batch:
        return options(tf, max_rate)
    return options(
        tf, max_rate,
        click.option("--start-time", metavar="TIME",
                     help="MCAP output from a CSV/Parquet trajectory: the log time of its time 0, ISO 8601 "
                          "(2026-12-16T09:00:00Z; no zone = UTC) or seconds since the epoch [default: "
                          "1970-01-01]. Recorded in the file's rnecli metadata."),
    )


# ----- where the robot comes from, and how a log's names and times read ---------------------------


class RobotSource(OptionGroup):
    """Where the robot description comes from: a file (``.urdf``, ``.toml``, ``.xacro`` expanded
    with ``xacro_args``), or the trajectory bag's ``/robot_description`` when ROBOT is omitted;
    ``package_paths`` resolve ``package://`` and ``$(find pkg)``."""

    xacro_args: tuple[str, ...] = ()
    package_paths: tuple[str, ...] = ()
    changed: tuple[str, ...] = ()

    def open(self, robot, trajectory):
        """The robot as a file (:class:`~rnecli.loaders.xacro.RobotFile`; close it after the run):
        ``robot`` itself, its xacro expansion, or (``robot`` None) the bag's description."""
        from pathlib import Path

        from ..loaders.xacro import RobotFile, bag_robot, parse_xacro_args, xacro_robot

        if self.package_paths:
            # rerun's URDF loader (the recording's meshes) looks in ROS_PACKAGE_PATH only: put the
            # --package-path folders there too, for this process.
            import os

            os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(
                [*self.package_paths, *filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep))])
        if robot is None:
            from ..io import is_message_log

            if not is_message_log(trajectory):
                raise click.UsageError(f"missing ROBOT: only a bag or MCAP file carrying /robot_description can be "
                                       f"given alone (got {trajectory})")
            if self.xacro_args:
                raise click.BadParameter("needs a .xacro ROBOT", param_hint="--xacro-arg")
            return bag_robot(trajectory)
        from ..io import is_message_log

        if is_message_log(robot) and not str(robot).lower().endswith((".urdf", ".xml", ".toml", ".xacro")):
            if self.xacro_args:
                raise click.BadParameter("needs a .xacro ROBOT", param_hint="--xacro-arg")
            return bag_robot(robot)  # ROBOT given as a bag (the trajectory's own, or another one)
        if str(robot).lower().endswith(".xacro"):
            from ..errors import InputError

            try:
                args = parse_xacro_args(self.xacro_args)
            except InputError as error:  # a malformed option value: a usage error (exit 2), not bad input
                raise click.BadParameter(error.message, param_hint="--xacro-arg") from None
            return xacro_robot(robot, args, self.package_paths)
        if self.xacro_args:
            raise click.BadParameter(f"needs a .xacro ROBOT (got {robot})", param_hint="--xacro-arg")
        return RobotFile(path=Path(str(robot)), label=str(robot))


def robot_source_options() -> Decorator:
    """--xacro-arg, --package-path (:class:`RobotSource`)."""
    return options(
        click.option("--xacro-arg", "xacro_args", multiple=True, metavar="NAME:=VALUE",
                     help="An argument of a .xacro ROBOT (as `xacro robot.urdf.xacro NAME:=VALUE`). Repeatable."),
        click.option("--package-path", "package_paths", multiple=True, metavar="DIR",
                     type=click.Path(file_okay=False),
                     help="Where ROS packages are, for package:// meshes and xacro's $(find pkg): DIR/<pkg>, DIR "
                          "itself, or DIR/share/<pkg>; looked in before ROS_PACKAGE_PATH and AMENT_PREFIX_PATH. "
                          "Repeatable."),
    )


class LogReading(OptionGroup):
    """How a trajectory's names and times are read: ``joint_maps`` (``--map``: FILE_NAME=MODEL_NAME or
    a TOML file) for any format, ``time_unit`` for a CSV's time column."""

    joint_maps: tuple[str, ...] = ()
    time_unit: str | None = None
    changed: tuple[str, ...] = ()

    def reader_options(self, trajectory) -> dict:
        """The reader's keyword options (``joint_map``, ``time_unit``); --time-unit on a message log
        (whose stamps are nanoseconds) is a usage error."""
        from ..io import is_message_log
        from ..io.csv_dialects import parse_joint_map

        from ..errors import InputError

        out: dict = {}
        if self.joint_maps:
            try:
                out["joint_map"] = parse_joint_map(self.joint_maps)
            except InputError as error:
                if error.source != "--map":  # a mapping file's own error: bad input, naming the file
                    raise
                raise click.BadParameter(f"{error.location + ': ' if error.location else ''}{error.message}",
                                         param_hint="--map") from None
        if self.time_unit is not None:
            if is_message_log(trajectory):
                raise click.BadParameter("only applies to CSV trajectories (bag and MCAP stamps are nanoseconds)",
                                         param_hint="--time-unit")
            out["time_unit"] = self.time_unit
        return out


def log_reading_options() -> Decorator:
    """--map, --time-unit (:class:`LogReading`)."""
    return options(
        click.option("--map", "joint_maps", multiple=True, metavar="FILE_NAME=MODEL_NAME|FILE.toml",
                     help="The trajectory names a joint FILE_NAME, the robot MODEL_NAME (any format). Repeatable; "
                          "or a TOML file of FILE_NAME = \"MODEL_NAME\" lines."),
        click.option("--time-unit", type=click.Choice(defaults.TIME_UNITS), default=None,
                     help="CSV trajectories: the unit of the time column [default: a unit the header or a units "
                          "row names, else s; an implausible time step is a warning]."),
    )


# ----- pictures ------------------------------------------------------------------------------------


class Plot(OptionGroup):
    """``--plot FILE``: a picture of the run (:mod:`rnecli.recording.plot`), PNG, SVG or one HTML page."""

    plot_path: str | None = None
    changed: tuple[str, ...] = ()

    def check(self) -> None:
        """An extension that names no picture format is a usage error now, before any work."""
        from pathlib import Path

        if self.plot_path is None:
            return
        if Path(self.plot_path).suffix.lower() not in (".png", ".svg", ".html"):
            raise click.BadParameter(f"expected a file name ending in .png, .svg or .html, got '{self.plot_path}'",
                                     param_hint="--plot")
        folder = Path(self.plot_path).parent
        if not folder.is_dir():
            raise click.BadParameter(f"folder '{folder}' does not exist", param_hint="--plot")

    def plotter(self, model, *, effort_margin: float = defaults.EFFORT_MARGIN,
                velocity_margin: float = defaults.VELOCITY_MARGIN, title: str = ""):
        """A :class:`~rnecli.recording.plot.RunPlot` observer when --plot was given, else None."""
        if self.plot_path is None:
            return None
        from ..recording.plot import RunPlot

        return RunPlot(model, effort_margin=effort_margin, velocity_margin=velocity_margin, title=title)


def plot_option() -> Decorator:
    return click.option(
        "--plot", "plot_path", type=click.Path(dir_okay=False), metavar="FILE.png|.svg|.html",
        help="Also draw the run: per joint, torque over time (computed; measured and residual when the input "
             "has effort) against the effort limit and margin, and velocity against its limit, with the samples "
             "beyond the margin marked. .html: one self-contained page with the summary table (a CI artifact). "
             "Long logs are drawn as their min/max envelope, in bounded memory.")


# ----- a part of the trajectory --------------------------------------------------------------------


class Window(OptionGroup):
    """--start, --end, --every: which samples of the trajectory are used (:class:`rnecli.window.SampleWindow`)."""

    start: float | None = None
    end: float | None = None
    every: int = 1
    changed: tuple[str, ...] = ()

    def sample_window(self):
        import math

        from ..window import SampleWindow

        for name in ("start", "end"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise click.BadParameter(f"expected a finite time in s, got {value}", param_hint=f"--{name}")
        if self.start is not None and self.end is not None and self.end < self.start:
            raise click.BadParameter(f"{self.end:g} s is before --start {self.start:g} s", param_hint="--end")
        return SampleWindow(start=self.start, end=self.end, every=self.every)


def window_options() -> Decorator:
    return options(
        click.option("--start", type=float, default=None, metavar="SECONDS",
                     help="Use only samples at or after this time (s of the trajectory's time; an MCAP log's "
                          "seconds from its first sample)."),
        click.option("--end", type=float, default=None, metavar="SECONDS",
                     help="Use only samples at or before this time (s, as --start)."),
        click.option("--every", type=click.IntRange(min=1), default=1, show_default=True, metavar="N",
                     help="Use every N-th sample (of the --start/--end window), before velocities and accelerations "
                          "are derived: a quick look at a long log."),
    )


# ----- the model cache -----------------------------------------------------------------------------


def cache_option() -> Decorator:
    """--no-cache, on every command that loads a robot (see :mod:`rnecli.loaders.cache`)."""
    return click.option("--no-cache", "no_cache", is_flag=True,
                        help="Build the robot model from its files instead of reusing the one an earlier run "
                             "stored in the cache folder ($XDG_CACHE_HOME/rnecli, default ~/.cache/rnecli); the "
                             "results are the same either way. RNECLI_NO_CACHE=1 does the same for every run.")


def model_cache(ctx: click.Context) -> bool | None:
    """``load_robot``'s ``cache`` argument for this command: False with --no-cache, else None
    (on, unless RNECLI_NO_CACHE says otherwise)."""
    return False if ctx.params.get("no_cache") else None
# ----- floating base and loads ---------------------------------------------------------------------


class FloatingBase(OptionGroup):
    """A floating base (the robot's root link free, its motion from the trajectory) and what to
    write of it."""

    floating_base: bool = False
    centroidal: bool = False
    base_topic: str | None = None
    wrench_topics: tuple[str, ...] = ()
    exerted_topics: tuple[str, ...] = ()
    sync_tolerance: float = defaults.SYNC_TOLERANCE
    base_frame: str | None = None
    world_frame: str | None = None
    changed: tuple[str, ...] = ()

    MCAP_FIELDS = ("base_topic", "base_frame", "world_frame", "wrench_topics", "exerted_topics", "sync_tolerance")

    def reader_options(self, trajectory, output=None) -> dict:
        """The MCAP/bag reader's options for the base and wrench topics (a usage error on a CSV
        trajectory, where they would be silently ignored). ``--world-frame`` also names the parent
        frame of a floating base's ``/tf`` transform in an ``.mcap`` ``output``."""
        from ..io import is_message_log

        mcap_output = output is not None and str(output).lower().endswith(".mcap")
        # --world-frame names the output's world frame too: not an input-only option then.
        given = [name for name in self.MCAP_FIELDS if name in self.changed
                 and not (name == "world_frame" and mcap_output and not self.base_frame)]
        if not is_message_log(trajectory):
            if given:
                raise click.BadParameter("only applies to MCAP and bag trajectories (a CSV or Parquet file "
                                         "gives base/… and wrench/… columns)", param_hint=flag(given[0]))
            return {}
        for name in ("base_topic", "base_frame"):
            if getattr(self, name) and not self.floating_base:
                raise click.BadParameter("needs --floating-base", param_hint=flag(name))
        if self.base_topic and self.base_frame:
            raise click.BadParameter("give the base's motion once: --base-topic (Odometry) or --base-frame (/tf)",
                                     param_hint="--base-frame")
        if self.world_frame and not self.base_frame and not mcap_output:
            raise click.BadParameter("applies with --base-frame, or to an .mcap output with a floating base",
                                     param_hint="--world-frame")
        return {"base_topic": self.base_topic, "base_frame": self.base_frame,
                "world_frame": self.world_frame if self.base_frame else None,
                "wrench_topics": self.wrench_topics, "exerted_topics": self.exerted_topics,
                "tolerance": self.sync_tolerance}

    def tf_world_frame(self, model: RobotModel, output) -> str | None:
        """The parent frame of a floating base's ``/tf`` transform in an MCAP result (``--world-frame``;
        None: the default, see :mod:`rnecli.transforms`); a usage error when it would be ignored."""
        mcap_output = output is not None and str(output).lower().endswith(".mcap")
        if self.world_frame and not self.base_frame and mcap_output and not model.floating:
            raise click.BadParameter("applies with a floating base (--floating-base, or a URDF floating joint)",
                                     param_hint="--world-frame")
        if self.world_frame and self.world_frame in model.frames:
            raise click.BadParameter(f"'{self.world_frame}' is a link of the robot: name the fixed frame the base "
                                     "moves in", param_hint="--world-frame")
        return self.world_frame if mcap_output and model.floating else None

    def model(self, model: RobotModel, robot) -> RobotModel:
        """``model`` with its base free when asked (a URDF floating joint frees it anyway)."""
        if self.centroidal and not (self.floating_base or model.floating):
            raise click.BadParameter("needs a floating base (--floating-base, or a URDF floating joint)",
                                     param_hint="--centroidal")
        if not self.floating_base:
            return model
        from ..floating import floating_model

        return floating_model(model, robot)


def floating_base_options() -> Decorator:
    """--floating-base, --centroidal (:class:`FloatingBase`)."""
    return options(
        click.option("--floating-base", is_flag=True,
                     help="The robot's root link is a free body (6 DOF) whose motion the trajectory gives: CSV "
                          "columns base/position/x|y|z (m, world = gravity's frame) and base/orientation/x|y|z|w "
                          "(unit quaternion, base axes in the world); optional base/linear_velocity/* (m/s), "
                          "base/angular_velocity/* (rad/s, also with --degrees; base frame, as in "
                          "nav_msgs/Odometry), "
                          "base/linear_acceleration/* (d²/dt² of the position, in the base frame) and "
                          "base/angular_acceleration/* (derived with --derive when missing). Writes "
                          "base/force/x|y|z and base/moment/x|y|z: the wrench (base frame, moment about the base "
                          "origin) the world must apply to the base beyond the given loads. A URDF 'floating' "
                          "joint from a world link means the same. --gravity is then in the world frame."),
        click.option("--centroidal", is_flag=True,
                     help="With a floating base: also write com/x|y|z (m) and the centroidal momentum "
                          "momentum/linear/x|y|z (kg·m/s) and momentum/angular/x|y|z (kg·m²/s, about the CoM), "
                          "world frame."),
        click.option("--base-topic", metavar="TOPIC",
                     help="MCAP or bag input with --floating-base: the base's motion from this nav_msgs/msg/Odometry "
                          "topic (pose of child_frame_id in header.frame_id = the world; twist in the child "
                          "frame), interpolated at the joint samples' stamps."),
        click.option("--base-frame", metavar="FRAME",
                     help="MCAP or bag input with --floating-base: the base's pose is that of FRAME in the /tf "
                          "(and /tf_static) transforms, chains of transforms composed; its rates are derived."),
        click.option("--world-frame", metavar="FRAME",
                     help="With --base-frame: the fixed frame the base's pose is taken in [default: the topmost "
                          "frame above the base]. In an .mcap output with a floating base: the parent frame of "
                          "the base's /tf transform (the base's pose in the world; Foxglove's fixed frame) "
                          "[default: the frame of the input's --base-topic or --base-frame pose, else the URDF "
                          "floating joint's parent link, else 'world']."),
        click.option("--wrench-topic", "wrench_topics", multiple=True, metavar="TOPIC",
                     help="MCAP or bag input: a geometry_msgs/msg/WrenchStamped force/torque sensor topic; "
                          "header.frame_id names a link or fixed frame of the model. A sensor publishes the "
                          "wrench the environment applies to it (ROS convention), the opposite of --wrench: "
                          "it is negated. Repeatable; interpolated at the joint samples' stamps."),
        click.option("--wrench-topic-exerted", "exerted_topics", multiple=True, metavar="TOPIC",
                     help="As --wrench-topic, for a driver that publishes what the link exerts on its "
                          "environment (the --wrench convention): not negated. Repeatable."),
        click.option("--sync-tolerance", type=click.FloatRange(min=0), default=defaults.SYNC_TOLERANCE,
                     show_default=True, metavar="SECONDS",
                     help="MCAP/bag base and wrench topics: a joint sample between two messages further apart than "
                          "this, or outside a topic's time range, is dropped (and counted in a warning)."),
    )

# ----- identify ------------------------------------------------------------------------------------


class Identify(OptionGroup):
    """What ``identify`` identifies and reports (see :class:`rnecli.identify.IdentifyOptions`)."""

    fix: tuple[str, ...] = ()
    only: tuple[str, ...] = ()
    inertia: bool = True
    offsets: bool = False
    validate: tuple[str, ...] = ()
    report_path: str | None = None
    changed: tuple[str, ...] = ()

    def settings(self, friction: bool):
        """The library's :class:`~rnecli.identify.IdentifyOptions`; ``friction``: the model has friction."""
        from ..identify import IdentifyOptions

        return IdentifyOptions(friction=friction, inertia=self.inertia, model_friction=friction, fix=tuple(self.fix),
                               only=tuple(self.only), offsets=self.offsets)


def identify_options() -> Decorator:
    return options(
        click.option("--validate", multiple=True, type=click.Path(dir_okay=False), metavar="LOG",
                     help="A held-out log (not fitted): the report gives the residual RMS on it before and after. "
                          "Repeatable."),
        click.option("--fix", multiple=True, metavar="LINK",
                     help="Hold the body of LINK (its moving link and the links fixed to it) at the robot file's "
                          "values. Repeatable."),
        click.option("--only", multiple=True, metavar="LINK",
                     help="Identify the body of LINK alone (e.g. a payload on the tool: --only tool0); every "
                          "other parameter, friction included, is held at the robot file's values. Repeatable."),
        click.option("--inertia/--no-inertia", default=True, show_default=True,
                     help="Identify the bodies' inertial parameters; --no-inertia identifies friction only."),
        click.option("--offsets", is_flag=True,
                     help="Also fit a constant effort offset per joint (sensor bias); reported, not a model "
                          "parameter."),
        report_option("Write the identification report as JSON (schema rnecli.identify/1; '-' = standard "
                      "output)."),
    )


# ----- excite --------------------------------------------------------------------------------------


class Excite(OptionGroup):
    """The excitation trajectory's series, sampling, pose and limits (:class:`rnecli.excite.ExciteOptions`)."""

    harmonics: int = defaults.EXCITE_HARMONICS
    period: float = defaults.EXCITE_PERIOD
    duration: float | None = None
    rate: float = defaults.EXCITE_RATE
    poses: tuple[str, ...] = ()
    velocity_scale: float = defaults.VELOCITY_SCALE
    acceleration_limit: float | None = None
    torque_scale: float | None = None
    floor_height: float | None = None
    clearance: float = 0.0
    budget: float = defaults.EXCITE_BUDGET
    changed: tuple[str, ...] = ()

    def settings(self):
        from ..excite import ExciteOptions

        pose = {}
        for item in self.poses:
            name, sep, value = item.partition("=")
            try:
                if not sep or not name:
                    raise ValueError
                pose[name] = float(value)
            except ValueError:
                raise click.BadParameter(f"expected JOINT=VALUE, got {item!r}", param_hint="--pose") from None
        if "clearance" in self.changed and self.floor_height is None:
            raise click.BadParameter("a clearance above what? give --floor-height too", param_hint="--clearance")
        return ExciteOptions(harmonics=self.harmonics, period=self.period, duration=self.duration, rate=self.rate,
                             pose=pose, velocity_scale=self.velocity_scale, acceleration_limit=self.acceleration_limit,
                             torque_limits=self.torque_scale is not None,
                             torque_scale=1.0 if self.torque_scale is None else self.torque_scale,
                             floor_height=self.floor_height, clearance=self.clearance, budget=self.budget)


def excite_options() -> Decorator:
    return options(
        click.option("--harmonics", type=click.IntRange(min=2), default=defaults.EXCITE_HARMONICS, show_default=True,
                     help="Harmonics of the Fourier series per joint (frequencies l/period, l = 1…N)."),
        click.option("--period", type=_POSITIVE, default=defaults.EXCITE_PERIOD, show_default=True,
                     help="Period of the series, s (its base frequency is 1/period)."),
        click.option("--duration", type=_POSITIVE, default=None,
                     help="Length of the trajectory, s, rounded up to whole periods [default: one period]."),
        click.option("--rate", type=_POSITIVE, default=defaults.EXCITE_RATE, show_default=True,
                     help="Samples per second of the output."),
        click.option("--pose", "poses", multiple=True, metavar="JOINT=VALUE",
                     help="Where the trajectory starts and ends at rest (rad or m) [default: the middle of each "
                          "joint's range]. Repeatable."),
        velocity_scale_option(),
        acceleration_limit_option(),
        click.option("--torque-scale", type=_POSITIVE, default=None, metavar="FRACTION",
                     help="Also keep every joint's torque/force within FRACTION × its effort limit (URDF/DH "
                          "'effort', or --params 'effort') at every sample, computed by rnecli's inverse dynamics "
                          "with gravity, friction and any --params payload; joints without an effort limit are "
                          "free [default: no torque constraint]."),
        click.option("--floor-height", type=FiniteFloat(), default=None, metavar="Z",
                     help="Keep every link origin above the plane z = Z of the base frame, m (e.g. the floor or a "
                          "table top), at every sample. Links fixed to the base do not move and are not checked."),
        click.option("--clearance", type=FiniteFloatRange(0, None), default=0.0, show_default=True, metavar="D",
                     help="With --floor-height: the least height of every link origin above that plane, m."),
        click.option("--budget", type=_POSITIVE, default=defaults.EXCITE_BUDGET, show_default=True, metavar="SECONDS",
                     help="Time for the condition-number optimisation (the best of many random starts, then "
                          "L-BFGS); more gives a better conditioned trajectory, with diminishing returns."),
    )
