"""How noisy are accelerations derived from logged positions, and what does that do to the torques?

Differentiating twice amplifies noise by ~1/h²: 1e-4 rad of position noise at 1 kHz is ≈ 245 rad/s²
of q̈ noise with ``central`` differences, torques 100× their true size. :class:`DerivativeNoise` (a
run observer) estimates it from the data and, when it matters, adds one warning to the run's summary
with the torque uncertainty it causes and a Savitzky–Golay window that would bring it down (3.63–3.65):

* the position noise σ_q per joint, from the high-frequency content: the fourth divided difference
  of q (24·q[t_i … t_{i+4}]·h̄⁴, h̄ the mean step of those samples) is ≈ q⁗·h⁴ for a smooth motion
  but has standard deviation √70·σ for white noise; its median |·| (robust to the few large values
  of a jerk step) over up to 8192 windows per chunk spread over the whole log, from a log-spaced
  histogram (bounded memory), gives
  σ_q = median / (0.6745·√70)                                                                   (3.63)
* the q̈ noise σ_q̈ = G·σ_q / h², G the derivative method's white-noise gain on a uniform grid
  (√6 for ``central``; computed for ``spline`` and ``savgol`` with their window and order)      (3.64)
* the torque uncertainty σ_τ,i = (mean_k Σ_j M_ij(q_k)² σ_q̈,j²)^½ over up to 32 configurations q_k
  spread evenly over the run (M the joint-space inertia, armature included): noise enters τ
  through M(q) q̈                                                                               (3.65)

It warns when 3σ_τ exceeds :data:`WARN_FRACTION` of a joint's peak |τ| and :data:`LIMIT_FRACTION` of
its effort limit (noise far under the limits changes no limit check), and suggests the smallest
Savitzky–Golay window (order 3) that would bring 3σ_τ under :data:`LIMIT_FRACTION` of every effort
limit. Only accelerations derived
from positions are judged (velocities given in the file are the file's business). Units: rad (m),
s, N·m (N).
"""

from __future__ import annotations

import math

import numpy as np

from ..pipeline import GIVEN_DERIVATIVES

#: Warn when 3·σ_τ exceeds this fraction of a joint's peak |τ|.
WARN_FRACTION = 0.05
#: The suggested Savitzky–Golay window aims at 3·σ_τ under this fraction of each effort limit.
LIMIT_FRACTION = 0.01
#: Histogram of log10 |fourth difference| (rad, m): bins of 0.02 decades from 1e-18 to 1e6.
_LOG_LOW, _LOG_HIGH, _BIN = -18.0, 6.0, 0.02
_BINS = int(round((_LOG_HIGH - _LOG_LOW) / _BIN))
#: Configurations kept for M(q), spread evenly over the run.
_CONFIGURATIONS = 32
#: Fourth differences evaluated per chunk (evenly spread), for the median.
_WINDOWS = 8192
#: std of the fourth difference of unit white noise: √(1 + 16 + 36 + 16 + 1).
_D4_GAIN = math.sqrt(70.0)
_MAD = 0.6744897501960817  # median |x| of a unit normal


