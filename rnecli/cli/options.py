"""Every command-line option of rnecli, declared once, in groups.

Each group is one decorator (``torque_model_options``, ``mcap_options``, ``retime_limit_options``,
``rerun_options``, ``analysis_options``, ``performance_options``) and one typed, frozen dataclass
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
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, TypeVar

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

_POSITIVE = click.FloatRange(min=0, min_open=True)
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
    """A group's values as a command parsed them (subclasses are frozen dataclasses whose fields are
    click parameter names, with a last field ``changed``)."""

    changed: tuple[str, ...]

    @classmethod
    def from_params(cls: type[G], ctx: click.Context) -> G:
        """The group from ``ctx.params``; a field the command has no option for keeps its default.
        ``changed``: the fields given on the command line with a value other than the default."""
        values, changed = {}, []
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            if f.name == "changed" or f.name not in ctx.params:
                continue
            value = ctx.params[f.name]
            values[f.name] = value
            # Given (click knows the source) and not its default: an option given with its default
            # value changes nothing, and the commands have always accepted it where it does not apply.
            if ctx.get_parameter_source(f.name) not in _NOT_GIVEN and value != f.default:
                changed.append(f.name)
        values["changed"] = tuple(changed)
        return cls(**values)


# ----- options of a command's own, declared once ---------------------------------------------------


def output_option(help: str) -> Decorator:
    return click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, allow_dash=True), help=help)


def quiet_option(help: str) -> Decorator:
    return click.option("-q", "--quiet", is_flag=True, help=help)


def report_option(help: str) -> Decorator:
    return click.option("--report", "report_path", type=click.Path(dir_okay=False, allow_dash=True),
                        metavar="FILE.json", help=help)


def params_option(help: str = "Parameter overrides and payloads (TOML).") -> Decorator:
    return click.option("--params", type=click.Path(dir_okay=False), help=help)


# ----- the torque model ----------------------------------------------------------------------------


@dataclass(frozen=True)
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
    changed: tuple[str, ...] = ()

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
        external = external_wrenches(model, self.wrench_values)
        return TorqueOptions(gravity=tuple(self.gravity), external_wrenches=external, friction=self.friction,
                             wrenches=self.wrenches, derive=self.derive, window=self.window, order=self.savgol_order,
                             degrees=self.degrees, default_position=parse_default_positions(self.default_positions))


def torque_model_options(*, path: bool = False, identify: bool = False) -> Decorator:
    """--gravity … --default-position. ``path``: for ``retime``, whose input is a path of positions
    (no derivatives to estimate, no reaction wrenches to write), with its own wording. ``identify``:
    for ``identify`` (no loads, no reaction wrenches; --friction and --derive worded for it)."""
    gravity = click.option("--gravity", nargs=3, type=float, default=defaults.GRAVITY, show_default=True,
                           metavar="GX GY GZ", help="Gravity in the base frame, m/s².")
    wrench = click.option("--wrench", "wrench_values", multiple=True, nargs=7,
                          type=(str, float, float, float, float, float, float), metavar="LINK FX FY FZ MX MY MZ",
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
    if path:
        params = params_option("Parameter overrides and payloads (TOML); 'acceleration' per joint sets "
                               "acceleration limits.")
        return options(gravity, wrench, params, friction, degrees, default_position)
    if identify:
        return options(gravity, params_option("Parameter overrides and payloads (TOML) applied to ROBOT first: "
                                              "the prior, and the values of what is not identified."),
                       friction, _identify_derive(), _savgol_window(), _savgol_order(), degrees,
                       default_position)
    wrenches = click.option("--wrenches", is_flag=True,
                            help="Also write each joint's reaction force and moment (child link frame).")
    derive = _derive_option("How to estimate missing velocities/accelerations from positions: second-order finite "
                            "differences, cubic spline, or Savitzky–Golay smoothing (for noisy logs).")
    window = _savgol_window()
    savgol_order = _savgol_order()
    return options(gravity, wrench, params_option(), friction, wrenches, derive, window, savgol_order, degrees,
                   default_position)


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
    return out


def external_wrenches(model: RobotModel, wrench_values) -> tuple:
    """The --wrench values as :class:`~rnecli.dynamics.ExternalWrench` loads (an unknown link is bad input)."""
    import numpy as np

    from ..dynamics import ExternalWrench

    external = []
    for link, fx, fy, fz, mx, my, mz in wrench_values:
        model.frame(link)  # unknown link: a clear error now
        external.append(ExternalWrench(link, np.array([fx, fy, fz]), np.array([mx, my, mz])))
    return tuple(external)


# ----- MCAP input and output -----------------------------------------------------------------------


@dataclass(frozen=True)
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


@dataclass(frozen=True)
class McapOutput(OptionGroup):
    """How an MCAP result is written: the JointState topic, a copy of the input's channels, the encoding."""

    output_topic: str = defaults.OUTPUT_TOPIC
    copy_input: bool = False
    mcap_format: str = defaults.MCAP_FORMAT
    changed: tuple[str, ...] = ()


