"""Parameter identification from logs with measured effort: τ_measured = Y(q, q̇, q̈) θ + armature·q̈.

θ holds, per moving body, the ten standard inertial parameters (R.1) (mass, first moment m·c and
inertia about the body origin, body frame = the child link frame of its joint, fixed links merged in)
and, per moving joint, viscous damping b (N·m·s/rad or N·s/m) and Coulomb friction c (N·m or N),
with optionally a constant offset per independent joint (N·m or N; not a model parameter). The
regressor Y is :func:`rnecli.dynamics.regressor`; armature is known (the robot file's) and subtracted.

The steps, all on the normal equations, so memory does not grow with the logs:

1. Streaming: per independent joint j, G_j = Σ Y_jᵀ Y_j, b_j = Σ Y_jᵀ y_j, Σ y_j² over every chunk of
   every log (y = measured − known part); the residual of the robot file's model is summed alongside.
2. Weights: each joint's noise σ_j from the residual of an unweighted fit; then G = Σ G_j / σ_j².
3. Base parameters: the numerical rank of the column-scaled G (eigenvalues), and which standard
   parameters carry the independent directions (QR with column pivoting of G's square root); the others
   are linear combinations of them: β = θ_B + K θ_D.
4. Least squares on β (the fit; its covariance G_BB⁻¹ gives each base parameter's standard deviation).
5. Physically consistent standard parameters: minimise the same weighted residual (plus a tiny pull
   towards the robot file's values, which fixes the directions the data cannot see) over bodies whose
   pseudo-inertia J = [[½ tr(I_o) 1 − I_o, h], [hᵀ, m]] is positive definite, so every body has m > 0,
   a positive definite inertia satisfying the triangle inequality; friction is kept ≥ 0. A convex
   problem, solved by the barrier method (Newton's method, numpy only).

Rank-deficient data (a joint that never moves, a log too short) is an :class:`InputError` naming
what the logs cannot identify, never a silent wrong answer.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import numpy as np

from . import defaults
from .dynamics import parameter_names, regressor
from .dynamics.regressor import inertial_from_parameters, known_torque, model_parameters, regressor_rows
from .errors import InputError
from .model import RobotModel

#: samples per regressor evaluation: Y is (T, dof, P) floats, so this bounds the working memory
REGRESSOR_BLOCK = 4096
#: q̈ noise, relative to q̈'s RMS, above which the result is called doubtful
ACCELERATION_NOISE_WARNING = 0.05


@dataclass(frozen=True)
class IdentifyOptions:
    """What is identified. ``friction``: viscous and Coulomb friction of every moving joint
    (else they are held at the robot file's values, or absent with ``model_friction=False``);
    ``inertia``: inertial parameters of the moving bodies; ``fix``: links whose bodies are held at
    the file's values; ``only``: identify the bodies of these links alone (friction held too);
    ``offsets``: fit a constant offset per joint; ``prior_weight``: the pull towards the file's
    values, relative to the data (small: it only decides what the data cannot)."""

    friction: bool = True
    inertia: bool = True
    model_friction: bool = True
    fix: tuple[str, ...] = ()
    only: tuple[str, ...] = ()
    offsets: bool = False
    prior_weight: float = defaults.IDENTIFY_PRIOR_WEIGHT
    rank_tolerance: float = defaults.IDENTIFY_RANK_TOLERANCE
    poorly_excited: float = defaults.IDENTIFY_POORLY_EXCITED


class NormalEquations:
    """Per-joint normal equations of y ≈ Y_free θ_free, summed chunk by chunk; also the sum of squares of
    the robot file's residual (measured − model τ) and each joint's range of motion."""

    def __init__(self, dof: int, n_free: int):
        self.G = np.zeros((dof, n_free, n_free))
        self.b = np.zeros((dof, n_free))
        self.yy = np.zeros(dof)
        self.before = np.zeros(dof)
        self.samples = 0
        self.qd_abs_max = np.zeros(dof)
        self.q_min = np.full(dof, np.inf)
        self.q_max = np.full(dof, -np.inf)
        self.qdd_squares = np.zeros(dof)  # Σ q̈²
        self.qdd_steps = np.zeros(dof)  # Σ (Δq̈)² between consecutive samples: white noise's 2σ², a smooth q̈'s ~0
        self.steps = 0

    def add_gram(self, j: int, positions: np.ndarray, gram: np.ndarray) -> None:
        """Joint j's block products: ``gram`` = Z Zᵀ of Z = (its columns of Y at ``positions`` among the free
        parameters, then y_j), summed over samples."""
        k = positions.size
        self.G[j][np.ix_(positions, positions)] += gram[:k, :k]
        self.b[j][positions] += gram[:k, k]
        self.yy[j] += gram[k, k]

    def add_samples(self, q: np.ndarray, qd: np.ndarray) -> None:
        """The range of motion of a block of samples."""
        self.samples += q.shape[0]
        self.qd_abs_max = np.maximum(self.qd_abs_max, np.abs(qd).max(axis=0))
        self.q_min = np.minimum(self.q_min, q.min(axis=0))
        self.q_max = np.maximum(self.q_max, q.max(axis=0))

    def add_acceleration(self, qdd: np.ndarray) -> None:
        self.qdd_squares += (qdd * qdd).sum(axis=0)
        step = np.diff(qdd, axis=0)
        self.qdd_steps += (step * step).sum(axis=0)
        self.steps += step.shape[0]

    def acceleration_noise(self) -> np.ndarray:
        """(dof,) the noise of q̈ relative to its RMS, estimated from sample-to-sample changes."""
        if self.steps == 0:
            return np.zeros_like(self.qdd_steps)
        noise = np.sqrt(self.qdd_steps / (2.0 * self.steps))
        rms = np.sqrt(self.qdd_squares / max(self.samples, 1))
        return np.where(rms > 0, noise / np.where(rms > 0, rms, 1.0), 0.0)

    def rss(self, theta: np.ndarray) -> np.ndarray:
        """(dof,) Σ (y − Y θ)² per joint, from the normal equations."""
        Gt = np.einsum("jab,b->ja", self.G, theta)
        return np.maximum(self.yy - 2.0 * self.b @ theta + Gt @ theta, 0.0)


@dataclass
class Layout:
    """Which standard parameters are identified (``free``) and which are known (``fixed``)."""

    names: tuple[str, ...]
    theta_prior: np.ndarray  # (P,) the robot file's values; offsets 0
    free: np.ndarray  # (P,) bool
    bodies: tuple[int, ...]  # free bodies (each with its ten parameters free)
    friction_columns: np.ndarray  # indices of free friction parameters
    n_std: int  # columns of the regressor (10 n + 2 n with friction); offsets follow

    @property
    def free_index(self) -> np.ndarray:
        return np.flatnonzero(self.free)


def parameter_layout(model: RobotModel, options: IdentifyOptions, source: str | None) -> Layout:
    """Free and fixed parameters from ``options`` (unknown or base-fixed links are bad input)."""
    n, dof = model.n_joints, model.dof
    with_friction = options.model_friction
    names = list(parameter_names(model, with_friction))
    theta = model_parameters(model, with_friction)
    n_std = theta.size
    if options.offsets:
        names += [f"{name}.offset" for name in model.independent_names]
        theta = np.concatenate([theta, np.zeros(dof)])
    free = np.zeros(theta.size, dtype=bool)

    def body_of(link: str, flag: str) -> int:
        if link not in model.frames:
            raise InputError(source, f"{flag} {link}", f"no such link in the robot (links: {', '.join(model.frames)})")
        body = model.frames[link].body
        if body < 0:
            raise InputError(source, f"{flag} {link}", "the link is fixed to the base: it moves with no joint, so "
                             "nothing of it can be identified")
        return body

    fixed = {body_of(link, "--fix") for link in options.fix}
    if options.only:
        bodies = sorted({body_of(link, "--only") for link in options.only} - fixed)
    elif options.inertia:
        bodies = [b for b in range(n) if b not in fixed]
    else:
        bodies = []
    for b in bodies:
        free[10 * b:10 * b + 10] = True
    friction_columns = np.arange(10 * n, 12 * n) if (with_friction and options.friction and not options.only) \
        else np.array([], dtype=int)
    free[friction_columns] = True
    if options.offsets:
        free[n_std:] = True
    if not free.any():
        raise InputError(source, "options", "nothing to identify (every body is fixed and friction is off)")
    return Layout(tuple(names), theta, free, tuple(bodies), friction_columns, n_std)


@dataclass
class BaseParameters:
    """The identifiable combinations: ``independent`` standard parameters (indices into the free ones)
    with ``K`` such that β = θ_B + K θ_D (``dependent``)."""

    independent: np.ndarray
    dependent: np.ndarray
    K: np.ndarray
    rank: int

    def describe(self, free_names: Sequence[str], terms: int = 4) -> list[str]:
        out = []
        for k, i in enumerate(self.independent):
            parts = [free_names[i]]
            row = self.K[k]
            order = np.argsort(-np.abs(row))
            shown = [d for d in order[:terms] if abs(row[d]) > 1e-9 * max(1.0, np.abs(row).max())]
            for d in shown:
                parts.append(f"{'+' if row[d] > 0 else '−'} {abs(row[d]):.4g}·{free_names[self.dependent[d]]}")
            more = int((np.abs(row) > 1e-9).sum()) - len(shown)
            out.append(" ".join(parts) + (f" + … ({more} more)" if more > 0 else ""))
        return out


def base_parameters(G: np.ndarray, tolerance: float) -> BaseParameters:
    """Base parameters of the normal matrix ``G`` (free × free): numerical rank from the eigenvalues of the
    column-scaled G (relative ``tolerance``), independent columns by QR with column pivoting of its
    square root, and K = R₁₁⁻¹ R₁₂ (unscaled)."""
    import scipy.linalg

    d = np.sqrt(np.diag(G))
    # a column of rounding noise (a structurally zero coefficient whose terms cancel to ~1e-16 of their
    # size) must not pass for a direction once scaled to unit norm: dead below 1e-12 of the largest
    live = d > 1e-12 * max(d.max(initial=0.0), 1e-300)
    d = np.where(live, d, 0.0)
    scale = np.where(live, d, 1.0)
    Gn = G / np.outer(scale, scale)
    s, V = np.linalg.eigh(Gn)
    s_max = max(s.max(), 1e-300)
    keep = s > tolerance * s_max
    rank = int(keep.sum())
    R = np.sqrt(s[keep])[:, None] * V[:, keep].T  # Gn = Rᵀ R
    _, r, pivots = scipy.linalg.qr(R, pivoting=True, mode="economic")
    independent = pivots[:rank]
    dependent = pivots[rank:]
    Kn = scipy.linalg.solve_triangular(r[:rank, :rank], r[:rank, rank:]) if dependent.size else np.zeros((rank, 0))
    K = Kn / scale[independent][:, None] * scale[dependent][None, :]
    order = np.argsort(independent)
    return BaseParameters(independent[order], dependent, K[order], rank)


@dataclass
class JointFit:
    name: str
    rms_before: float
    rms_after: float
    noise: float
    validate_rms_before: float | None = None
    validate_rms_after: float | None = None


@dataclass
class IdentificationResult:
    """The identified model and the report's figures."""

    model: RobotModel  # the robot with the identified parameters
    theta: np.ndarray  # (P,) all parameters, identified and fixed, in ``names`` order
    names: tuple[str, ...]
    free: np.ndarray
    bodies: tuple[int, ...]
    friction_columns: np.ndarray
    base: list[str]  # each base parameter as a combination of standard ones
    base_values: np.ndarray
    base_rel_std: np.ndarray
    poorly_excited: list[str]
    condition_number: float
    structural_rank: int
    joints: list[JointFit]
    samples: int
    validate_samples: int
    offsets: np.ndarray | None
    logs: tuple[str, ...] = ()
    validate: tuple[str, ...] = ()
    warnings: list[str] = field(default_factory=list)

    def report_dict(self) -> dict:
        def num(x):
            return None if x is None or not math.isfinite(x) else float(x)
        return {
            "schema": "rnecli.identify/1", "logs": list(self.logs), "validate": list(self.validate),
            "samples": self.samples, "validate_samples": self.validate_samples,
            "identified_parameters": int(self.free.sum()), "base_parameters": len(self.base),
            "structural_base_parameters": self.structural_rank,
            "condition_number": num(self.condition_number),
            "base": [{"combination": c, "value": float(v), "relative_std": num(s)}
                     for c, v, s in zip(self.base, self.base_values, self.base_rel_std)],
            "poorly_excited": self.poorly_excited,
            "joints": [{"name": j.name, "noise": num(j.noise), "rms_before": num(j.rms_before),
                        "rms_after": num(j.rms_after), "validate_rms_before": num(j.validate_rms_before),
                        "validate_rms_after": num(j.validate_rms_after)} for j in self.joints],
            "bodies": [{"link": self.model.link_names[b], "mass": float(self.model.mass[b]),
                        "com": self.model.com[b].tolist(), "inertia": _six(self.model.inertia[b])}
                       for b in self.bodies],
            "offsets": None if self.offsets is None else dict(zip(self.model.independent_names,
                                                                  map(float, self.offsets))),
            "warnings": self.warnings,
        }

    def to_json(self) -> str:
        return json.dumps(self.report_dict(), indent=2)


