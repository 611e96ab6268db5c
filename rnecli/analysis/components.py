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

from typing import Sequence

import numpy as np

from ..dynamics import body_loads, expand_mimic, friction_torque, reduce_mimic, rnea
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
    q, qd, qdd = _full_state(model, chunk)
    zero = np.zeros_like(q)
    none = (0.0, 0.0, 0.0)
    if component == "gravity":
        tau = rnea(model, q, zero, zero, gravity=options.gravity, wrenches=False)[0]
    elif component == "inertial":
        tau = rnea(model, q, zero, qdd, gravity=none, wrenches=False)[0]  # M(q) q̈, armature·q̈ included
    elif component == "coriolis":
        tau = rnea(model, q, qd, zero, gravity=none, wrenches=False)[0]  # C(q, q̇) q̇
    elif component == "friction":
        tau = friction_torque(model, qd, options.coulomb_velocity) if options.friction else zero
    elif component == "external":
        wrenches = options.external_wrenches  # constant loads (the pipeline refuses series)
        if not wrenches:
            tau = zero
        else:
            force, moment = body_loads(model, wrenches, q.shape[0])
            tau = rnea(model, q, zero, zero, gravity=none, body_force=force, body_moment=moment,
                       wrenches=False)[0]
    else:
        raise ValueError(f"unknown torque component {component!r} (expected one of {', '.join(COMPONENTS)})")
    return reduce_mimic(model, tau)


def component_series(components: Sequence[str] = COMPONENTS) -> list[ExtraSeries]:
    """Extra output series ``<component>/<joint>`` for ``run_torques(..., extra_series=...)``."""
    def make(name):
        return ExtraSeries(name, lambda model, chunk, options: torque_component(model, chunk, options, name))
    return [make(name) for name in components]


def residual_series() -> ExtraSeries:
    """``residual/<joint>`` = measured − computed effort; written only when the input has effort."""
    return ExtraSeries("residual", lambda model, chunk, options: chunk.trajectory.effort - chunk.result.tau,
                       when=lambda chunk: chunk.trajectory.effort is not None)
