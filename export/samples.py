"""Sample batches for export checks and benchmarks: real ones where a prepared
dataset is given, otherwise synthetic batches that satisfy the batch contract.

Shape legend as :mod:`hltp.data.batch`: B batch, T_h history steps, T_f future
steps, G grid cells, A agents.

>>> batch = synthetic_batch(3, seed=1)
>>> batch.hist.shape, batch.visual.shape, bool(batch.agent_mask[:, 0].all())
(torch.Size([3, 16, 2]), torch.Size([3, 40, 16, 4]), True)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from hltp.data.batch import AGENTS, GRID_CELLS, TARGET_CELL, TrajBatch
from hltp.errors import UserError

HIST_STEPS = 16
FUT_STEPS = 25
STEP_S = 0.2  # 5 Hz


def synthetic_batch(size: int, *, hist_steps: int = HIST_STEPS, fut_steps: int = FUT_STEPS,
                    seed: int = 0, occupancy: float = 0.4) -> TrajBatch:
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
        lat=torch.randint(0, 3, (size,), generator=g),
        lon=torch.randint(0, 2, (size,), generator=g),
    )


def data_samples(data_dir: str | Path, size: int, *, split: str = "test", seed: int = 0):
    """``(SampleSet, idx)``: ``size`` samples drawn without replacement from ``split``."""
    from hltp.data.dataset import open_prepared

    samples = open_prepared(data_dir).split(split)
    if len(samples) == 0:
        raise UserError(f"{data_dir}: split {split!r} has no samples")
    rng = np.random.default_rng(seed)
    return samples, np.sort(rng.choice(len(samples), size=min(size, len(samples)), replace=False))


def data_batch(data_dir: str | Path, size: int, *, split: str = "test", seed: int = 0) -> TrajBatch:
    """``size`` samples drawn without replacement from a prepared dataset's ``split``."""
    samples, idx = data_samples(data_dir, size, split=split, seed=seed)
    return samples.batch(idx)


def sample_batch(size: int, data_dir: str | Path | None = None, *, split: str = "test",
                 seed: int = 0) -> tuple[TrajBatch, str]:
    """Real samples from ``data_dir`` when given, else synthetic ones; and which it was."""
    if data_dir is not None:
        return data_batch(data_dir, size, split=split, seed=seed), f"{data_dir} ({split})"
    return synthetic_batch(size, seed=seed), "synthetic"


def model_hist_steps(model: torch.nn.Module, available: int) -> int:
    """History steps ``model`` reads: its config's ``hist_steps`` (the student's 8), else
    all ``available``; a graph takes exactly these."""
    steps = getattr(getattr(model, "cfg", None), "hist_steps", None)
    return available if steps is None else min(int(steps), available)


def repeat_to(batch: TrajBatch, size: int) -> TrajBatch:
    """``batch`` tiled (or cut) to exactly ``size`` samples."""
    reps = -(-size // len(batch))
    return TrajBatch.cat([batch] * reps).index(slice(0, size))
