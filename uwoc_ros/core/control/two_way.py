"""The "heard you" bit of the scanning agent's message and the two-way rule (issue 15).

While the link is down the two robots take turns (``scan_patterns.turn_schedule``): each one
scans and moves in its own blocks only, so that the other's LED is still while it learns.
Once both directions are known to deliver, that is no longer needed: every message carries
the other's measured scan and step, so both robots may scan and move at once and each fuses
both samples (its own and the other's, X6). A robot knows that the other's messages reach it
(a valid message arrived); it learns that its own reach the other from the *heard bit* the
other sends back (slot :data:`HEARD_SLOT`: 1 where the other received a valid message at its
last sample). The rule (H1):

    two_way_k = valid_k and heard_k     (this sample's message is valid and says "heard you")

and the robot sends heard = valid_k with its next message. When a message is lost after a
two-way sample, the other may have scanned or moved in that sample: for ``uncertain_samples``
samples after the last two-way one, a sample without a message is not used and the other's
step is taken as unknown (:func:`other_uncertain`).
"""

from __future__ import annotations

import numpy as np

#: Index of the heard bit in the message (after [s (2), u (2), y]).
HEARD_SLOT = 5


def heard_bits(valid: np.ndarray) -> np.ndarray:
    """The heard bit to send (R,): 1.0 where this sample's message from the other was valid."""
    return np.asarray(valid, dtype=bool).astype(float)


def two_way_links(valid: np.ndarray, message: np.ndarray) -> np.ndarray:
    """(H1) Runs whose link is known to deliver both ways this sample (R,) bool.

    Parameters
    ----------
    valid : ndarray of bool, shape (R,)
        The other's message arrived (and is finite).
    message : ndarray, shape (R, M)
        The received message; M <= :data:`HEARD_SLOT` (no heard bit): never two-way.
    """
    valid = np.asarray(valid, dtype=bool)
    message = np.asarray(message, dtype=float)
    if message.ndim != 2 or message.shape[1] <= HEARD_SLOT:
        return np.zeros_like(valid)
    heard = np.nan_to_num(message[:, HEARD_SLOT], nan=0.0) > 0.5
    return valid & heard


def samples_since(two_way: np.ndarray, since: np.ndarray) -> np.ndarray:
    """Samples since the last two-way sample (R,): 0 where ``two_way``, else ``since + 1``
    (a large value before the first one)."""
    return np.where(np.asarray(two_way, dtype=bool), 0, np.asarray(since) + 1)


def other_uncertain(valid: np.ndarray, since: np.ndarray, uncertain_samples: int
                    ) -> np.ndarray:
    """Runs where the other may have scanned or moved unannounced (R,) bool: no message now,
    and a two-way sample within the last ``uncertain_samples`` (>= 1)."""
    if uncertain_samples < 1:
        raise ValueError(f'other_uncertain: uncertain_samples must be >= 1, got '
                         f'{uncertain_samples!r}')
    return ~np.asarray(valid, dtype=bool) & (np.asarray(since) <= uncertain_samples)


__all__ = ['HEARD_SLOT', 'heard_bits', 'other_uncertain', 'samples_since', 'two_way_links']
