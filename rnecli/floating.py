"""A floating base and measured loads in a run: the model made floating, and the extra output columns.

Library-level helpers for the commands (the dynamics are in :mod:`rnecli.dynamics`, the conventions
in docs/method.md, "A floating base"). Output columns: ``base/force/x|y|z`` (N) and
``base/moment/x|y|z`` (N·m, about the base origin), base frame — the wrench the world must apply to
the base (:data:`rnecli.run.BASE_WRENCH_COLUMNS`); with ``--centroidal``, ``com/x|y|z`` (m),
``momentum/linear/x|y|z`` (kg·m/s) and ``momentum/angular/x|y|z`` (kg·m²/s, about the CoM), world frame.
"""

from __future__ import annotations

from pathlib import Path

from .errors import InputError
from .model import RobotModel

#: The --centroidal output columns.
CENTROIDAL_COLUMNS = tuple(f"com/{axis}" for axis in "xyz") + tuple(
    f"momentum/{kind}/{axis}" for kind in ("linear", "angular") for axis in "xyz")


def floating_model(model: RobotModel, robot_path) -> RobotModel:
    """The model with its root link free (``--floating-base``). A DH robot has no root link to free:
    that is bad input (its chain is fixed to frame 0 by the DH convention)."""
    if Path(str(robot_path)).suffix.lower() == ".toml":
        raise InputError(str(robot_path), "--floating-base", "expected a URDF robot: a DH chain is fixed to its "
                         "frame 0 and has no root link to free")
    return model.with_floating_base()


def centroidal_columns(model: RobotModel, chunk, options) -> dict:
    """The --centroidal columns (:data:`CENTROIDAL_COLUMNS`) of a result chunk, (T,) each."""
    import numpy as np

    from .dynamics import expand_mimic
    from .dynamics.centroidal import centroidal

    t = chunk.trajectory
    T = t.n_samples
    zeros = np.zeros((T, 3))
    values = centroidal(model, expand_mimic(model, t.position), expand_mimic(model, t.velocity, derivative=True),
                        t.base_orientation, t.base_position,
                        t.base_linear_velocity if t.base_linear_velocity is not None else zeros,
                        t.base_angular_velocity)
    stacked = np.concatenate([values.com, values.linear, values.angular], axis=1)
    return {name: stacked[:, k] for k, name in enumerate(CENTROIDAL_COLUMNS)}


def floating_extra_columns(model: RobotModel, *, centroidal: bool, components: bool) -> tuple:
    """A floating base's extra output columns for ``run_torques(..., extra_columns=...)``: the base
    rows of the torque components (with ``components``) and the --centroidal columns."""
    from .analysis.components import base_component_columns
    from .run import ExtraColumns

    out = []
    if components and model.floating:
        out.append(base_component_columns())
    if centroidal:
        out.append(ExtraColumns(CENTROIDAL_COLUMNS, centroidal_columns))
    return tuple(out)
