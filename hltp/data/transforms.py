"""History transforms for the paper's robustness inputs.

**Missing data** (HLTP++'s t_m in {0.4, 0.8, ..., 2.4} s): ``with_missing``
removes ``n = t_m / 0.2 s`` consecutive 5 Hz history steps immediately before
the present, i.e. steps ``T_h-1-n .. T_h-2`` (0-based, the present is
``T_h-1``), and fills them by linear interpolation in time between the last
observed step before the gap (``T_h-2-n``) and the present. The present and
the first point always stay, so ``n <= T_h - 2`` (2.8 s for 16 steps). A gap
just before the present is the hard case for a predictor (the most recent
motion is lost) and the same gap is taken for every sample, so results are
reproducible. Every history field of the batch (positions, S, H, M) is
interpolated the same way, as if those frames had been re-estimated from the
interpolated tracks.

**Half history** (HLTP++(h), 1.5 s): ``batch.last_steps(8)``.

>>> list(missing_steps(0.4, 16)), list(missing_steps(2.4, 16))[:2]
([13, 14], [3, 4])
"""

from __future__ import annotations

import dataclasses

import torch

from hltp.data.batch import HISTORY_FIELDS, STEP_S, TrajBatch
from hltp.errors import UserError

MISSING_SECONDS = (0.4, 0.8, 1.2, 1.6, 2.0, 2.4)  # the paper's t_m values


def missing_steps(seconds: float, hist_steps: int) -> range:
    """The history step indices that ``seconds`` of missing data remove."""
    n = round(seconds / STEP_S)
    if seconds < 0 or abs(n * STEP_S - seconds) > 1e-6:
        raise UserError(f"--missing {seconds}: must be a non-negative multiple of {STEP_S} s")
    if n > hist_steps - 2:
        raise UserError(f"--missing {seconds}: at most {(hist_steps - 2) * STEP_S:.1f} s of a "
                        f"{hist_steps}-step history can be missing (the first point and the present stay)")
    return range(hist_steps - 1 - n, hist_steps - 1)


def _fill_gap(t: torch.Tensor, axis: int, gap: range) -> torch.Tensor:
    n = len(gap)
    before = t.narrow(axis, gap.start - 1, 1)
    present = t.narrow(axis, gap.stop, 1)
    shape = [1] * t.dim()
    shape[axis] = n
    w = (torch.arange(1, n + 1, dtype=t.dtype, device=t.device) / (n + 1)).view(shape)
    filled = before + (present - before) * w
    return torch.cat([t.narrow(axis, 0, gap.start), filled,
                      t.narrow(axis, gap.stop, t.shape[axis] - gap.stop)], axis)


def with_missing(batch: TrajBatch, seconds: float) -> TrajBatch:
    """``batch`` with ``seconds`` of history before the present linearly interpolated."""
    gap = missing_steps(seconds, batch.hist_steps)
    if len(gap) == 0:
        return batch
    changes = {name: _fill_gap(getattr(batch, name), axis, gap) for name, axis in HISTORY_FIELDS.items()}
    return dataclasses.replace(batch, **changes)
