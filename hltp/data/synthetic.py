"""Synthetic data that satisfies the batch contract, for checks, benchmarks and tests
without a prepared dataset: random scenes (:func:`synthetic_batch`) and an in-memory
sample set over one batch (:class:`MemorySampleSet`).

Shape legend as :mod:`hltp.data.batch`: B batch, T_h history steps, T_f future
steps, G grid cells, A agents.

>>> batch = synthetic_batch(3, seed=1)
>>> batch.hist.shape, batch.visual.shape, bool(batch.agent_mask[:, 0].all())
(torch.Size([3, 16, 2]), torch.Size([3, 40, 16, 4]), True)
>>> len(MemorySampleSet(batch).batch(np.array([0, 2])))
2
"""

from __future__ import annotations

import numpy as np
import torch

from hltp.data.batch import AGENTS, GRID_CELLS, STEP_S, TARGET_CELL, TrajBatch

HIST_STEPS = 16
FUT_STEPS = 25


def synthetic_batch(size: int, *, hist_steps: int = HIST_STEPS, fut_steps: int = FUT_STEPS,
                    n_lat: int = 3, n_lon: int = 2, seed: int = 0, occupancy: float = 0.4) -> TrajBatch:
    """``size`` random scenes: straight driving at 5-30 m/s, random neighbours.

    Every absent agent's features are zero, the target is at the origin at the
    present and agent 0's S positions are its history, as the data pipeline
    delivers them (the streaming step reads the target's position from S).

    >>> b = synthetic_batch(2)
    >>> bool((b.visual[:, 0, :, :2] == b.hist).all())
    True
    """
    g = torch.Generator().manual_seed(seed)
    nbr_mask = torch.rand(size, GRID_CELLS, generator=g) < occupancy
    nbr_mask[:, TARGET_CELL] = False
    agent_mask = torch.cat([torch.ones(size, 1, dtype=torch.bool), nbr_mask], dim=1)  # (B, A)
    present = agent_mask[:, :, None, None].float()  # (B, A, 1, 1)
    speed = 5.0 + 25.0 * torch.rand(size, 1, generator=g)  # (B, 1) m/s
    before = torch.arange(hist_steps - 1, -1, -1.0) * STEP_S  # (T_h,) seconds before the present
    hist = torch.stack([0.1 * torch.randn(size, hist_steps, generator=g), -speed * before], dim=-1)
    hist[:, -1] = 0.0
    ahead = torch.arange(1.0, fut_steps + 1) * STEP_S  # (T_f,)
    fut = torch.stack([0.1 * torch.randn(size, fut_steps, generator=g).cumsum(1), speed * ahead], dim=-1)
    nbr_hist = 20.0 * torch.randn(size, GRID_CELLS, hist_steps, 2, generator=g) * present[:, 1:]
    visual = torch.randn(size, AGENTS, hist_steps, 4, generator=g) * present  # (B, A, T_h, 4)
    visual[:, 0, :, :2] = hist
    return TrajBatch(
        hist=hist,
        fut=fut,
        fut_mask=torch.ones(size, fut_steps),
        nbr_hist=nbr_hist,
        nbr_mask=nbr_mask,
        visual=visual,
        visual_weight=torch.rand(size, AGENTS, hist_steps, generator=g) * present[..., 0],
        context=torch.randn(size, AGENTS, hist_steps, 2, generator=g) * present,
        agent_mask=agent_mask,
        lat=torch.randint(0, n_lat, (size,), generator=g),
        lon=torch.randint(0, n_lon, (size,), generator=g),
    )


class MemorySampleSet:
    """The SampleSet interface (``len``, ``batch(idx)``) over one in-memory TrajBatch."""

    def __init__(self, batch: TrajBatch) -> None:
        self.data = batch

    def __len__(self) -> int:
        return len(self.data)

    def batch(self, idx: np.ndarray) -> TrajBatch:
        return self.data.index(torch.as_tensor(np.asarray(idx), dtype=torch.long))