def noise_gain(method: str, window: int = 11, order: int = 3) -> float:
    """White-noise gain G of a derivative method's q̈ on a uniform grid of step 1: σ_q̈ = G·σ_q/h²
    (3.64). ``central``: √6 exactly; ``savgol``: the norm of its centre-sample weights; ``spline``: measured
    on a fixed unit-noise sequence (the interior of 4096 samples)."""
    if method == "central":
        return math.sqrt(6.0)
    if method == "savgol":
        return float(np.linalg.norm(savgol_second_derivative_weights(window, order)))
    from ..trajectory import derive

    n = 4096
    noise = np.random.default_rng(12345).standard_normal((n, 1))
    _, second = derive(np.arange(n, dtype=float), noise, method, window=window, order=order)
    return float(np.sqrt(np.mean(second[n // 8: -n // 8] ** 2)))


def savgol_second_derivative_weights(window: int, order: int) -> np.ndarray:
    """The Savitzky–Golay weights of q̈ at a window's centre sample, uniform grid of step 1."""
    x = np.arange(window, dtype=float) - window // 2
    V = x[:, None] ** np.arange(order + 1)[None, :]
    coefficients = np.linalg.pinv(V)  # (p+1, w): c = V⁺ y; q̈(0) = 2 c₂
    return 2.0 * coefficients[2]


def savgol_window_for(gain_target: float, order: int, *, longest: int) -> int | None:
    """The smallest odd window (≥ order + 2, ≤ ``longest``) whose q̈ noise gain is ≤ ``gain_target``."""
    window = max(5, order + 2 + (order + 1) % 2)
    window += 1 - window % 2
    while window <= longest:
        if np.linalg.norm(savgol_second_derivative_weights(window, order)) <= gain_target:
            return window
        window += 2 if window < 51 else 2 * (window // 20)  # finer steps for small windows
        window += 1 - window % 2
    return None


class DerivativeNoise:
    """Run observer estimating the noise of derived q̈ and the torque uncertainty it causes (module
    docstring); :meth:`finish` adds a warning to the summary when it matters."""

    def __init__(self, model, options, *, source=None):
        self.model, self.options, self.source = model, options, source
        n = model.dof
        self.counts = np.zeros((n, _BINS), dtype=np.int64)
        self.below = np.zeros(n, dtype=np.int64)  # |d4| under the histogram (exactly 0 included)
        self.configurations: list[np.ndarray] = []
        self._stride = 1
        self._configuration_index: list[int] = []
        self.first_time = self.last_time = None
        self.samples = 0
        self.sigma_q: np.ndarray | None = None
        self.sigma_qdd: np.ndarray | None = None
        self.sigma_tau: np.ndarray | None = None

    def on_chunk(self, chunk) -> None:
        traj = chunk.trajectory
        if traj.metadata.get(GIVEN_DERIVATIVES):  # velocities and accelerations from the file: nothing to judge
            return
        # Configurations for M(q) spread evenly over the whole run: every stride-th sample, the
        # stride doubling (every other one dropped) whenever more than _CONFIGURATIONS are kept.
        total = self.samples + traj.n_samples
        while -(-total // self._stride) > _CONFIGURATIONS:  # samples 0, stride, 2·stride, … < total
            self._stride *= 2
        self.configurations = [c for i, c in zip(self._configuration_index, self.configurations)
                               if i % self._stride == 0]
        self._configuration_index = [i for i in self._configuration_index if i % self._stride == 0]
        first = -(-self.samples // self._stride) * self._stride  # the first multiple in this chunk
        for i in range(first, total, self._stride):
            self._configuration_index.append(i)
            self.configurations.append(np.array(traj.position[i - self.samples], float))
        # Windows within each chunk (the few that straddle chunk edges are not needed for a median).
        t, q = traj.time, traj.position
        self.first_time = float(t[0]) if self.first_time is None else self.first_time
        self.last_time = float(t[-1])
        self.samples += traj.n_samples
        if t.shape[0] < 5:
            return
        # 24·q[t_i … t_{i+4}] · h̄⁴ (3.63) at up to _WINDOWS window starts per chunk (a median needs
        # no more; every sample would cost as much as the dynamics): the divided difference is
        # Σ_k w_k q_{i+k} with w_k = 1/Π_{m≠k}(t_{i+k} − t_{i+m}), applied to q − q_i (Σ w_k = 0), so
        # a joint that holds still gives exactly 0.
        step = max(1, (t.shape[0] - 4) // _WINDOWS)
        S = (t.shape[0] - 5) // step + 1  # windows starting at 0, step, 2·step, …
        # Sample i·step + k of each window, per joint as one contiguous (n, S) row each: the arithmetic
        # below then runs loops S long, not n long per window (on (S, n) it cost as much as the dynamics).
        # The same operations on the same values, element by element: the same bits either way.
        tk = [t[k: k + step * (S - 1) + 1: step] for k in range(5)]
        # The windows as one (S, 5, n) view of q (window i: rows i·step … i·step + 4), copied once
        # into 5 × (n, S) (no index arrays: a fancy-indexed gather cost twice as much).
        rs, cs = q.strides
        windows = np.lib.stride_tricks.as_strided(q, shape=(S, 5, q.shape[1]), strides=(step * rs, rs, cs),
                                                  writeable=False)
        qk = list(np.ascontiguousarray(windows.transpose(1, 2, 0)))
        d4 = np.zeros((q.shape[1], S))
        for k in range(1, 5):
            w = np.ones(S)
            for m in range(5):
                if m != k:
                    w = w * (tk[k] - tk[m])
            d4 += (qk[k] - qk[0]) / w
        h = (tk[4] - tk[0]) / 4.0
        d4 = np.abs(24.0 * d4 * h**4)
        with np.errstate(divide="ignore"):
            index = np.floor((np.log10(d4) - _LOG_LOW) / _BIN)
        below = ~(index >= 0)  # 0 → −inf → below
        index = np.clip(np.nan_to_num(index, nan=0.0, neginf=0.0), 0, _BINS - 1).astype(np.int64)
        n = index.shape[0]
        self.below += below.sum(axis=1)
        flat = (index + np.arange(n)[:, None] * _BINS)[~below]
        self.counts += np.bincount(flat, minlength=n * _BINS).reshape(n, _BINS)

    def position_noise(self) -> np.ndarray:
        """σ_q per joint (rad or m), from the median |fourth difference| (3.63)."""
        total = self.counts.sum(axis=1) + self.below
        sigma = np.zeros(self.model.dof)
        for j in range(self.model.dof):
            if total[j] == 0:
                continue
            rank = (total[j] - 1) // 2  # the lower median
            if rank < self.below[j]:
                continue  # most fourth differences are exactly 0: no measurable noise
            k = int(np.searchsorted(np.cumsum(self.counts[j]), rank - self.below[j] + 1))
            median = 10.0 ** (_LOG_LOW + (k + 0.5) * _BIN)
            sigma[j] = median / (_MAD * _D4_GAIN)
        return sigma

    def mass_matrices(self) -> np.ndarray:
        """M(q) (K, dof, dof) at the kept configurations: τ(q, 0, e_j) − τ(q, 0, 0), no friction.

        Why with the run's gravity, subtracted again, rather than with none: the N–E kernel is
        traced and compiled per gravity (its constants are folded in), and a second kernel for
        g = 0 cost ~40 ms of every small run; the run's own kernel is already built. The
        difference loses at most the gravity torque's last bits (~1e-15 of it), nothing for an
        estimate of noise."""
        from ..dynamics import inverse_dynamics

        dof, K = self.model.dof, len(self.configurations)
        # K·dof rows with q̈ = e_j, then K rows with q̈ = 0 (gravity alone)
        q = np.concatenate([np.repeat(np.array(self.configurations), dof, axis=0), np.array(self.configurations)])
        unit = np.concatenate([np.tile(np.eye(dof), (K, 1)), np.zeros((K, dof))])
        base = None
        if self.model.floating:
            # The joints' block of M: the base held still (identity pose, no motion) while q̈ = e_j.
            from ..dynamics import BaseMotion

            T = q.shape[0]
            still = np.zeros((T, 3))
            base = BaseMotion(orientation=np.tile([0.0, 0.0, 0.0, 1.0], (T, 1)), angular_velocity=still,
                              linear_acceleration=still, angular_acceleration=still)
        tau = inverse_dynamics(self.model, q, np.zeros_like(q), unit, gravity=self.options.gravity, friction=False,
                               base=base).tau
        columns = tau[:K * dof].reshape(K, dof, dof) - tau[K * dof:, None, :]  # [k, j, i] = M_ij
        return columns.transpose(0, 2, 1)  # [k, i, j] = M_ij

    def torque_noise(self, sigma_qdd: np.ndarray) -> np.ndarray:
        """σ_τ per joint for independent q̈ noise ``sigma_qdd`` (3.65): the RMS over the run's
        configurations, i.e. the standard deviation of the torque noise over the run."""
        M = self.mass_matrices()
        return np.sqrt(np.einsum("kij,j->ki", M**2, sigma_qdd**2).mean(axis=0))

    def finish(self, summary) -> None:
        options = self.options
        if summary.info.derivatives != self._derived_label() or self.samples < 5 or not self.configurations:
            return  # accelerations given (or derived from given velocities): not judged here
        step = (self.last_time - self.first_time) / (self.samples - 1)
        gain = noise_gain(options.derive, options.window, options.order)
        self.sigma_q = self.position_noise()
        self.sigma_qdd = gain * self.sigma_q / step**2
        self.sigma_tau = self.torque_noise(self.sigma_qdd)
        peak = np.asarray(summary.peak_abs_effort, float)
        ratio = np.where(peak > 0, 3.0 * self.sigma_tau / np.where(peak > 0, peak, 1.0),
                         np.where(self.sigma_tau > 0, np.inf, 0.0))
        # Significant against the joint's own torques and not negligible against its limit.
        limit = np.asarray(self.model.effort_limit, float)[self.model.independent]
        matters = (ratio > WARN_FRACTION) & ~(3.0 * self.sigma_tau <= LIMIT_FRACTION * limit)
        if not matters.any():
            return
        ratio = np.where(matters, ratio, 0.0)
        summary.warnings.append(self.message(int(np.argmax(ratio)), peak, step))

    def _derived_label(self) -> str:
        o = self.options
        return o.derive + (f" (window {o.window}, order {o.order})" if o.derive == "savgol" else "")

    def message(self, j: int, peak: np.ndarray, step: float) -> str:
        assert self.sigma_q is not None and self.sigma_qdd is not None and self.sigma_tau is not None
        model, o = self.model, self.options
        names = model.independent_names
        prismatic = bool(model.is_prismatic[model.independent][j])
        q_unit, qdd_unit, tau_unit = ("m", "m/s²", "N") if prismatic else ("rad", "rad/s²", "N·m")
        where = f"{self.source}: " if self.source else ""
        method = self._derived_label()
        text = (f"{where}accelerations derived from noisy positions (--derive {method}): position noise "
                f"≈ {self.sigma_q[j]:.2g} {q_unit} on '{names[j]}' at dt ≈ {step:.3g} s gives q̈ noise ≈ "
                f"{self.sigma_qdd[j]:.3g} {qdd_unit} and a torque uncertainty of ±{self.sigma_tau[j]:.3g} {tau_unit} "
                f"(1σ; its peak |τ| is {peak[j]:.4g} {tau_unit})")
        # A window that brings 3σ_τ under the warning level for every joint, if the log is long enough.
        order = o.order if o.derive == "savgol" else 3
        # The window whose gain brings 3σ_τ under LIMIT_FRACTION of each joint's effort limit (σ_τ
        # scales with the gain). The peaks cannot be the yardstick: the noise inflates them.
        limit = np.asarray(model.effort_limit, float)[model.independent]
        yardstick = np.where(np.isfinite(limit) & (limit > 0), LIMIT_FRACTION * limit, 0.5 * WARN_FRACTION * peak)
        current = noise_gain(o.derive, o.window, o.order)
        with np.errstate(divide="ignore", invalid="ignore"):
            needed = np.where(self.sigma_tau > 0, yardstick / (3.0 * self.sigma_tau), np.inf)
        target = current * float(np.min(needed))
        window = savgol_window_for(target, order, longest=min(self.samples, 2001))
        if window is not None and not (o.derive == "savgol" and window <= o.window):
            after = self.sigma_tau[j] * float(np.linalg.norm(savgol_second_derivative_weights(window, order))) / current
            text += (f"; smooth with --derive savgol --window {window} (≈ {window * step:.3g} s; torque noise "
                     f"then ≈ ±{after:.2g} {tau_unit}) and check that the peaks keep their shape")
        else:
            text += "; smooth the positions before deriving, or give velocities and accelerations"
        return text
