"""What the agents that keep their scan centre in software share (``command_mode = 'position'``).

The anchor (:mod:`~uwoc_ros.core.control.anchor`) and its extremum-seeking baseline
(:mod:`~uwoc_ros.core.control.extremum_seeking`) start the centre where the gimbal points, less
the first offset, move it in its roll-free frame (``gimbal_frames`` F2) and command the gimbal to
the centre plus the next offset; this base class holds the step's opening and its answer.
"""

from __future__ import annotations

import numpy as np

from uwoc_ros.core.control.gimbal_frames import centre_from_pointing
from uwoc_ros.core.world.robot_io import RobotAction, RobotObservation


class CentredAgent:
    """Base of a ``robot_io.Agent`` for R runs with a software scan centre.

    Subclasses set ``runs``, ``iteration``, ``offset_rad`` (R, 2), ``centre_rad`` (R, 2) and
    ``_tx`` (the message buffer) in ``reset``.
    """

    command_mode = 'position'
    runs: int
    iteration: int
    offset_rad: np.ndarray
    centre_rad: np.ndarray
    _tx: np.ndarray

    def _begin_step(self, observation: RobotObservation) -> np.ndarray:
        """Vd of this iteration (checked), the iteration counted; on the first one the centre
        starts where the encoders point, less the current offset.

        Raises
        ------
        ValueError
            If ``vd_v`` has not the shape (R,).
        """
        y = np.asarray(observation.vd_v, dtype=float)
        if y.shape != (self.runs,):
            raise ValueError(f'{type(self).__name__}.step: vd_v of shape ({self.runs},) '
                             f'expected, got {y.shape}')
        self.iteration += 1
        if self.iteration == 1:
            self.centre_rad = centre_from_pointing(
                np.asarray(observation.encoder_rad, dtype=float), self.offset_rad)
        return y

    def _action(self, command: np.ndarray) -> RobotAction:
        """The answer: the gimbal to ``command``, the scan offset relative to the centre."""
        return RobotAction(gimbal_command=command, tx_message=self._tx,
                           scan_offset_rad=command - self.centre_rad)
