"""The torque pipeline, chunk by chunk: reader → joint matching → derivatives → dynamics → writer.

Every stage works on :class:`~rnecli.trajectory.Trajectory` chunks, so a file far larger than
memory streams through in bounded memory. Derivatives need neighbouring samples: the stream keeps
a halo of samples across chunk edges so that the result is identical to the whole-file computation
(the ``spline`` method is global and gathers the whole trajectory first).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np

from . import defaults
from .dynamics import BaseMotion, ExternalWrench, InverseDynamicsResult, inverse_dynamics
from .errors import InputError
from .model import RobotModel
from .trajectory import (Trajectory, complete_derivatives, concatenate, match_joints,
                         minimum_samples, needs_derivatives)


@dataclass(frozen=True)
class TorqueOptions:
    """How to compute: gravity (m/s², base frame), external wrenches, friction on/off, whether to
    return joint reaction wrenches, how to derive missing q̇/q̈, and angle units of the input."""

    gravity: Sequence[float] = defaults.GRAVITY
    external_wrenches: Sequence[ExternalWrench] = ()
    friction: bool = defaults.FRICTION
    wrenches: bool = False
    derive: str = defaults.DERIVE
    window: int = defaults.SAVGOL_WINDOW  # samples, for derive="savgol"
    order: int = defaults.SAVGOL_ORDER  # polynomial degree, for derive="savgol"
    degrees: bool = False
    default_position: Mapping[str, float] = field(default_factory=dict)  # in the input's units (see degrees)
    threads: int = defaults.THREADS  # worker processes for the dynamics (the result does not depend on it)
    coulomb_velocity: float = defaults.COULOMB_VELOCITY  # rad/s (m/s): > 0 smooths Coulomb friction, tanh(q̇/V)


@dataclass
class TorqueChunk:
    """One chunk of results: the trajectory as used (q, q̇, q̈ filled in) and its dynamics."""

    trajectory: Trajectory
    result: InverseDynamicsResult


def to_model_units(model: RobotModel, trajectory: Trajectory, degrees: bool) -> Trajectory:
    """Convert revolute joints' angles (and their rates) from degrees to radians when asked."""
    if not degrees:
        return trajectory
    revolute = ~model.is_prismatic[model.independent]
    scale = np.where(revolute, np.pi / 180.0, 1.0)

    def convert(values):
        return None if values is None else values * scale
    return trajectory.replace(position=convert(trajectory.position), velocity=convert(trajectory.velocity),
                              acceleration=convert(trajectory.acceleration))


#: Metadata key of a chunk whose velocities and accelerations all came with the input (none derived).
GIVEN_DERIVATIVES = "derivatives_given"


def derivative_halo(method: str, window: int) -> int:
    """Samples of context each side of a chunk so that chunked derivatives equal whole-file ones."""
    # central: the uneven-step correction of f''_i reads samples i−2 … i+2.
    return 2 if method == "central" else window


def with_derivatives(chunks: Iterable[Trajectory], method: str = defaults.DERIVE, *,
                     window: int = defaults.SAVGOL_WINDOW, order: int = defaults.SAVGOL_ORDER) -> Iterator[Trajectory]:
    """Fill in missing q̇/q̈ chunk by chunk, with a halo across chunk edges (exact, see module doc)."""
    iterator = iter(chunks)
    first = next(iterator, None)
    if first is None:
        return
    if not needs_derivatives(first):
        # Marked, so that observers judging derived accelerations (analysis.noise) skip these chunks.
        yield from (c.replace(metadata={**c.metadata, GIVEN_DERIVATIVES: True}) for c in (first, *iterator))
        return
    if method == "spline":  # global: needs everything at once
        yield complete_derivatives(concatenate([first, *iterator]), method, window=window, order=order)
        return
    halo = derivative_halo(method, window)
    # Left context kept from the samples already emitted: 2·halo + 1 samples, so that the one-sided
    # end stencils of the last computation (central: the last four samples) see the same samples
    # as the whole-file computation.
    keep = 2 * halo + 1
    # A buffer is only differentiated once it is long enough that its first samples (at the true
    # start of the file) get the same stencils as in the whole-file computation.
    enough = keep + minimum_samples(method, window)
    context: Trajectory | None = None  # samples already emitted, kept as left context
    pending = first  # samples received, not yet emitted
    for chunk in iterator:
        buffer = concatenate([c for c in (context, pending, chunk) if c is not None])
        start = 0 if context is None else context.n_samples
        stop = buffer.n_samples - halo
        if stop - start <= 0 or buffer.n_samples < enough:  # tiny chunks: wait for more
            pending = buffer.slice(start, buffer.n_samples)
            continue
        done = complete_derivatives(buffer, method, window=window, order=order)
        yield done.slice(start, stop)
        context = buffer.slice(max(0, stop - keep), stop)
        pending = buffer.slice(stop, buffer.n_samples)
    buffer = concatenate([c for c in (context, pending) if c is not None])
    start = 0 if context is None else context.n_samples
    if context is None and buffer.n_samples < minimum_samples(method, window):
        complete_derivatives(buffer, method, window=window, order=order)  # raises the clear error
    done = complete_derivatives(buffer, method, window=window, order=order)
    yield done.slice(start, buffer.n_samples)


