"""Sample batches for export checks and benchmarks: real ones where a prepared
dataset is given, otherwise synthetic batches that satisfy the batch contract
(:func:`hltp.data.synthetic.synthetic_batch`).

>>> batch, source = sample_batch(3, seed=1)
>>> source, len(repeat_to(batch, 7))
('synthetic', 7)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from hltp.data.batch import TrajBatch
from hltp.data.dataset import open_prepared
from hltp.data.synthetic import synthetic_batch
from hltp.errors import UserError


def data_samples(data_dir: str | Path, size: int, *, split: str = "test", seed: int = 0):
    """``(SampleSet, idx)``: ``size`` samples drawn without replacement from ``split``."""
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