def _six(inertia: np.ndarray) -> list[float]:
    """ixx ixy ixz iyy iyz izz."""
    return [float(inertia[0, 0]), float(inertia[0, 1]), float(inertia[0, 2]), float(inertia[1, 1]),
            float(inertia[1, 2]), float(inertia[2, 2])]


# ----- streaming accumulation ---------------------------------------------------------------------


def accumulate(model: RobotModel, layout: Layout, chunks: Iterable, options, *, source: str | None = None,
               progress: Callable[[int], None] | None = None) -> NormalEquations:
    """Normal equations over the chunks of one or more logs: trajectories with measured effort and complete
    derivatives (or :func:`rnecli.pipeline.torque_chunks` results). ``options``: the run's TorqueOptions
    (gravity, constant loads)."""
    acc = NormalEquations(model.dof, layout.free_index.size)
    from threadpoolctl import threadpool_limits

    # The products here are (P × 4096)(4096 × P) with P ~ 100: too small for BLAS threads, which
    # spin and, on a loaded machine, make each product tens of times slower.
    with threadpool_limits(limits=1, user_api="blas"):
        _accumulate(model, layout, chunks, options, acc, source, progress)
    if acc.samples == 0:
        raise InputError(source, None, "no samples")
    # The robot file's residual Σ (measured − its torques)² from the same sums: Y θ_file + armature·q̈ (+ the
    # known loads) is its inverse dynamics (tests/test_regressor.py), so no second dynamics pass is needed.
    acc.before = acc.rss(layout.theta_prior[layout.free_index])
    return acc


