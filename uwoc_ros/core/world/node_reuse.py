"""Exact reuse of per-node results along the sub-step axis (issue 17 item 5: throughput).

Within a sample the gimbal often comes to rest: its angle at sub-step node q is then bit for
bit the angle at node q − 1. Where the line of sight is also the same at every node (static
robots: a read-only broadcast view), every figure that is an elementwise function of the
angle and the LOS (the pointing error, the LED and receiver patterns) is the same at both
nodes, so it is computed only at the nodes where the angle changed and copied forward: the
same numbers as computing it at every node (test_batch_throughput).
"""

from __future__ import annotations

import numpy as np


def shared_along_nodes(array: np.ndarray) -> bool:
    """Whether ``array`` (R, Q, ...) is a broadcast view along its node axis (stride 0)."""
    return array.ndim >= 2 and array.shape[1] > 1 and array.strides[1] == 0


def changed_nodes(angles: np.ndarray) -> np.ndarray:
    """(R, Q) bool: node q's angles (R, Q, 2) differ in some bit from node q − 1's (node 0
    always counts as changed: it is compared with nothing)."""
    bits = angles.view(np.int64)
    changed = np.empty(angles.shape[:2], dtype=bool)
    changed[:, 0] = True
    differ = bits[:, 1:] != bits[:, :-1]
    np.logical_or(differ[..., 0], differ[..., 1], out=changed[:, 1:])
    return changed


class ForwardFill:
    """The changed nodes of an (R, Q) grid and the map that copies each value forward.

    Parameters
    ----------
    changed : ndarray of bool, shape (R, Q)
        Column 0 must be all True.
    """

    def __init__(self, changed: np.ndarray) -> None:
        self.shape = changed.shape
        flat = changed.ravel()
        #: Row-major indices of the changed nodes in the flattened (R, Q) grid.
        self.flat = np.flatnonzero(flat)
        # Counting the changed nodes up to each node (row-major) gives the position of the
        # last changed node at or before it, which is in its own row (node 0 is changed).
        self._source = np.cumsum(flat).reshape(self.shape)
        self._source -= 1

    @property
    def rows(self) -> np.ndarray:
        """The run of each changed node."""
        return self.flat // self.shape[1]

    def fill(self, values: np.ndarray) -> np.ndarray:
        """(R, Q) from the values (n,) at the changed nodes (row-major order)."""
        return values.take(self._source)

    def last(self, values: np.ndarray) -> np.ndarray:
        """(R,): the last node's column of :meth:`fill`."""
        return values.take(self._source[:, -1])
