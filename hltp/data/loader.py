"""Training batches from a SampleSet: seeded per-epoch shuffling, sharded across ranks.

The order of epoch ``e`` depends only on ``(seed, e)``, never on global RNG
state, so a resumed run replays exactly the batches an uninterrupted run would
see, and may skip the ones it has already trained on (``start``).

Sharding follows ``torch.utils.data.DistributedSampler``: the shuffled order is
padded by repeating its head to a multiple of ``world`` and rank ``r`` takes
every ``world``-th index from ``r``. With a per-rank batch of ``b``, step ``k``
of all ranks together covers exactly positions ``k*b*world ... (k+1)*b*world - 1``
of the shuffled order, i.e. the same samples one process would see with a batch
of ``b * world``.

>>> epoch_order(6, seed=0, epoch=0, rank=0, world=1).tolist() == sorted(
...     epoch_order(6, seed=0, epoch=0, rank=0, world=1).tolist())
False
>>> a = epoch_order(5, seed=1, epoch=2, rank=0, world=2)
>>> b = epoch_order(5, seed=1, epoch=2, rank=1, world=2)
>>> len(a), len(b), sorted(set(a.tolist()) | set(b.tolist()))
(3, 3, [0, 1, 2, 3, 4])
"""

from __future__ import annotations

import math
from typing import Iterator

import numpy as np

from hltp.data.batch import TrajBatch


def epoch_order(n: int, *, seed: int, epoch: int, rank: int = 0, world: int = 1,
                shuffle: bool = True) -> np.ndarray:
    """Positions ``0..n-1`` in rank ``rank``'s order for ``epoch``."""
    order = np.random.default_rng([seed, epoch]).permutation(n) if shuffle else np.arange(n)
    total = math.ceil(n / world) * world
    if total > n:  # pad by repetition so every rank gets the same number of samples
        order = np.concatenate([order, order[: total - n]])
    return order[rank::world]


def subsample(n: int, limit: int, seed: int) -> np.ndarray:
    """Sorted positions of a seeded random subset of ``limit`` of ``n`` samples (all if 0)."""
    if limit <= 0 or limit >= n:
        return np.arange(n)
    return np.sort(np.random.default_rng([seed, 7919]).choice(n, size=limit, replace=False))


class EpochBatches:
    """The batches of one epoch for one rank: ``len()`` steps, iteration from ``start``."""

    def __init__(self, samples, indices: np.ndarray, batch_size: int, *, seed: int, epoch: int,
                 rank: int = 0, world: int = 1, shuffle: bool = True) -> None:
        self.samples = samples
        self.batch_size = batch_size
        positions = epoch_order(len(indices), seed=seed, epoch=epoch, rank=rank, world=world,
                                shuffle=shuffle)
        self.order = np.asarray(indices)[positions]

    def __len__(self) -> int:
        return math.ceil(len(self.order) / self.batch_size)

    def iterate(self, start: int = 0) -> Iterator[TrajBatch]:
        """Batches ``start, start + 1, ...`` of this epoch."""
        for k in range(start, len(self)):
            yield self.samples.batch(self.order[k * self.batch_size:(k + 1) * self.batch_size])


def iter_batches(samples, batch_size: int, indices: np.ndarray | None = None) -> Iterator[TrajBatch]:
    """Batches of ``samples`` in order (``indices`` selects a subset, e.g. a rank's shard)."""
    if indices is None:
        indices = np.arange(len(samples))
    for start in range(0, len(indices), batch_size):
        yield samples.batch(indices[start:start + batch_size])