def mcap_options(*, batch: bool = False) -> Decorator:
    """The MCAP input and output options (:class:`McapInput`, :class:`McapOutput`), listed together
    as ``--help`` always has. ``batch``: a batch's (its inputs may mix formats; its results' format
    is --output-format, so no --format and no --copy-input), with its own wording."""
    topic = click.option(
        "--topic", "topics", multiple=True, metavar="NAME",
        help="MCAP inputs: the JointState topic to read (default: the only one). Repeatable (as torques --topic)."
        if batch else
        "MCAP input: the JointState topic to read (default: the only one). Repeat to merge joints split over "
        "several topics (matched by time stamp).")
    time_source = click.option(
        "--time-source", type=click.Choice(defaults.TIME_SOURCES), default=defaults.TIME_SOURCE, show_default=True,
        help="MCAP inputs: sample times from header.stamp, the log time, or auto (as torques --time-source)."
        if batch else
        "MCAP input: sample times from header.stamp, the message log time, or auto (header.stamp when non-zero, "
        "else log time).")
    salvage = click.option(
        "--salvage", is_flag=True,
        help="MCAP inputs cut off or damaged: use the messages before the damage (as torques --salvage)." if batch
        else "MCAP input cut off or damaged: process the messages before the damage instead of failing.")
    reorder_window = click.option(
        "--reorder-window", type=click.FloatRange(min=0), default=defaults.REORDER_WINDOW, show_default=True,
        metavar="SECONDS",
        help="MCAP inputs: how far out of order messages may be (as torques --reorder-window)." if batch else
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
    copy_input = click.option("--copy-input", is_flag=True,
                              help="MCAP output: also copy every channel of the MCAP input, for one self-contained "
                                   "file.")
    mcap_format = click.option("--format", "mcap_format", type=click.Choice(defaults.MCAP_FORMATS),
                               default=defaults.MCAP_FORMAT, show_default=True,
                               help="MCAP output encoding: ROS 2 CDR (profile ros2) or JSON messages with a JSON "
                                    "schema.")
    return options(topic, time_source, absolute_time, output_topic, copy_input, mcap_format, salvage, reorder_window)


# ----- retime limits -------------------------------------------------------------------------------


@dataclass(frozen=True)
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
        click.option("--start-velocity", type=click.FloatRange(0, 1), default=defaults.START_VELOCITY,
                     show_default=True,
                     help="Path speed at the start as a fraction in [0, 1] of the fastest the velocity limits "
                          "allow there (0: start at rest)."),
        click.option("--end-velocity", type=click.FloatRange(0, 1), default=defaults.END_VELOCITY, show_default=True,
                     help="Path speed at the end, as --start-velocity (0: stop at rest)."),
    )


# ----- Rerun recordings ----------------------------------------------------------------------------


class ViewerError(click.ClickException):
    """``--spawn``: no Rerun viewer could be started, or it went away (exit status 2)."""

    exit_code = EXIT_USAGE


@dataclass(frozen=True)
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


