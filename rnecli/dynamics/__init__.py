"""The Newton–Euler core: inverse dynamics of a :class:`~rnecli.model.RobotModel`, batched over time.

The one public face of the package; its parts import downward only:

* :mod:`.plan` — per-model constants of the fast kernel (each body's matrices in its aligned frame);
* :mod:`.recursion` — the traced recursion (3.13)–(3.26), one forward and one backward pass, each
  joint's part from its kind (:mod:`rnecli.joints`), compiled by :mod:`rnecli.tracer`;
* :mod:`.blocks` — a compiled kernel run over a trajectory, block by block;
* :mod:`.pool` — worker processes that share a call's blocks (``threads`` ≥ 2);
* :mod:`.mimic` — mimic joints expanded to, and generalised forces reduced from, all moving joints;
* :mod:`.kinematics` — joint placements, body poses, energies (plain numpy);
* :mod:`.inverse` — :func:`rnea`, :func:`inverse_dynamics`, external loads and friction;
* :mod:`.regressor` — the joint-torque regressor Y(q, q̇, q̈), τ = Y θ, for identification.

``docs/method.md`` is the formulation as implemented, with the equation numbers the code cites.
"""

from __future__ import annotations

from .inverse import (DEFAULT_GRAVITY, BaseMotion, ExternalWrench, InverseDynamicsResult, body_loads, friction_torque,
                      inverse_dynamics, joint_friction, rnea, start_workers)
from .kinematics import body_poses, energies, joint_transforms
from .mimic import expand_mimic, reduce_mimic
from .recursion import kernel_source
from .regressor import model_parameters, parameter_names, regressor

__all__ = ["DEFAULT_GRAVITY", "ExternalWrench", "InverseDynamicsResult", "body_loads", "body_poses", "energies",
           "BaseMotion", "expand_mimic", "friction_torque", "inverse_dynamics", "joint_friction", "joint_transforms",
           "kernel_source", "model_parameters", "parameter_names", "reduce_mimic", "regressor", "rnea",
           "start_workers"]
