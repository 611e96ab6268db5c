"""Torque decomposition: the computed τ split into gravity, inertial, Coriolis, friction and
external-load terms, and the residual against measured effort, as extra output series.

The decomposition uses the linearity of Newton–Euler in (gravity, q̈, loads) and the quadratic
velocity terms (equations 3.13–3.26): with ``rnea(q, q̇, q̈, g, loads)``,

    τ = rnea(q, 0, 0, g) + rnea(q, 0, q̈, 0) + rnea(q, q̇, 0, 0) + friction(q̇) + rnea(q, 0, 0, 0, loads)
        gravity           inertial M(q)q̈      Coriolis C(q,q̇)q̇   friction        external wrenches

each term one batched pass over the chunk (armature·q̈ is part of the inertial term). Units: N·m
for revolute joints, N for prismatic ones; one column per independent joint, model order.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from ..dynamics import ExternalWrench, body_loads, expand_mimic, friction_torque, reduce_mimic, rnea
from ..model import RobotModel
from ..run import ExtraSeries

COMPONENTS = ("gravity", "inertial", "coriolis", "friction", "external")


def _full_state(model, chunk):
    traj = chunk.trajectory
    return (expand_mimic(model, traj.position), expand_mimic(model, traj.velocity, derivative=True),
            expand_mimic(model, traj.acceleration, derivative=True))


def torque_component(model: RobotModel, chunk, options, component: str) -> np.ndarray:
    """One term of the decomposition (module docstring) for a result chunk: (T, dof), N·m or N.

    The five terms sum to the chunk's total τ up to rounding. One batched N–E pass per term.
    """
    tau = _component_full(model, chunk, options, component)
    return reduce_mimic(model, tau[:, :model.n_joints])


def base_component(model: RobotModel, chunk, options, component: str) -> np.ndarray:
    """A floating base's share of one term (the six base wrench rows: force, moment), (T, 6)."""
    if component == "friction":
        return np.zeros((chunk.trajectory.n_samples, 6))
    return _component_full(model, chunk, options, component)[:, model.n_joints:]


def _component_full(model: RobotModel, chunk, options, component: str) -> np.ndarray:
    """One term on every moving joint (and, with a floating base, its six wrench rows after them).
    A floating base's motion splits the same way: its angular velocity with q̇ (Coriolis), its
    accelerations with q̈ (inertial); its linear velocity enters no term (3.70)."""
    q, qd, qdd = _full_state(model, chunk)
    zero = np.zeros_like(q)
    none = (0.0, 0.0, 0.0)
    bases: dict = {}
    if model.floating:
        from ..pipeline import base_motion

        full = base_motion(chunk.trajectory)
        still = np.zeros_like(full.angular_velocity)
        bases = {"gravity": {"base": dataclasses.replace(full, angular_velocity=still, linear_acceleration=still,
                                                         angular_acceleration=still)},
                 "inertial": {"base": dataclasses.replace(full, angular_velocity=still)},
                 "coriolis": {"base": dataclasses.replace(full, linear_acceleration=still,
                                                          angular_acceleration=still)}}
        bases["external"] = bases["gravity"]
    if component == "gravity":
        tau = rnea(model, q, zero, zero, gravity=options.gravity, wrenches=False, **bases.get(component, {}))[0]
    elif component == "inertial":  # M(q) q̈, armature·q̈ included
        tau = rnea(model, q, zero, qdd, gravity=none, wrenches=False, **bases.get(component, {}))[0]
    elif component == "coriolis":  # C(q, q̇) q̇
        tau = rnea(model, q, qd, zero, gravity=none, wrenches=False, **bases.get(component, {}))[0]
    elif component == "friction":
        tau = friction_torque(model, qd, options.coulomb_velocity) if options.friction else zero
    elif component == "external":
        # The constant loads and the chunk's time-varying ones (wrench/<link>/… columns).
        wrenches = list(options.external_wrenches) + [ExternalWrench(link, v[:, :3], v[:, 3:])
                                                      for link, v in chunk.trajectory.loads.items()]
        if not wrenches:
            tau = np.zeros((q.shape[0], q.shape[1] + 6 * model.floating))
        else:
            force, moment = body_loads(model, wrenches, q.shape[0])
            tau = rnea(model, q, zero, zero, gravity=none, body_force=force, body_moment=moment,
                       wrenches=False, **bases.get(component, {}))[0]
    else:
        raise ValueError(f"unknown torque component {component!r} (expected one of {', '.join(COMPONENTS)})")
    return tau


def component_series(components: Sequence[str] = COMPONENTS) -> list[ExtraSeries]:
    """Extra output series ``<component>/<joint>`` for ``run_torques(..., extra_series=...)``."""
    def make(name):
        return ExtraSeries(name, lambda model, chunk, options: torque_component(model, chunk, options, name))
    return [make(name) for name in components]


def residual_series() -> ExtraSeries:
    """``residual/<joint>`` = measured − computed effort; written only when the input has effort."""
    return ExtraSeries("residual", lambda model, chunk, options: chunk.trajectory.effort - chunk.result.tau,
                       when=lambda chunk: chunk.trajectory.effort is not None)


def base_component_columns(components: Sequence[str] = COMPONENTS):
    """A floating base's rows of the decomposition: ``<component>/base/force/x`` … ``/moment/z``
    columns (N; N·m about the base origin; base frame), as ``run_torques(..., extra_columns=...)``."""
    from ..run import BASE_WRENCH_COLUMNS, ExtraColumns

    names = tuple(f"{c}/{column}" for c in components for column in BASE_WRENCH_COLUMNS)

    def compute(model, chunk, options):
        out = {}
        for c in components:
            values = base_component(model, chunk, options, c)
            out.update({f"{c}/{column}": values[:, k] for k, column in enumerate(BASE_WRENCH_COLUMNS)})
        return out
    return ExtraColumns(names, compute)
