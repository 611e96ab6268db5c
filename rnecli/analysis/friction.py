"""Friction identification: a streaming least-squares fit of per-joint viscous and Coulomb
friction (and an offset) to measured effort, and the fit as a ``--params`` TOML file.

Units: damping in N·m·s/rad (revolute) or N·s/m (prismatic), Coulomb friction and offset in N·m or N.
"""

from __future__ import annotations

import json
from typing import Sequence

import numpy as np

from ..dynamics import joint_friction
from ..errors import InputError
from ..model import RobotModel
from .report import FrictionFitResult


class FrictionFit:
    """Run observer fitting per-joint viscous and Coulomb friction (and an offset) by linear least
    squares, streaming: the 3×3 normal equations of each joint are summed chunk by chunk.

    Target: ``y = measured − τ_rigid``, where ``τ_rigid`` is the computed τ without the model's
    friction term; model ``y ≈ b·q̇ + c·sign(q̇) + o``. The fitted ``b``, ``c`` are then the total
    friction seen by the joint; the friction of mimic followers (which reaches the master as
    k²·b_m, |k|·c_m) is subtracted so that the printed coefficients are the joint's own, ready for
    ``--params``. A term is dropped (None, with a note) when the motion cannot identify it: no
    Coulomb term unless the joint moved both ways, nothing but the offset if it never moved.
    """

    def __init__(self, model: RobotModel, options, *, source: str | None = None):
        self.model = model
        self.options = options
        self.source = source
        n = model.dof
        self.gram = np.zeros((n, 3, 3))
        self.rhs = np.zeros((n, 3))
        self.yy = np.zeros(n)
        self.before = np.zeros(n)  # Σ (measured − τ)²
        self.positive = np.zeros(n, dtype=np.int64)
        self.negative = np.zeros(n, dtype=np.int64)
        self.samples = 0
        self.results: list[FrictionFitResult] | None = None

    def on_chunk(self, chunk) -> None:
        traj = chunk.trajectory
        if traj.effort is None:
            raise InputError(traj.source, "header", "--fit-friction needs measured effort: "
                             "expected 'effort/<joint>' columns for every joint")
        model = self.model
        tau = chunk.result.tau
        rigid = tau
        if self.options.friction:
            # The friction τ was computed with (smooth Coulomb too), so that what is left is rigid-body.
            rigid = tau - joint_friction(model, traj.velocity, self.options.coulomb_velocity)
        y = traj.effort - rigid
        qd = traj.velocity
        phi = np.stack([qd, np.sign(qd), np.ones_like(qd)], axis=2)  # (T, dof, 3)
        self.gram += np.einsum("tja,tjb->jab", phi, phi)
        self.rhs += np.einsum("tja,tj->ja", phi, y)
        self.yy += (y * y).sum(axis=0)
        residual = traj.effort - tau
        self.before += (residual * residual).sum(axis=0)
        self.positive += (qd > 0).sum(axis=0)
        self.negative += (qd < 0).sum(axis=0)
        self.samples += traj.n_samples

    def _followers(self, master_full_index):
        model = self.model
        idx = np.flatnonzero(model.mimic_master == master_full_index)
        k = model.mimic_multiplier[idx]
        return float((k * k * model.damping[idx]).sum()), float((np.abs(k) * model.friction[idx]).sum())

    def finish(self, summary=None) -> list[FrictionFitResult]:
        model = self.model
        results = []
        if self.samples == 0:
            raise InputError(self.source, None, "--fit-friction: no samples")
        for j, full in enumerate(model.independent):
            name = model.joint_names[full]
            moved = self.positive[j] + self.negative[j] > 0
            both = self.positive[j] > 0 and self.negative[j] > 0
            if both:
                terms, note = [0, 1, 2], None
            elif moved:
                terms, note = [0, 2], "Coulomb not identifiable: the joint moved in one direction only"
            else:
                terms, note = [2], "not identifiable: the joint did not move"
            if terms == [0, 1, 2] and not _well_posed(self.gram[j], terms):
                terms, note = [0, 2], "Coulomb not separable from viscous friction in this motion (too few speeds)"
            if terms == [0, 2] and not _well_posed(self.gram[j], terms):
                terms, note = [2], "not identifiable: the joint moved at one speed only"
            A = self.gram[j][np.ix_(terms, terms)]
            b = self.rhs[j][terms]
            x = np.linalg.solve(A, b)
            coef = dict(zip(terms, x))
            rss = self.yy[j] - 2.0 * float(x @ b) + float(x @ A @ x)
            follower_damping, follower_friction = self._followers(full)
            damping = coef.get(0)
            friction = coef.get(1)
            results.append(FrictionFitResult(
                name=name,
                damping=None if damping is None else float(damping - follower_damping),
                friction=None if friction is None else float(friction - follower_friction),
                offset=float(coef[2]), model_damping=float(model.damping[full]),
                model_friction=float(model.friction[full]),
                rms_before=float(np.sqrt(self.before[j] / self.samples)),
                rms_after=float(np.sqrt(max(rss, 0.0) / self.samples)), samples=self.samples, note=note))
        self.results = results
        return results

    def to_toml(self, *, robot: str | None = None, trajectory: str | None = None) -> str:
        """The fit as a ``--params`` TOML file ([joint.NAME] damping, friction; the offset, which is no
        model parameter, as a comment)."""
        if self.results is None:
            raise RuntimeError("FrictionFit.finish() first")
        return friction_toml(self.results, self.model, robot=robot, trajectory=trajectory)