def rerun_options() -> Decorator:
    """--rerun, --spawn, --rerun-wrenches, --rerun-max-rate, --rerun-decimate (:class:`Rerun`)."""
    return options(
        click.option("--rerun", "rerun_path", type=click.Path(dir_okay=False), metavar="FILE.rrd",
                     help="Also write a Rerun recording: the robot moving, and every joint's position, "
                          "velocity, acceleration, effort (computed, measured, residual, friction, limits) "
                          "over time. Open it with: rerun FILE.rrd"),
        click.option("--spawn", "rerun_spawn", is_flag=True,
                     help="Stream the recording to a newly started Rerun viewer (needs a display)."),
        click.option("--rerun-wrenches", is_flag=True,
                     help="Draw each joint's reaction force and moment as arrows in the recording."),
        click.option("--rerun-max-rate", type=click.FloatRange(min=0.0, min_open=True), default=defaults.RERUN_MAX_RATE,
                     show_default=True, metavar="HZ",
                     help="Robot poses (and wrench arrows) per second of trajectory time in the recording."),
        click.option("--rerun-decimate", type=click.IntRange(min=1), default=defaults.RERUN_DECIMATE,
                     show_default=True, metavar="N",
                     help="Log every N-th sample of the time series (1 = all): for long logs."),
    )


# ----- analysis ------------------------------------------------------------------------------------


@dataclass(frozen=True)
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
        for option, path in (("--report", self.report_path), ("--fit-friction", self.fit_friction_path)):
            folder = Path(path).parent if path and path != "-" else None
            if folder is not None and not folder.is_dir():
                raise click.BadParameter(f"folder '{folder}' does not exist", param_hint=option)


def analysis_options(*, batch: bool = False) -> Decorator:
    """--report … --fit-friction (:class:`Analysis`). ``batch``: the margins, --components and
    --fail-on-limit (each file's report goes into the batch's report.json), with its own wording."""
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
    fit_friction = click.option("--fit-friction", "fit_friction_path", type=click.Path(dir_okay=False, allow_dash=True),
                                metavar="FILE.toml",
                                help="Fit each joint's viscous and Coulomb friction (and an offset) to measured − "
                                     "computed effort by least squares; write them as a --params TOML file ('-' = "
                                     "stdout).")
    return options(report, table_format, fail_on_limit, effort_margin, velocity_margin, components, fit_friction)


# ----- performance ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Performance(OptionGroup):
    """How the run uses the machine: the progress bar, worker processes, samples per chunk. None of
    them changes a result."""

    progress: bool | None = None  # None: only when standard error is a terminal
    threads: int = defaults.THREADS
    chunk_size: int = defaults.CHUNK_SAMPLES
    changed: tuple[str, ...] = ()

    def show_progress(self, quiet: bool) -> bool:
        show = self.progress if self.progress is not None else sys.stderr.isatty()
        return bool(show) and not quiet


def performance_options() -> Decorator:
    return options(
        click.option("--progress/--no-progress", default=None,
                     help="Progress bar on standard error [default: only when it is a terminal, never with --quiet]."),
        click.option("--threads", type=click.IntRange(min=1), default=defaults.THREADS, show_default=True,
                     help="Parallel workers: the dynamics run in N processes (this one and N-1 workers sharing "
                          "memory) and CSV output is formatted on N threads; results are identical for any N. "
                          "Example: --threads 2 on a 2-core machine."),
        click.option("--chunk-size", type=click.IntRange(min=1), default=defaults.CHUNK_SAMPLES, show_default=True,
                     metavar="SAMPLES",
                     help="Samples read, computed and written at a time: memory stays bounded whatever the "
                          "file's length (results do not depend on it)."),
    )


# ----- identify ------------------------------------------------------------------------------------


@dataclass(frozen=True)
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


@dataclass(frozen=True)
class Excite(OptionGroup):
    """The excitation trajectory's series, sampling, pose and limits (:class:`rnecli.excite.ExciteOptions`)."""

    harmonics: int = defaults.EXCITE_HARMONICS
    period: float = defaults.EXCITE_PERIOD
    duration: float | None = None
    rate: float = defaults.EXCITE_RATE
    poses: tuple[str, ...] = ()
    velocity_scale: float = defaults.VELOCITY_SCALE
    acceleration_limit: float | None = None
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
        return ExciteOptions(harmonics=self.harmonics, period=self.period, duration=self.duration, rate=self.rate,
                             pose=pose, velocity_scale=self.velocity_scale, acceleration_limit=self.acceleration_limit)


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
    )
