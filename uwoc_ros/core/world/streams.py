"""Random streams per run, per robot and per purpose, from one seed.

Every stream is ``numpy.random.Generator(PCG64(SeedSequence(seed, spawn_key=(run, *key))))``,
which is exactly the generator of ``SeedSequence(seed).spawn(...)`` followed down the spawn
tree to (run, *key): a run's draws depend only on the seed and the run's index, never on which
other runs are in the batch, so any subset of runs recomputed alone (or in another process)
gives identical results (bit for bit: the world uses no BLAS products, whose rounding may
depend on the batch size). Each stream draws a fixed number of standard normals per step
(independent of the state: the same draws for every agent), pre-drawn in blocks of steps so
that the Python loop over runs runs once per block, not per step. Step draws are float32
(half the cost of float64; their 24-bit resolution is far below any noise they scale), the
draws at reset float64.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Spawn-key slots below a run: robot A, robot B, and draws shared by both.
ROBOT_A, ROBOT_B, SHARED = 0, 1, 2
#: Purposes below a robot (or SHARED).
MOTION, SENSORS, RECEIVER, BUBBLES, INITIAL = 0, 1, 2, 3, 4
DEFAULT_BLOCK_STEPS = 128


def run_generator(seed: int, run: int, key: Sequence[int]) -> np.random.Generator:
    """The generator of stream ``key`` of run ``run``."""
    sequence = np.random.SeedSequence(int(seed), spawn_key=(int(run), *map(int, key)))
    return np.random.Generator(np.random.PCG64(sequence))


class NormalStream:
    """``width`` standard normals per run and step, from one generator per run.

    Parameters
    ----------
    seed : int
    run_indices : sequence of int
        Global indices of the runs in this batch.
    key : sequence of int
        The stream below each run, e.g. ``(ROBOT_A, SENSORS)``.
    width : int
        Normals per step (0: the stream draws nothing).
    block_steps : int
        Steps pre-drawn per refill.
    """

    def __init__(self, seed: int, run_indices: Sequence[int], key: Sequence[int], width: int,
                 block_steps: int = DEFAULT_BLOCK_STEPS) -> None:
        self.width = int(width)
        self.block_steps = int(block_steps)
        self._seed, self._key = seed, tuple(key)
        runs = np.asarray(list(run_indices), dtype=int)
        # a run index listed more than once (the points of a sweep batched as runs) draws from
        # one generator whose draws are repeated: the same numbers, drawn once
        unique, self._rows = np.unique(runs, return_inverse=True)
        self._repeated = unique.size < runs.size
        self._runs = list(unique) if self._repeated else list(runs)
        self._generators: list[np.random.Generator] | None = None
        self._block = np.empty((len(self._runs), self.block_steps, self.width),
                               dtype=np.float32)
        self._next = self.block_steps
        self._view = self._block

    @property
    def generators(self) -> list[np.random.Generator]:
        """One generator per distinct run, created on first use (width 0 needs none)."""
        if self._generators is None:
            self._generators = [run_generator(self._seed, run, self._key) for run in self._runs]
        return self._generators

    def initial(self, shape: Sequence[int]) -> np.ndarray:
        """Normals drawn once per run before any step, shape (R, *shape)."""
        draws = np.stack([gen.standard_normal(tuple(shape)) for gen in self.generators])
        return draws[self._rows] if self._repeated else draws

    def next(self) -> np.ndarray:
        """The next step's normals, shape (R, width), float32 (a view into the block, or
        into its rows repeated when run indices repeat)."""
        if self._next == self.block_steps:
            if self.width:
                for row, gen in enumerate(self.generators):
                    gen.standard_normal(out=self._block[row], dtype=np.float32)
            # repeated runs: the block's rows repeated once per refill, not at every step
            self._view = self._block[self._rows] if self._repeated else self._block
            self._next = 0
        draws = self._view[:, self._next]
        self._next += 1
        return draws
