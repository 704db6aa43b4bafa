"""The missing-data transform (the paper's t_m experiment): which history steps it
replaces and how it interpolates them, on hand-made batches."""

from __future__ import annotations

import pytest
import torch

from hltp.data.batch import TrajBatch
from hltp.data.transforms import MISSING_SECONDS, with_missing
from hltp.errors import UserError


def _batch_from_hist(hist: torch.Tensor) -> TrajBatch:
    b, t = hist.shape[:2]
    lin = torch.arange(t, dtype=torch.float32)
    return TrajBatch(
        hist=hist, fut=torch.zeros(b, 25, 2), fut_mask=torch.ones(b, 25),
        nbr_hist=hist[:, None].repeat(1, 39, 1, 1), nbr_mask=torch.ones(b, 39, dtype=torch.bool),
        visual=torch.cat([hist, hist], -1)[:, None].repeat(1, 40, 1, 1),
        visual_weight=(0.5 + 0.01 * lin).repeat(b, 40, 1),
        context=hist[:, None].repeat(1, 40, 1, 1), agent_mask=torch.ones(b, 40, dtype=torch.bool),
        lat=torch.zeros(b, dtype=torch.long), lon=torch.zeros(b, dtype=torch.long))


def test_with_missing_is_exact_on_linear_motion():
    steps = torch.arange(16, dtype=torch.float32) - 15
    hist = torch.stack([0.1 * steps, 2.0 * steps], -1)[None].repeat(3, 1, 1)   # (3, 16, 2)
    b = _batch_from_hist(hist)
    for sec in MISSING_SECONDS:
        m = with_missing(b, sec)
        for field in ("hist", "nbr_hist", "visual", "visual_weight", "context"):
            torch.testing.assert_close(getattr(m, field), getattr(b, field), atol=1e-5, rtol=0)


def test_with_missing_interpolates_exactly_the_gap():
    steps = torch.arange(16, dtype=torch.float32)
    hist = torch.stack([steps ** 2, -steps ** 3], -1)[None]              # curved: gap visible
    b = _batch_from_hist(hist)
    m = with_missing(b, 1.2)                                             # 6 steps: 9..14
    changed = (m.hist != b.hist).any(-1)[0]
    assert torch.nonzero(changed).flatten().tolist() == list(range(9, 15))
    for k in range(9, 15):
        w = (k - 8) / 7
        torch.testing.assert_close(m.hist[0, k], (1 - w) * hist[0, 8] + w * hist[0, 15])
    assert torch.equal(m.hist[:, [0, 15]], b.hist[:, [0, 15]])
    assert with_missing(b, 0.0) is b
    assert m.last_steps(8).hist.shape == (1, 8, 2)                      # half history composes
    with pytest.raises(UserError):
        with_missing(b, 0.3)
    with pytest.raises(UserError):
        with_missing(b, 3.0)
