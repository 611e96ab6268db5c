"""Mimic joints: from the independent joints' series to every moving joint's, and generalised forces back.

A mimic joint follows its master, q_m = k·q_master + offset (chains already resolved by the model to
the independent joint at their end). Positions take the offset, velocities and accelerations not.
The generalised forces of all moving joints reduce onto the independent joints by virtual work:
δq_m = k·δq_master, so τ_master collects k·τ_m. Arrays: (T, dof) independent, (T, n) all moving joints.
"""

from __future__ import annotations

import numpy as np

from ..model import RobotModel


def expand_mimic(model: RobotModel, values: np.ndarray, *, derivative: bool = False) -> np.ndarray:
    """Independent-joint series (T, dof) to all moving joints (T, n): q_m = k·q_master + offset
    (``derivative=True`` for q̇, q̈: no offset)."""
    values = np.asarray(values, float)
    independent = model.independent
    if independent.size == model.n_joints:
        return values
    full = np.empty((values.shape[0], model.n_joints))
    full[:, independent] = values
    for m in np.flatnonzero(model.mimic_master >= 0):
        full[:, m] = model.mimic_multiplier[m] * full[:, model.mimic_master[m]]
        if not derivative:
            full[:, m] += model.mimic_offset[m]
    return full


def reduce_mimic(model: RobotModel, tau_full: np.ndarray) -> np.ndarray:
    """Generalised forces of all moving joints (T, n) to independent joints (T, dof):
    τ_master += k·τ_mimic (virtual work of q_m = k·q_master + offset)."""
    independent = model.independent
    if independent.size == model.n_joints:
        return tau_full
    tau = tau_full.copy()
    for m in np.flatnonzero(model.mimic_master >= 0):
        tau[:, model.mimic_master[m]] += model.mimic_multiplier[m] * tau_full[:, m]
    return tau[:, independent]
