"""Turbulence fading (lognormal, AR(1) in time) and bubble dropouts of one link direction.

Turbulence: the received intensity is multiplied by I = exp(X), X Gaussian with variance
σ_X² = ln(1 + σ_I²) and mean −σ_X²/2, so that E[I] = 1 and var I = σ_I² (the scintillation
index); lognormal fits weak turbulence, σ_I² < 0.1–0.3 (Jamali et al. 2016). X is an AR(1)
(Ornstein–Uhlenbeck) process in time, autocorrelation exp(−|τ|/τc): **τc is the 1/e time of
the log-intensity's autocorrelation** (for small σ_I² also that of I). It is simulated on a
grid finer than the sample, ``points_per_coherence_time`` points per τc, so that a sample
longer than τc sees many independent fades.

Bubbles: events arrive as a Poisson process of ``rate_per_s``; each lasts ``duration_s`` and
multiplies the received power by 10^(−depth_dB/10) while it lasts. The fraction of every
sub-step covered by an event is exact, so a 20 ms bubble inside a 100 ms sample spoils the
bits it covers and no others. The events are drawn lazily (:class:`BubbleEvents`): each run's
generator gives its inter-arrival times in order, as far ahead as the world has advanced (one
chunk at a time), and events that have ended are dropped; a run's events are therefore the
same whatever the run length, the chunk or the other runs of the batch, and a world without
an end (a real-time node) keeps only the events it still needs.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class FadingConfig:
    """Lognormal turbulence fading.

    Attributes
    ----------
    enabled : bool
    scintillation_index : float
        σ_I² = var(I)/E[I]².
    coherence_time_s : float
        τc, 1/e time of the log-intensity autocorrelation.
    points_per_coherence_time : float
        Simulation grid: sub-step ≤ τc / this.
    direction_correlation : float
        Correlation of the two directions' log-intensities (0: independent).
    """

    enabled: bool
    scintillation_index: float
    coherence_time_s: float
    points_per_coherence_time: float
    direction_correlation: float


@dataclass(frozen=True)
class BubbleConfig:
    """Bubble dropouts.

    Attributes
    ----------
    enabled : bool
    rate_per_s : float
        Mean number of events per second (Poisson).
    duration_s : float
        Length of one event.
    depth_db : float
        Power loss during an event, dB.
    shared : bool
        One event process for both directions (a bubble cloud crosses both beams).
    """

    enabled: bool
    rate_per_s: float
    duration_s: float
    depth_db: float
    shared: bool

    @property
    def transmission(self) -> float:
        """Power factor during an event, 10^(−depth/10)."""
        return 10.0 ** (-self.depth_db / 10.0)


def log_intensity_std(scintillation_index: float) -> float:
    """σ_X = √ln(1 + σ_I²)."""
    if scintillation_index < 0.0:
        raise ValueError(f'scintillation index must be >= 0, got {scintillation_index!r}')
    return math.sqrt(math.log1p(scintillation_index))


def fading_substeps(fading: FadingConfig, sample_period_s: float, geometry_substeps: int) -> int:
    """Sub-steps M per sample for the channel: a multiple of the geometry sub-steps Q with
    Δ/M ≤ τc / points_per_coherence_time when fading is on (M = Q when it is off)."""
    if not fading.enabled:
        return geometry_substeps
    needed = sample_period_s * fading.points_per_coherence_time / fading.coherence_time_s
    per_node = max(1, math.ceil(needed / geometry_substeps - 1e-9))
    return per_node * geometry_substeps


def ar1_coefficient(step_s: float, coherence_time_s: float) -> float:
    """ρ = exp(−step/τc) of the AR(1) on a grid of ``step_s``."""
    return math.exp(-step_s / coherence_time_s)


#: Largest growth ρ^(−n) allowed inside one cumulative-sum chunk of :class:`Ar1Block`
#: (e^20: the sum then keeps ≈ 1e-16 · e^20 ≈ 5e-8 relative precision at worst).
AR1_MAX_LOG_GROWTH = 20.0


class Ar1Block:
    """Zero-mean AR(1) z[n] = ρ z[n−1] + σ √(1−ρ²) ξ[n] over blocks of n grid points.

    Vectorised over runs without a loop over the points: with g = σ √(1−ρ²),
    z[j] = ρ^j (ρ z_prev + Σ_{i≤j} ρ^(−i) g ξ[i]), one cumulative sum per chunk of points
    (chunks keep ρ^(−i) ≤ e^20).

    Parameters
    ----------
    points : int
        Grid points per block.
    rho, sigma : float
        Correlation per grid step and stationary std.
    """

    def __init__(self, points: int, rho: float, sigma: float) -> None:
        self.points = int(points)
        self.rho = float(rho)
        self.gain = sigma * math.sqrt(1.0 - rho * rho)
        per_step = -math.log(rho) if rho > 0.0 else math.inf
        chunk = self.points if per_step * self.points <= AR1_MAX_LOG_GROWTH else max(
            1, int(AR1_MAX_LOG_GROWTH / per_step))
        index = np.arange(min(chunk, self.points), dtype=float)
        self.chunk = len(index)
        with np.errstate(over='ignore'):
            self.scale = self.gain * rho ** (-index)   # g ρ^(−i)
        self.decay = rho ** index                      # ρ^j

    def __call__(self, innovations, previous, out: np.ndarray | None = None) -> np.ndarray:
        """z of the block, shape (R, n), from ξ (R, n) and the last z before it (R,);
        written into ``out`` (float, (R, n)) when given."""
        innovations = np.asarray(innovations)
        out = np.empty(innovations.shape) if out is None else out
        last = np.asarray(previous, dtype=float)
        for start in range(0, self.points, self.chunk):
            stop = min(start + self.chunk, self.points)
            width = stop - start
            part = out[:, start:stop]
            np.multiply(innovations[:, start:stop], self.scale[:width], out=part)
            np.cumsum(part, axis=1, out=part)
            part += (self.rho * last)[:, None]
            part *= self.decay[:width]
            last = part[:, -1]
        return out


def bubble_event_starts(rng: np.random.Generator, rate_per_s: float, horizon_s: float
                        ) -> np.ndarray:
    """Start times of a Poisson process of ``rate_per_s`` on (−duration, horizon), sorted."""
    if rate_per_s <= 0.0:
        return np.empty(0)
    starts = []
    time_s = 0.0
    while True:
        time_s += rng.exponential(1.0 / rate_per_s)
        if time_s >= horizon_s:
            return np.asarray(starts)
        starts.append(time_s)


class BubbleEvents:
    """The bubble events of R runs, drawn lazily as the world advances.

    Run r's event starts are those of :func:`bubble_event_starts` with its generator (the
    same exponential inter-arrival draws in the same order), whatever the horizon: the
    draws stop at the first start past the time drawn to, which is kept for the next chunk.

    Parameters
    ----------
    generators : sequence of numpy.random.Generator
        One per run (:func:`uwoc_ros.core.world.streams.run_generator`).
    rate_per_s, duration_s : float
        The Poisson rate (> 0) and the length of one event.
    chunk_s : float
        How far ahead each refill draws (changes no result, only how often the runs are
        visited).
    """

    def __init__(self, generators, rate_per_s: float, duration_s: float, chunk_s: float
                 ) -> None:
        if rate_per_s <= 0.0 or chunk_s <= 0.0:
            raise ValueError(f'bubble events need rate_per_s > 0 and chunk_s > 0, got '
                             f'{rate_per_s!r} and {chunk_s!r}')
        self._generators = list(generators)
        self._scale = 1.0 / rate_per_s
        self.duration_s = float(duration_s)
        self.chunk_s = float(chunk_s)
        self._pending = [gen.exponential(self._scale) for gen in self._generators]
        self._starts: list[list[float]] = [[] for _ in self._generators]
        self.drawn_until_s = 0.0
        self.table = np.full((len(self._generators), 1), np.inf)

    def window(self, start_s: float, end_s: float) -> np.ndarray:
        """Event starts (R, E) (+inf pads, sorted per run) that cover every event which may
        overlap (start_s, end_s]; windows must not go back before an earlier ``start_s``."""
        if end_s > self.drawn_until_s:
            self._refill(start_s, max(end_s, self.drawn_until_s + self.chunk_s))
        return self.table

    def _refill(self, now_s: float, until_s: float) -> None:
        for row, gen in enumerate(self._generators):
            starts = [t for t in self._starts[row] if t + self.duration_s > now_s]
            pending = self._pending[row]
            while pending < until_s:
                starts.append(pending)
                pending += gen.exponential(self._scale)
            self._pending[row], self._starts[row] = pending, starts
        self.drawn_until_s = until_s
        width = max(1, max(len(starts) for starts in self._starts))
        self.table = np.full((len(self._starts), width), np.inf)
        for row, starts in enumerate(self._starts):
            self.table[row, :len(starts)] = starts


def covered_fraction(starts_s, duration_s: float, edges_s) -> np.ndarray:
    """Fraction of each sub-step covered by an event (overlaps clipped at 1).

    Parameters
    ----------
    starts_s : ndarray, shape (R, E)
        Event starts per run (+inf pads).
    duration_s : float
    edges_s : ndarray, shape (M + 1,)
        Sub-step boundaries.

    Returns
    -------
    ndarray, shape (R, M)
    """
    starts = np.asarray(starts_s, dtype=float)[:, None, :]
    lower = np.asarray(edges_s, dtype=float)[None, :-1, None]
    upper = np.asarray(edges_s, dtype=float)[None, 1:, None]
    overlap = np.clip(np.minimum(upper, starts + duration_s) - np.maximum(lower, starts),
                      0.0, None)
    width = np.diff(np.asarray(edges_s, dtype=float))[None, :]
    # summed event by event in order: the +inf pads (whose number depends on the batch) add
    # exact zeros, so a run's figure does not depend on the other runs of the batch
    total = overlap[..., 0].copy()
    for column in range(1, overlap.shape[-1]):
        total += overlap[..., column]
    return np.minimum(total / width, 1.0)
