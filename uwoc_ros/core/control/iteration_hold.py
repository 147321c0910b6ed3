"""An agent designed for a longer iteration run at its own iteration on a faster world.

The anchor's baselines (``control.anchor``, ``control.extremum_seeking``) count their scan
schedule, gains, integral and high-pass window in iterations of 0.5 s. On a world of sample
period T with 0.5 s = D T (``config/field.yaml``: T = 0.1 s, D = 5) their best user runs them
as designed, at their own iteration (docs/field.md, "The baselines on field.yaml"):

* the wrapped agent answers every D-th sample (k = 0, D, 2D, ...), its command is held in
  the D - 1 samples in between (position mode: the servo flies to it and stays);
* the Vd it gets at k = mD (m >= 1) is the mean of the D samples of its last iteration
  (k - D + 1 .. k, all taken under the command it gave at k - D), at k = 0 the first sample;
  a non-finite sample makes the mean non-finite (the agent rejects and counts it);
* ``vd_offset_v`` (the calibrated dark level: ambient and dark current through the TIA, the
  part of Vd that is not the other's LED) is subtracted from that mean, for an agent whose
  model has no offset (the anchor's EKF, y = x1 g(psi));
* the rest of the observation (encoders, message, validity) is that of sample k, the step
  index its iteration m and the time t_k.

D = 1 (the world's period is the agent's) passes every observation through unchanged: the
wrapped agent's figures are bit-identical to the bare agent's (test_iteration_hold).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from uwoc_ros.core.world.robot_io import RobotAction, RobotObservation

#: Relative tolerance of "the agent's iteration is a whole number of world samples".
RATIO_RTOL = 1e-9


def iteration_ratio(iteration_s: float, sample_period_s: float) -> int | None:
    """D with ``iteration_s`` = D ``sample_period_s`` (D >= 1 whole), or None."""
    if not (sample_period_s > 0 and iteration_s > 0):
        return None
    ratio = iteration_s / sample_period_s
    whole = round(ratio)
    if whole >= 1 and math.isclose(ratio, whole, rel_tol=RATIO_RTOL):
        return int(whole)
    return None


class IterationHoldAgent:
    """``robot_io.Agent`` that runs ``inner`` every ``ratio``-th sample (see the module).

    Attributes
    ----------
    inner : robot_io.Agent
        The wrapped agent (its attributes are reachable through this one).
    ratio : int
        D, world samples per iteration of the wrapped agent.
    vd_offset_v : float
        Subtracted from the Vd the wrapped agent gets (0: Vd as measured).
    """

    def __init__(self, inner, ratio: int, vd_offset_v: float = 0.0) -> None:
        if int(ratio) != ratio or ratio < 1:
            raise ValueError(f'IterationHoldAgent: ratio must be a whole number >= 1, '
                             f'got {ratio!r}')
        self.inner = inner
        self.ratio = int(ratio)
        if not math.isfinite(vd_offset_v):
            raise ValueError(f'IterationHoldAgent: vd_offset_v must be finite, got '
                             f'{vd_offset_v!r}')
        self.vd_offset_v = float(vd_offset_v)
        self.command_mode = inner.command_mode
        self._vd_sum: np.ndarray | None = None
        self._held: RobotAction | None = None
        self._sample = 0

    def __getattr__(self, name: str):
        if name == 'inner':                  # not yet set (copy/unpickle): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self, runs: int, seed: np.random.SeedSequence | None = None) -> None:
        """Start ``runs`` new runs of the wrapped agent."""
        self.inner.reset(runs, seed)
        self._vd_sum = np.zeros(runs)
        self._held = None
        self._sample = 0

    def step(self, observation: RobotObservation) -> RobotAction:
        """The wrapped agent's answer at its iteration, else its last command held."""
        k = self._sample
        self._sample += 1
        if self.ratio == 1 and self.vd_offset_v == 0.0:
            return self.inner.step(observation)
        vd = np.asarray(observation.vd_v, dtype=float)
        if k == 0:
            mean = vd
        else:
            self._vd_sum = self._vd_sum + vd
            if k % self.ratio:
                return self._held
            mean = self._vd_sum / self.ratio
            self._vd_sum = np.zeros_like(self._vd_sum)
        inner_observation = dataclasses.replace(observation, step=k // self.ratio,
                                                vd_v=mean - self.vd_offset_v)
        self._held = self.inner.step(inner_observation)
        return self._held