def _accumulate(model, layout, chunks, options, acc, source, progress) -> None:
    dof, n, free = model.dof, model.n_joints, layout.free_index
    friction = layout.n_std > 10 * n
    nonzero = structural_pattern(model, layout, options.gravity)
    position = np.full(layout.theta_prior.size, -1)
    position[free] = np.arange(free.size)
    prior = layout.theta_prior
    # Per joint: its structurally non-zero free columns of Y (a joint sees only the bodies of its subtree,
    # so its products are much smaller than P × P), whether it has an offset, and its fixed columns.
    rows = []
    for j in range(dof):
        columns = np.flatnonzero(nonzero[j] & layout.free)
        standard = columns[columns < layout.n_std]
        held = np.flatnonzero(nonzero[j, :layout.n_std] & ~layout.free[:layout.n_std])
        rows.append((standard, bool((columns >= layout.n_std).any()), position[columns], held, prior[held]))
    sums = [np.zeros((r[2].size + 1, r[2].size + 1)) for r in rows]
    buffer = np.zeros((n, layout.n_std, REGRESSOR_BLOCK))  # zeros stay zeros: see regressor_rows_full
    for chunk in chunks:
        traj = getattr(chunk, "trajectory", chunk)  # a Trajectory, or a TorqueChunk's
        if traj.effort is None or not np.all(np.isfinite(traj.effort)):
            raise InputError(traj.source or source, "header", "identification needs measured effort: expected "
                             "'effort/<joint>' columns (MCAP: JointState effort) for every joint")
        acc.add_acceleration(traj.acceleration)
        loads = [(w.link, np.broadcast_to(w.force, (traj.n_samples, 3)), np.broadcast_to(w.moment, (traj.n_samples, 3)))
                 for w in options.external_wrenches]
        loads += [(link, values[:, :3], values[:, 3:]) for link, values in traj.loads.items()]
        for start in range(0, traj.n_samples, REGRESSOR_BLOCK):
            stop = min(start + REGRESSOR_BLOCK, traj.n_samples)
            T = stop - start
            q, qd, qdd = (a[start:stop] for a in (traj.position, traj.velocity, traj.acceleration))
            Y = regressor_rows(model, q, qd, qdd, gravity=options.gravity, friction=friction,
                               out=buffer[:, :, :T])  # (dof, P, T)
            y = traj.effort[start:stop] - known_torque(model, qdd)
            if loads:  # known loads, constant (--wrench) or logged: their joint torques are not in Y
                y = y - load_torque(model, q, loads, start, stop, options.gravity)
            y = y.T  # (dof, T)
            for j, (standard, offset, _, held, theta_held) in enumerate(rows):
                # Z = (Y_j's columns; 1 for the offset; y_j), and one BLAS product Z Zᵀ gives this block's
                # Σ Y_jᵀY_j, Σ Y_jᵀ y_j and Σ y_j² at once (numpy's A @ A.T is a symmetric rank-k update)
                Z = np.empty((standard.size + offset + 1, T))
                Yj = Y[j]
                Z[:standard.size] = Yj[standard]
                if offset:
                    Z[standard.size] = 1.0
                Z[-1] = y[j] - theta_held @ Yj[held] if held.size else y[j]
                sums[j] += Z @ Z.T
            acc.add_samples(q, qd)
        if progress is not None:
            progress(traj.n_samples)
    for j, r in enumerate(rows):
        acc.add_gram(j, r[2], sums[j])