def torque_chunks(model: RobotModel, chunks: Iterable[Trajectory], options: TorqueOptions = TorqueOptions()
                  ) -> Iterator[TorqueChunk]:
    """The torque pipeline over a stream of trajectory chunks (any joint order in the input).

    ``options.external_wrenches`` must be constant loads ((3,) force and moment): chunks do not
    know where they start in the file. A load that varies over time goes to
    :func:`~rnecli.dynamics.inverse_dynamics` directly, as (T, 3) series.
    """
    names = model.independent_names
    for wrench in options.external_wrenches:
        if np.shape(wrench.force) != (3,) or np.shape(wrench.moment) != (3,):
            raise ValueError(f"external wrench on '{wrench.link}': the pipeline takes constant (3,) force and "
                             "moment; pass (T, 3) series to inverse_dynamics directly")

    def prepared():
        for chunk in chunks:
            matched = match_joints(chunk, names, default_position=options.default_position)
            yield to_model_units(model, matched, options.degrees)

    checked = False
    for chunk in with_derivatives(prepared(), options.derive, window=options.window, order=options.order):
        if not checked:  # what the input carries is the same in every chunk: check the first
            check_floating_input(model, chunk)
            checked = True
        loads = list(options.external_wrenches)
        # Loads that vary in time (wrench/<link>/… columns) add to the constant ones, sample by sample.
        loads += [ExternalWrench(link, values[:, :3], values[:, 3:]) for link, values in chunk.loads.items()]
        result = inverse_dynamics(model, chunk.position, chunk.velocity, chunk.acceleration,
                                  gravity=options.gravity, external_wrenches=loads,
                                  friction=options.friction, wrenches=options.wrenches, threads=options.threads,
                                  coulomb_velocity=options.coulomb_velocity,
                                  base=base_motion(chunk) if model.floating else None)
        yield TorqueChunk(chunk, result)


def check_floating_input(model: RobotModel, chunk: Trajectory) -> None:
    """A floating base needs its pose in the input; a load column must name a link of the model."""
    if model.floating and (chunk.base_orientation is None or chunk.base_position is None):
        raise InputError(chunk.source, "base", "the robot has a floating base: expected its pose, columns "
                         "base/position/x|y|z and base/orientation/x|y|z|w (MCAP, bags: --base-topic or --base-frame)")
    sources = chunk.metadata.get("load_sources", {})
    for link in chunk.loads:
        if link not in model.frames:
            where = sources.get(link, f"column 'wrench/{link}/force/x'")  # a CSV column, or an MCAP topic
            raise InputError(chunk.source, where, "names no link or fixed frame of the "
                             f"model (links: {', '.join(model.frames)})")


def base_motion(chunk: Trajectory) -> BaseMotion:
    """The floating base's motion of a chunk whose derivatives are complete."""
    assert chunk.base_orientation is not None and chunk.base_angular_velocity is not None
    assert chunk.base_linear_acceleration is not None and chunk.base_angular_acceleration is not None
    return BaseMotion(orientation=chunk.base_orientation, angular_velocity=chunk.base_angular_velocity,
                      linear_acceleration=chunk.base_linear_acceleration,
                      angular_acceleration=chunk.base_angular_acceleration, position=chunk.base_position,
                      linear_velocity=chunk.base_linear_velocity)


def compute_torques(model: RobotModel, trajectory: Trajectory, options: TorqueOptions = TorqueOptions()
                    ) -> TorqueChunk:
    """The whole pipeline on an in-memory trajectory, as one chunk."""
    parts = list(torque_chunks(model, [trajectory], options))
    if not parts:
        raise InputError(trajectory.source, None, "no samples")
    return TorqueChunk(concatenate([p.trajectory for p in parts]), _concat_results([p.result for p in parts]))


def _concat_results(results: Sequence[InverseDynamicsResult]) -> InverseDynamicsResult:
    if len(results) == 1:
        return results[0]
    force = None if results[0].joint_force is None else np.concatenate([r.joint_force for r in results])
    moment = None if results[0].joint_moment is None else np.concatenate([r.joint_moment for r in results])
    base_force = None if results[0].base_force is None else np.concatenate([r.base_force for r in results])
    base_moment = None if results[0].base_moment is None else np.concatenate([r.base_moment for r in results])
    return InverseDynamicsResult(np.concatenate([r.tau for r in results]), force, moment, base_force, base_moment)
