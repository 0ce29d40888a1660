"""Counter-based Gaussian noise streams: the draws of step ``i`` depend on (key, i) only.

A stream is identified by a 128-bit Philox key (made from a seed and a spawn key through numpy
``SeedSequence``: :func:`stream_key`). Steps are grouped in blocks of :data:`NOISE_BLOCK`;
block ``b`` is drawn from a fresh ``Philox(key, counter=b * 2**128)`` (the block index sits in
the counter's third word, so blocks never overlap), and step ``i``'s ``n`` standard normals
are row ``i mod NOISE_BLOCK`` of block ``i // NOISE_BLOCK``. A run split at any step,
resumed from a checkpoint, or run beside other streams in any batch therefore draws the same
numbers. This module is a leaf.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from metachron.types import FloatArray

#: Largest noise intensity ``D`` accepted, in Eq. 1 and in the phase model (a typo guard).
MAX_NOISE = 1e3
#: Steps per block of draws (part of the streams' definition: do not change).
NOISE_BLOCK = 256


def stream_key(seed: int, *spawn_key: int) -> NDArray[np.uint64]:
    """The Philox key ``SeedSequence(seed, spawn_key=spawn_key).generate_state(2, uint64)``."""
    ss = np.random.SeedSequence(int(seed), spawn_key=tuple(int(k) for k in spawn_key))
    return np.asarray(ss.generate_state(2, dtype=np.uint64), dtype=np.uint64)


def _block(key: NDArray[np.uint64], block: int, n: int) -> FloatArray:
    bitgen = np.random.Philox(key=key, counter=int(block) << 128)
    out: FloatArray = np.random.Generator(bitgen).standard_normal((NOISE_BLOCK, n))
    return out


def standard_increments(keys: ArrayLike, start: int, n_steps: int, n: int) -> FloatArray:
    """Standard normals of steps ``start .. start + n_steps - 1`` of several streams.

    Parameters
    ----------
    keys
        Philox keys (:func:`stream_key`), shape ``(streams, 2)``.
    start, n_steps
        First step index (``>= 0``) and number of steps.
    n
        Draws per stream and step.

    Returns
    -------
    numpy.ndarray
        Shape ``(n_steps, streams, n)``.
    """
    k = np.asarray(keys, dtype=np.uint64).reshape(-1, 2)
    out = np.empty((n_steps, k.shape[0], n))
    if n_steps <= 0:
        return out
    first, last = start // NOISE_BLOCK, (start + n_steps - 1) // NOISE_BLOCK
    for b in range(first, last + 1):
        lo = max(start, b * NOISE_BLOCK)
        hi = min(start + n_steps, (b + 1) * NOISE_BLOCK)
        for s in range(k.shape[0]):
            out[lo - start:hi - start, s] = _block(k[s], b, n)[lo - b * NOISE_BLOCK:
                                                              hi - b * NOISE_BLOCK]
    return out


#: Steps per chunk that :class:`NoiseSource` holds at a time (not part of the streams'
#: definition: a block drawn chunk by chunk is the same numbers as drawn at once).
NOISE_CHUNK = 16


class NoiseSource:
    """Step-indexed standard normals of several streams, drawn a chunk of steps at a time.

    ``at(i)`` is row ``i`` of :func:`standard_increments` (shape ``(streams, n)``), whatever
    the order in which steps are asked for. Each stream's generator stays positioned inside
    its current block, and the draws of a block are made :data:`NOISE_CHUNK` steps at a time
    (a generator's consecutive draws are the numbers of one draw of their total size), so only
    two chunks are held: ``2 * NOISE_CHUNK * streams * n`` numbers instead of a whole block's
    ``NOISE_BLOCK * streams * n`` (2.7 GB for a 128 x 128 carpet of 80 grid points). Asking
    for a step behind the current chunk (other than the previous chunk) restarts its block.
    """

    def __init__(self, keys: ArrayLike, n: int) -> None:
        self.keys = np.asarray(keys, dtype=np.uint64).reshape(-1, 2)
        self.n = int(n)
        self._block_index = -1
        self._generators: list[np.random.Generator] = []
        self._next_chunk = 0  # index within the block of the chunk the generators draw next
        self._chunks: dict[int, FloatArray] = {}  # global chunk index -> (chunk, streams, n)

    def _start_block(self, block: int) -> None:
        self._generators = [np.random.Generator(np.random.Philox(key=k, counter=block << 128))
                            for k in self.keys]
        self._block_index, self._next_chunk = block, 0

    def _draw_chunk(self) -> FloatArray:
        out = np.empty((NOISE_CHUNK, self.keys.shape[0], self.n))
        for s, gen in enumerate(self._generators):
            out[:, s] = gen.standard_normal((NOISE_CHUNK, self.n))
        self._next_chunk += 1
        return out

    def _chunk(self, chunk: int) -> FloatArray:
        if chunk in self._chunks:
            return self._chunks[chunk]
        per_block = NOISE_BLOCK // NOISE_CHUNK
        block, within = divmod(chunk, per_block)
        if block != self._block_index or within < self._next_chunk:
            self._start_block(block)
        while self._next_chunk < within:  # skip to the chunk (draws discarded)
            self._draw_chunk()
        drawn = self._draw_chunk()
        self._chunks = {k: v for k, v in self._chunks.items() if k == chunk - 1}
        self._chunks[chunk] = drawn
        return drawn

    def at(self, step: int) -> FloatArray:
        """The draws of step ``step``, shape ``(streams, n)``."""
        chunk = step // NOISE_CHUNK
        return self._chunk(chunk)[step - chunk * NOISE_CHUNK]