def _well_posed(gram, terms, tolerance=1e-10) -> bool:
    """Whether the normal equations of ``terms`` determine them: the smallest eigenvalue of the
    scale-normalised Gram matrix (a correlation-like matrix, eigenvalues in [0, len(terms)]) is
    not lost in rounding."""
    A = gram[np.ix_(terms, terms)]
    d = np.sqrt(np.diag(A))
    if np.any(d == 0):
        return False
    return bool(np.linalg.eigvalsh(A / np.outer(d, d))[0] > tolerance)


def friction_toml(results: Sequence[FrictionFitResult], model: RobotModel, *, robot=None, trajectory=None) -> str:
    lines = ["# Joint friction fitted by `rnecli torques --fit-friction` (linear least squares):",
             "#   measured effort − rigid-body τ = damping·q̇ + friction·sign(q̇) + offset",
             f"# robot: {robot or model.source or model.name}; trajectory: {trajectory or '?'}; "
             f"{results[0].samples if results else 0} samples",
             "# Feed it back with --params (merge these [joint.*] tables into an existing params file).", ""]
    for r in results:
        unit_b, unit_c = ("N·s/m", "N") if model.joint_kinds[model.joint_index(r.name)] == "prismatic" \
            else ("N·m·s/rad", "N·m")
        lines.append(f"[joint.{_toml_key(r.name)}]")
        if r.damping is not None:
            lines.append(f"damping = {r.damping!r}  # {unit_b}; model had {r.model_damping!r}")
        if r.friction is not None:
            lines.append(f"friction = {r.friction!r}  # {unit_c}; model had {r.model_friction!r}")
        lines.append(f"# offset = {r.offset!r} {unit_c} (not a model parameter: a sensor bias or an unmodelled "
                     f"constant load)")
        lines.append(f"# RMS residual {r.rms_before:.6g} {unit_c} with the model's friction, "
                     f"{r.rms_after:.6g} {unit_c} with the fit")
        if r.note:
            lines.append(f"# {r.note}")
        lines.extend(f"# warning: {w}" for w in fit_warnings([r]))
        lines.append("")
    return "\n".join(lines)


def fit_warnings(results: Sequence[FrictionFitResult]) -> list[str]:
    """A fitted damping or Coulomb friction below 0: not physical (it would add energy), usually a
    sign of unmodelled effects or a measured effort of the other sign convention; one line each.
    The value is still written (it is what the data say), and a model loaded with it warns too."""
    out = []
    for r in results:
        for what, value in (("damping", r.damping), ("friction", r.friction)):
            if value is not None and value < 0:
                out.append(f"joint '{r.name}': the fitted {what} is negative ({value:.6g}): not physical; check the "
                           "measured effort's sign and what the model leaves out")
    return out


def _toml_key(name: str) -> str:
    import re
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else json.dumps(name)
