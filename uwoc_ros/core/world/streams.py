"""Random streams per run, per robot and per purpose, from one seed.

Every stream is ``numpy.random.Generator(PCG64(SeedSequence(seed, spawn_key=(run, *key))))``,
which is exactly the generator of ``SeedSequence(seed).spawn(...)`` followed down the spawn
tree to (run, *key): a run's draws depend only on the seed and the run's index, never on which
other runs are in the batch, so any subset of runs recomputed alone (or in another process)
gives identical results (bit for bit: the world uses no BLAS products, whose rounding may
depend on the batch size). The generators of a batch are seeded at once (:func:`run_generators`:
numpy's SeedSequence mixing on arrays, the same states). Each stream draws a fixed number of
standard normals per step (independent of the state: the same draws for every agent), pre-drawn
in blocks of steps so that the Python loop over runs runs once per block, not per step. Step
draws are float32 (half the cost of float64; their 24-bit resolution is far below any noise
they scale), the draws at reset float64.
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


# numpy's SeedSequence (numpy/random/bit_generator.pyx): the hash and mix constants
_POOL_SIZE, _XSHIFT = 4, 16
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_MULT_L, _MIX_MULT_R = 0xCA01F9DD, 0x4973F715


class _PooledState(np.random.bit_generator.ISeedSequence):
    """A seed sequence whose state words were computed (:func:`_pcg64_words`): PCG64 seeds
    itself from them with numpy's own code."""

    def __init__(self, words: np.ndarray) -> None:
        self._words = words

    def generate_state(self, n_words, dtype=np.uint32):
        if n_words != 4 or np.dtype(dtype) != np.uint64:
            raise ValueError('_PooledState.generate_state: PCG64 words only (4, uint64)')
        return self._words.copy()


def _pcg64_words(seed: int, runs: np.ndarray, key: Sequence[int]) -> np.ndarray:
    """``SeedSequence(seed, spawn_key=(run, *key)).generate_state(4, np.uint64)`` for every
    run at once (R, 4): numpy's mixing (``mix_entropy``, ``generate_state``) on uint32
    arrays along the runs, for a seed and spawn key of one 32-bit word each."""
    runs = np.asarray(runs, dtype=np.uint32)
    entropy = [np.full(runs.shape, seed, np.uint32)] + [np.zeros_like(runs)] * (
        _POOL_SIZE - 1) + [runs] + [np.full(runs.shape, k, np.uint32) for k in key]
    hash_const = [np.uint32(_INIT_A)]

    def hashmix(value):
        value = value ^ hash_const[0]
        hash_const[0] = hash_const[0] * np.uint32(_MULT_A)
        value = value * hash_const[0]
        return value ^ (value >> np.uint32(_XSHIFT))

    def mix(x, y):
        result = np.uint32(_MIX_MULT_L) * x - np.uint32(_MIX_MULT_R) * y
        return result ^ (result >> np.uint32(_XSHIFT))

    pool = [hashmix(entropy[i]) for i in range(_POOL_SIZE)]
    for i_src in range(_POOL_SIZE):
        for i_dst in range(_POOL_SIZE):
            if i_src != i_dst:
                pool[i_dst] = mix(pool[i_dst], hashmix(pool[i_src]))
    for i_src in range(_POOL_SIZE, len(entropy)):
        for i_dst in range(_POOL_SIZE):
            pool[i_dst] = mix(pool[i_dst], hashmix(entropy[i_src]))
    state = np.empty((runs.size, 8), dtype=np.uint32)
    const = np.uint32(_INIT_B)
    for i_dst in range(8):
        value = pool[i_dst % _POOL_SIZE] ^ const
        const = const * np.uint32(_MULT_B)
        value = value * const
        state[:, i_dst] = value ^ (value >> np.uint32(_XSHIFT))
    return state.astype('<u4').view('<u8').astype(np.uint64)


def run_generators(seed: int, runs: Sequence[int], key: Sequence[int]
                   ) -> list[np.random.Generator]:
    """:func:`run_generator` of every run in ``runs``, the seed words of all of them computed
    at once (bit for bit numpy's: ``test_streams``); numpy's own SeedSequence where a value
    does not fit one 32-bit word."""
    runs = [int(run) for run in runs]
    values = [int(seed), *map(int, key)]
    if not runs or not all(0 <= v < 2 ** 32 for v in values + [min(runs), max(runs)]):
        return [run_generator(seed, run, key) for run in runs]
    with np.errstate(over='ignore'):
        words = _pcg64_words(values[0], np.asarray(runs), values[1:])
    return [np.random.Generator(np.random.PCG64(_PooledState(w))) for w in words]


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
            self._generators = run_generators(self._seed, self._runs, self._key)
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
