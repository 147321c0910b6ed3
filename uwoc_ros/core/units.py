"""The one conversion between the paper's per-step units and the SI units on the topics.

The paper's model (and the core) count time in steps: the gimbal rate x3 in rad/step, the
command u in rad/step². Every topic carries SI units (rad/s, rad/s², REP-103): the contract's
pack functions convert with :func:`to_si`, its unpack functions with :func:`from_si`. A float
round trip ``from_si(to_si(x))`` is not always ``x`` (about one value in eight differs in the
last bit), so the in-process simulator (:mod:`uwoc_ros.core.sim`) passes every value that
travels between two nodes of the loop through :func:`round_trip` with the same kind and Δ, as
the nodes do: the graph and the simulator then stay bit-identical.

Pure Python and numpy-agnostic: the same IEEE operations on floats and on arrays.
"""

from __future__ import annotations

from typing import Any

#: Same unit on the topic and in the paper (V, rad, s, counts, flags).
SAME = ''
#: Per step on the paper side, per second on the topic: rad/step → rad/s (``x / Δ``); also a
#: covariance entry with one rate factor (V·rad/step → V·rad/s).
PER_S = 'per_s'
#: Per step² on the paper side, per second² on the topic: rad/step² → rad/s² (``x / Δ²``);
#: also the variance of a rate ((rad/step)² → (rad/s)²).
PER_S2 = 'per_s2'
KINDS = (SAME, PER_S, PER_S2)


def _factor(kind: str, dt: float) -> float:
    """Δ^n of a kind (n = 0, 1, 2)."""
    if kind == SAME:
        return 1.0
    if kind == PER_S:
        return dt
    if kind == PER_S2:
        return dt * dt
    raise ValueError(f'unit kind {kind!r}: expected one of {KINDS}')


def to_si(value: Any, kind: str, dt: float) -> Any:
    """A paper-unit value (float or array) in SI units on a topic."""
    return value if kind == SAME else value / _factor(kind, dt)


def from_si(value: Any, kind: str, dt: float) -> Any:
    """An SI value read from a topic in the paper's per-step units."""
    return value if kind == SAME else value * _factor(kind, dt)


def round_trip(value: Any, kind: str, dt: float) -> Any:
    """``from_si(to_si(value))``: what the receiving node reads of what a node sent."""
    return from_si(to_si(value, kind, dt), kind, dt)


#: Kinds of the state x = [x1 (V), x2 (rad), x3 (rad/step)].
STATE_KINDS = (SAME, SAME, PER_S)


def covariance_kind(row: int, col: int) -> str:
    """The kind of P[row, col] of the state's covariance (one rate factor per x3 index)."""
    rates = (row == 2) + (col == 2)
    return (SAME, PER_S, PER_S2)[rates]


def round_trip_state(x: Any, dt: float) -> Any:
    """A batch of states (..., 3) as a subscriber of the estimate reads them (a copy)."""
    out = x.copy()
    out[..., 2] = round_trip(x[..., 2], PER_S, dt)
    return out


def covariance_trace_si(P: Any, dt: float) -> float:
    """Trace of a covariance P (3×3, per-step units) in SI units: V² + rad² + (rad/s)²."""
    return float(P[0][0] + P[1][1] + to_si(P[2][2], PER_S2, dt))
