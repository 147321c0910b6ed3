"""Exact reuse of per-node results along the sub-step axis (issue 17 item 5: throughput).

Within a sample the gimbal often comes to rest: its angle at sub-step node q is then bit for
bit the angle at node q − 1. Where the line of sight is also the same at every node (static
robots: a read-only broadcast view), every figure that is an elementwise function of the
angle and the LOS (the pointing error, the LED and receiver patterns) is the same at both
nodes, so it is computed only at the nodes where the angle changed (in some bit: -0.0 is not
0.0) and copied forward: the same numbers as computing it at every node
(:func:`.kernels.node_patterns` does it; test_batch_throughput, test_kernels).
"""

from __future__ import annotations

import numpy as np


def shared_along_nodes(array: np.ndarray) -> bool:
    """Whether ``array`` (R, Q, ...) is a broadcast view along its node axis (stride 0)."""
    return array.ndim >= 2 and array.shape[1] > 1 and array.strides[1] == 0