def load_torque(model: RobotModel, q: np.ndarray, loads, start: int, stop: int, gravity) -> np.ndarray:
    """(T, dof) the joint torques of external loads alone at q: (link, force (N, 3), moment (N, 3)) each,
    samples ``start:stop``. The recursion is linear, so this is the inverse dynamics at rest, without
    gravity or friction, under the loads (the same sign convention as every rnecli load)."""
    from .dynamics import ExternalWrench, inverse_dynamics

    zero = np.zeros_like(q)
    wrenches = [ExternalWrench(link, force[start:stop], moment[start:stop]) for link, force, moment in loads]
    return inverse_dynamics(model, q, zero, zero, gravity=(0.0, 0.0, 0.0), external_wrenches=wrenches,
                            friction=False).tau


def _generic_regressor(model: RobotModel, layout: Layout, gravity, seed: int = 0) -> np.ndarray:
    """Y (T, dof, P) at random, generic states (positions within the limits)."""
    rng = np.random.default_rng(seed)
    free = layout.free_index
    dof = model.dof
    T = max(256, 8 * free.size // max(dof, 1))
    lower = np.where(np.isfinite(model.lower[model.independent]), model.lower[model.independent], -np.pi)
    upper = np.where(np.isfinite(model.upper[model.independent]), model.upper[model.independent], np.pi)
    q = rng.uniform(lower, upper, size=(T, dof))
    qd, qdd = rng.normal(size=(T, dof)), rng.normal(size=(T, dof))
    Y = regressor(model, q, qd, qdd, gravity=gravity, friction=layout.n_std > 10 * model.n_joints)
    if layout.theta_prior.size > layout.n_std:
        Y = np.concatenate([Y, np.broadcast_to(np.eye(dof), (T, dof, dof))], axis=2)
    return Y


def structural_pattern(model: RobotModel, layout: Layout, gravity) -> np.ndarray:
    """(dof, P) bool: the columns of each joint's row of Y that are not identically zero (nor rounding noise:
    a coefficient whose terms cancel exactly in the algebra leaves ~1e-16 of their size)."""
    Y = np.abs(_generic_regressor(model, layout, gravity))
    return np.any(Y > 1e-12 * max(float(Y.max()), 1e-300), axis=0)


def structural_rank(model: RobotModel, layout: Layout, gravity, tolerance: float, seed: int = 0) -> int:
    """How many base parameters the model has at all: the rank on random, generic states."""
    free = layout.free_index
    Yf = _generic_regressor(model, layout, gravity, seed)[:, :, free].reshape(-1, free.size)
    return base_parameters(Yf.T @ Yf, tolerance).rank


# ----- estimation --------------------------------------------------------------------------------


def condition_number(G: np.ndarray) -> float:
    """Condition number of the regressor whose normal matrix is ``G``, its columns scaled to unit norm
    (so that it does not depend on units: kg against kg·m²): sqrt(λ_max / λ_min) of the scaled G."""
    d = np.sqrt(np.diag(G))
    if np.any(d == 0):
        return math.inf
    eig = np.linalg.eigvalsh(G / np.outer(d, d))
    return float(np.sqrt(eig.max() / eig.min())) if eig.min() > 0 else math.inf


def _weighted(acc: NormalEquations, weights: np.ndarray):
    return np.einsum("j,jab->ab", weights, acc.G), np.einsum("j,ja->a", weights, acc.b)


def _solve_base(G, b, base: BaseParameters) -> np.ndarray:
    """Least squares with θ_D = 0: the free θ whose θ_B are the base parameters' values."""
    theta = np.zeros(G.shape[0])
    B = base.independent
    theta[B] = np.linalg.solve(G[np.ix_(B, B)], b[B])
    return theta


def _pseudo_inertia_basis() -> np.ndarray:
    """(10, 4, 4): E_k = ∂J/∂θ_k, the pseudo-inertia J = [[½ tr(I_o) 1 − I_o, h], [hᵀ, m]] (R.7) being linear
    in a body's parameters θ_b (R.1)."""
    E = np.zeros((10, 4, 4))
    E[0, 3, 3] = 1.0
    for k in range(3):
        E[1 + k, k, 3] = E[1 + k, 3, k] = 1.0
    for k, (i, j) in enumerate(((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))):
        if i == j:
            E[4 + k, :3, :3] += 0.5 * np.eye(3)
            E[4 + k, i, i] -= 1.0
        else:
            E[4 + k, i, j] = E[4 + k, j, i] = -1.0
    return E


_PSEUDO_INERTIA = _pseudo_inertia_basis()


def _pseudo_inertia(theta10: np.ndarray) -> np.ndarray:
    """J (…, 4, 4) (R.7) of (…, 10) parameters."""
    return np.einsum("...k,kij->...ij", theta10, _PSEUDO_INERTIA)


def _from_pseudo_inertia(J: np.ndarray) -> np.ndarray:
    """(…, 10) parameters (R.1) of pseudo-inertias J (…, 4, 4): m = J₃₃, h = J_{:3,3}, I_o = tr(Σ) 1 − Σ."""
    sigma = J[..., :3, :3]
    io = np.trace(sigma, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - sigma
    return np.stack([J[..., 3, 3], J[..., 0, 3], J[..., 1, 3], J[..., 2, 3], io[..., 0, 0], io[..., 0, 1],
                     io[..., 1, 1], io[..., 0, 2], io[..., 1, 2], io[..., 2, 2]], axis=-1)


def _is_consistent(theta10: np.ndarray, margin: float = 1e-9) -> bool:
    """The pseudo-inertia is positive definite (mass > 0, inertia positive definite, triangle inequality)."""
    s = np.linalg.eigvalsh(_pseudo_inertia(theta10))
    return bool(s.min() > margin * max(s.max(), 1e-300))


#: duality gap of the consistent fit at which it stops, in units of the weighted χ² (so a noise σ² of one
#: sample): the cost is then within that of the constrained optimum, far below anything the noise moves
CONSISTENT_GAP = 1e-6


def consistent_parameters(G, b, prior, layout: Layout, prior_weight: float) -> np.ndarray:
    """Free θ minimising θᵀGθ − 2bᵀθ + w Σ D_k² (θ_k − prior_k)² (R.8) with every free body physically
    consistent, J_b(θ) ≻ 0 (R.7), and friction ≥ 0.

    The problem is convex (a quadratic over linear matrix inequalities), so it is solved as such: by the
    barrier method (R.10) — Newton's method on t·F(θ) − Σ_b log det J_b(θ) − Σ log θ_friction for t growing
    tenfold until the duality gap (4 per body + 1 per friction parameter) / t is below
    :data:`CONSISTENT_GAP`. Every iterate is strictly consistent; it converges to the optimum also when
    that lies on the boundary (a body at the triangle inequality), where a log-Cholesky parameterisation
    only creeps towards it."""
    free = layout.free_index
    position = {int(k): i for i, k in enumerate(free)}
    bodies = np.array([[position[10 * bb + k] for k in range(10)] for bb in layout.bodies], dtype=int).reshape(-1, 10)
    positive = np.array([position[int(k)] for k in layout.friction_columns if int(k) in position], dtype=int)
    diag = np.diag(G)
    D2 = (diag + 1e-3 * max(diag.mean(), 1e-300)) * prior_weight
    H = G + np.diag(D2)  # F(θ) = ½ θᵀHθ − gᵀθ is (R.8) halved, up to a constant
    g = b + D2 * prior
    scale = np.sqrt(np.diag(H))  # Newton steps solved on the unit-diagonal H: it spans many decades
    Hs = H / np.outer(scale, scale)

    def solve(matrix, vector):
        return np.linalg.solve(matrix / np.outer(scale, scale), vector / scale) / scale

    # The unconstrained minimum (the data's fit, the ill-determined directions pulled to the prior): the
    # answer itself when it is consistent.
    theta0 = np.linalg.solve(Hs, g / scale) / scale
    if all(_is_consistent(theta0[sl]) for sl in bodies) and not np.any(theta0[positive] < 0):
        return theta0
    # A strictly consistent start: the prior, each body's J moved inside the cone if it is not (a link
    # without mass in the file), friction at least one standard unit 1/√H_kk above zero.
    theta = prior.copy()
    if bodies.size:
        s, V = np.linalg.eigh(_pseudo_inertia(theta[bodies]))
        floor = np.maximum(s.max(axis=1, keepdims=True), 1e-3) * 1e-6
        J = (V * np.maximum(s, floor)[:, None, :]) @ V.transpose(0, 2, 1)
        theta[bodies] = _from_pseudo_inertia(J)
    theta[positive] = np.maximum(theta[positive], 1.0 / scale[positive])
    barriers = 4 * len(bodies) + positive.size

    def objective(x):
        return 0.5 * x @ H @ x - g @ x

    def feasible(x) -> bool:
        if positive.size and np.any(x[positive] <= 0):
            return False
        return not bodies.size or bool(np.all(np.linalg.eigvalsh(_pseudo_inertia(x[bodies]))[:, 0] > 0))

    def log_det(x) -> float:
        value = float(np.log(x[positive]).sum()) if positive.size else 0.0
        if bodies.size:
            value += float(np.linalg.slogdet(_pseudo_inertia(x[bodies]))[1].sum())
        return value

    gap0 = objective(theta) - objective(theta0)
    t = barriers / max(gap0, CONSISTENT_GAP)
    for _ in range(60):  # outer: t × 10 each time, from gap0 to CONSISTENT_GAP is at most ~20 of them
        for _ in range(100):  # Newton's method on t F − log det (self-concordant: a few steps each)
            residual = H @ theta - g
            gradient = t * residual
            hessian = t * H
            if bodies.size:
                M = np.linalg.inv(_pseudo_inertia(theta[bodies]))[:, None] @ _PSEUDO_INERTIA[None]  # (nb, 10, 4, 4)
                gradient[bodies] -= np.trace(M, axis1=2, axis2=3)
                block = np.einsum("bkij,blji->bkl", M, M)
                hessian[bodies[:, :, None], bodies[:, None, :]] += block
            if positive.size:
                gradient[positive] -= 1.0 / theta[positive]
                hessian[positive, positive] += 1.0 / theta[positive] ** 2
            step = -solve(hessian, gradient)
            decrement = -float(gradient @ step)
            if not decrement > 1e-10:
                break
            # backtracking (Armijo), the change of t F − log det computed as a difference, not from two
            # large values: t (s Δᵀr + ½ s² ΔᵀHΔ) − (log det(θ + sΔ) − log det θ)
            along, curvature, here = float(step @ residual), float(step @ H @ step), log_det(theta)
            length = 1.0
            while length > 1e-12:
                trial = theta + length * step
                if feasible(trial):
                    change = t * (length * along + 0.5 * length**2 * curvature) - (log_det(trial) - here)
                    if change <= -0.25 * length * decrement:
                        break
                length *= 0.5
            else:
                break  # no progress possible at this t: rounding
            theta = trial
            if decrement < 1e-8:
                break
        if barriers / t <= CONSISTENT_GAP:
            break
        t *= 10.0
    return theta


def identify(model: RobotModel, fit: NormalEquations, layout: Layout, options: IdentifyOptions, gravity, *,
             validate: NormalEquations | None = None, source: str | None = None,
             logs: Sequence[str] = (), validate_logs: Sequence[str] = ()) -> IdentificationResult:
    """Weighted least squares on the base parameters, then the physically consistent standard ones."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # small dense problems: BLAS threads only spin
        return _identify(model, fit, layout, options, gravity, validate=validate, source=source, logs=logs,
                         validate_logs=validate_logs)


def _identify(model, fit, layout, options, gravity, *, validate, source, logs, validate_logs) -> IdentificationResult:
    free = layout.free_index
    free_names = [layout.names[k] for k in free]
    dof = model.dof
    names = model.independent_names
    prior = layout.theta_prior[free]
    N = fit.samples
    # 1. unweighted fit, for each joint's noise
    G, b = _weighted(fit, np.ones(dof))
    base = base_parameters(G, options.rank_tolerance)
    expected = structural_rank(model, layout, gravity, options.rank_tolerance)
    if base.rank < expected:
        raise InputError(source, "logs", _rank_message(model, fit, base, expected, free_names, G, options))
    theta = _solve_base(G, b, base)
    noise = np.sqrt(fit.rss(theta) / max(N - base.rank / dof, 1.0))
    warnings = []
    floor = 1e-9 * max(float(np.sqrt(fit.yy / N).max()), 1e-300)
    if np.any(noise <= floor):
        warnings.append("some joints fit exactly (no noise): weights taken equal for them")
    weights = 1.0 / np.maximum(noise, floor) ** 2
    doubtful = fit.acceleration_noise()
    noisy = [f"'{name}' {100 * r:.0f} %" for name, r in zip(names, doubtful) if r > ACCELERATION_NOISE_WARNING]
    if noisy:
        warnings.append("q̈ is noisy (estimated noise relative to its RMS: " + ", ".join(noisy) + "): the inertial "
                        "parameters may be biased; log accelerations, or derive with --derive savgol and a wider "
                        "--window")
    # 2. weighted by each joint's noise (iterated once more with the weighted fit's residual)
    for _ in range(2):
        G, b = _weighted(fit, weights)
        base = base_parameters(G, options.rank_tolerance)
        theta = _solve_base(G, b, base)
        noise = np.sqrt(fit.rss(theta) / max(N - base.rank / dof, 1.0))
        weights = 1.0 / np.maximum(noise, floor) ** 2
    G, b = _weighted(fit, weights)
    B = base.independent
    GBB = G[np.ix_(B, B)]
    covariance = np.linalg.inv(GBB)
    beta = theta[B]
    std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(beta != 0, std / np.abs(beta), np.inf)
    described = base.describe(free_names)
    poorly = [d for d, r in zip(described, rel) if not r <= options.poorly_excited]
    condition = condition_number(GBB)
    # 3. physically consistent standard parameters
    theta_free = consistent_parameters(G, b, prior, layout, options.prior_weight)
    theta_all = layout.theta_prior.copy()
    theta_all[free] = theta_free
    identified = apply_parameters(model, theta_all, layout)
    joints = []
    after = fit.rss(theta_free)
    for j, name in enumerate(names):
        jf = JointFit(name, float(np.sqrt(fit.before[j] / N)), float(np.sqrt(after[j] / N)), float(noise[j]))
        if validate is not None and validate.samples:
            Nv = validate.samples
            jf.validate_rms_before = float(np.sqrt(validate.before[j] / Nv))
            jf.validate_rms_after = float(np.sqrt(validate.rss(theta_free)[j] / Nv))
        joints.append(jf)
    offsets = theta_all[layout.n_std:] if theta_all.size > layout.n_std else None
    return IdentificationResult(
        model=identified, theta=theta_all, names=layout.names, free=layout.free, bodies=layout.bodies,
        friction_columns=layout.friction_columns, base=described, base_values=beta, base_rel_std=rel,
        poorly_excited=poorly, condition_number=condition, structural_rank=expected, joints=joints,
        samples=N, validate_samples=0 if validate is None else validate.samples, offsets=offsets,
        logs=tuple(logs), validate=tuple(validate_logs), warnings=warnings)


def _rank_message(model, fit, base, expected, free_names, G, options) -> str:
    """What the logs cannot identify: the joints that never moved, and the parameters in the lost directions."""
    still = [name for j, name in enumerate(model.independent_names)
             if fit.qd_abs_max[j] == 0.0 or fit.q_max[j] - fit.q_min[j] <= 1e-9 * max(1.0, abs(fit.q_max[j]))]
    d = np.sqrt(np.diag(G))
    scale = np.where(d > 0, d, 1.0)
    s, V = np.linalg.eigh(G / np.outer(scale, scale))
    null = V[:, s <= options.rank_tolerance * max(s.max(), 1e-300)]
    weight = (null * null).sum(axis=1)
    zero = [free_names[k] for k in np.flatnonzero(d == 0)]
    suspects = zero or [free_names[k] for k in np.argsort(-weight)[:8] if weight[k] > 0.5]
    parts = [f"rank-deficient data: the logs determine {base.rank} of the model's {expected} base parameters"]
    if still:
        parts.append(f"joint(s) {', '.join(repr(n) for n in still)} never move")
    if suspects:
        parts.append(f"not identifiable: {', '.join(suspects[:12])}{' …' if len(suspects) > 12 else ''}")
    parts.append("add motion that excites them (see rnecli excite), or hold them with --fix LINK / --only LINK / "
                 "--no-inertia")
    return "; ".join(parts)


# ----- the identified model and its TOML ----------------------------------------------------------


def apply_parameters(model: RobotModel, theta: np.ndarray, layout: Layout) -> RobotModel:
    """``model`` with every free body's and joint's parameters from ``theta`` (merged bodies as a whole)."""
    n = model.n_joints
    mass, com, inertia = model.mass.copy(), model.com.copy(), model.inertia.copy()
    for body in layout.bodies:
        m, c, ic = inertial_from_parameters(theta[10 * body:10 * body + 10])
        mass[body], com[body], inertia[body] = m, c, 0.5 * (ic + ic.T)
    changes = {"mass": mass, "com": com, "inertia": inertia}
    if layout.friction_columns.size:
        changes["damping"] = theta[10 * n:11 * n].copy()
        changes["friction"] = theta[11 * n:12 * n].copy()
    return model.replace(**changes)


def _key(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else json.dumps(name)


def params_toml(result: IdentificationResult, *, robot: str | None = None) -> str:
    """The identified parameters as a ``--params`` file: ``[link.X] merged = true`` per identified body (the
    whole body of link X, fixed links included, in X's frame), ``[joint.J]`` damping and friction."""
    model = result.model
    lines = ["# Parameters identified by `rnecli identify` (weighted least squares, physically consistent).",
             f"# robot: {robot or model.source or model.name}; logs: {', '.join(result.logs) or '?'}; "
             f"{result.samples} samples",
             "# Use as it is: rnecli torques ROBOT LOG --params THIS_FILE", ""]
    for body in result.bodies:
        link = model.link_names[body]
        lines.append(f"[link.{_key(link)}]")
        lines.append("merged = true                # the whole body: this link and the links fixed to it")
        lines.append(f"mass = {float(model.mass[body])!r}")
        lines.append(f"com = [{', '.join(repr(float(x)) for x in model.com[body])}]")
        lines.append(f"inertia = [{', '.join(repr(x) for x in _six(model.inertia[body]))}]")
        lines.append("")
    if result.friction_columns.size:
        for i, name in enumerate(model.joint_names):
            lines.append(f"[joint.{_key(name)}]")
            lines.append(f"damping = {float(model.damping[i])!r}")
            lines.append(f"friction = {float(model.friction[i])!r}")
            lines.append("")
    if result.offsets is not None:
        for name, value in zip(model.independent_names, result.offsets):
            lines.append(f"# offset of {name}: {float(value)!r} (not a model parameter: a sensor bias or an "
                         "unmodelled constant load)")
    return "\n".join(lines) + "\n"


# ----- logs to result ------------------------------------------------------------------------------


def identify_logs(model: RobotModel, logs: Sequence[str], torque_options, options: IdentifyOptions = IdentifyOptions(),
                  *, validate: Sequence[str] = (), chunk_size: int = defaults.CHUNK_SAMPLES,
                  progress: Callable[[int], None] | None = None, source: str | None = None,
                  reader_options: Callable[[str], dict] | None = None) -> IdentificationResult:
    """Identify ``model``'s parameters from the logs (CSV, MCAP) with measured effort, streaming.

    ``torque_options``: a :class:`~rnecli.pipeline.TorqueOptions` (gravity, derivatives, degrees,
    held joints, constant loads (subtracted, as logged loads are); its friction switch is the model's).
    ``validate``: held-out logs for the report. ``reader_options``: a log's path → its reader's extra
    keyword options (MCAP topics, a joint-name map, …; see :func:`rnecli.io.read_trajectory_chunks`)."""
    layout = parameter_layout(model, options, source)

    def stream(paths):
        return _trajectory_stream(model, paths, torque_options, chunk_size, reader_options)

    fit = accumulate(model, layout, stream(logs), torque_options, source=", ".join(map(str, logs)), progress=progress)
    held = accumulate(model, layout, stream(validate), torque_options, progress=progress) if validate else None
    result = identify(model, fit, layout, options, torque_options.gravity, validate=held, source=source,
                      logs=[str(p) for p in logs], validate_logs=[str(p) for p in validate])
    return result


def _trajectory_stream(model: RobotModel, paths, torque_options, chunk_size: int, reader_options=None):
    """The logs' chunks as :func:`rnecli.pipeline.torque_chunks` prepares them (joints matched, model units,
    derivatives completed), one log after another, without computing torques: the fit needs Y alone."""
    from .io import read_trajectory_chunks
    from .pipeline import check_floating_input, to_model_units, with_derivatives
    from .trajectory import match_joints

    names = model.independent_names

    def prepared(path):
        extra = reader_options(str(path)) if reader_options is not None else {}
        for chunk in read_trajectory_chunks(path, joint_names=names, hold=tuple(torque_options.default_position),
                                            chunk_rows=chunk_size, **extra):
            matched = match_joints(chunk, names, default_position=torque_options.default_position)
            yield to_model_units(model, matched, torque_options.degrees)

    for path in paths:
        checked = False
        for chunk in with_derivatives(prepared(path), torque_options.derive, window=torque_options.window,
                                      order=torque_options.order):
            if not checked:  # a load column must name a link of the model
                check_floating_input(model, chunk)
                checked = True
            yield chunk


def _torque_stream(model: RobotModel, paths, torque_options, chunk_size: int, reader_options=None):
    """The torque chunks (:func:`rnecli.pipeline.torque_chunks`) of ``model`` over the logs, one after another."""
    from .io import read_trajectory_chunks
    from .pipeline import torque_chunks

    for path in paths:
        extra = reader_options(str(path)) if reader_options is not None else {}
        chunks = read_trajectory_chunks(path, joint_names=model.independent_names,
                                        hold=tuple(torque_options.default_position), chunk_rows=chunk_size, **extra)
        yield from torque_chunks(model, chunks, torque_options)


def record_logs(model: RobotModel, result: IdentificationResult, logs: Sequence[str], torque_options, recording, *,
                chunk_size: int = defaults.CHUNK_SAMPLES, reader_options: Callable[[str], dict] | None = None) -> None:
    """A second pass over ``logs``: per block, the measured effort, ``model``'s torques (before) and the
    identified model's (after, its offsets included), given to ``recording``
    (:class:`rnecli.recording.identification.IdentificationRecording`)."""
    from .dynamics import ExternalWrench, inverse_dynamics

    offsets = 0.0 if result.offsets is None else result.offsets
    for path in logs:
        recording.start_log(str(path))
        for chunk in _torque_stream(model, [path], torque_options, chunk_size, reader_options):
            traj = chunk.trajectory
            loads = list(torque_options.external_wrenches)
            loads += [ExternalWrench(link, values[:, :3], values[:, 3:]) for link, values in traj.loads.items()]
            after = inverse_dynamics(result.model, traj.position, traj.velocity, traj.acceleration,
                                     gravity=torque_options.gravity, external_wrenches=loads,
                                     friction=torque_options.friction).tau + offsets
            recording.add(np.asarray(traj.time, float), traj.effort, chunk.result.tau, after)
