"""Visual pooling: the visual vectors weighted by the adaptive visual sector.

Shape legend: B batch, A agents (target + 39 grid cells), T history steps.

The paper's pooling is ``S~ = H (.) S``: the data pipeline computes the
speed-dependent sector weights ``H`` (``TrajBatch.visual_weight``); the model
applies them. Absent agents are zeroed here, so nothing downstream can read a
padded agent's features.

The result is in model units: each feature divided by ``VISUAL_SCALE``, a
typical magnitude of it, so no input reaches the first layers at a scale of
tens (a target 3 s back at 30 m/s sits 90 m behind): raw metres saturated the
encoders and cost most of a CPU training budget before learning began.

>>> import torch
>>> s = torch.ones(1, 2, 3, 4)
>>> h = torch.full((1, 2, 3), 0.5)
>>> mask = torch.tensor([[True, False]])
>>> pooled_visual(s, h, mask, use_weight=True)[0, :, 0].mul(100).round().tolist()
[[50.0, 5.0, 5.0, 50.0], [0.0, 0.0, 0.0, 0.0]]
>>> pooled_visual(s, h, mask, use_weight=False)[0, :, 0].mul(100).round().tolist()
[[100.0, 10.0, 10.0, 100.0], [0.0, 0.0, 0.0, 0.0]]
"""

from __future__ import annotations

import torch
from torch import Tensor

# Typical magnitudes of S's features (lateral m, longitudinal m, m/s, m/s^2) on NGSIM
# and the simulator: positions within a lane or two and a few car lengths, speeds and
# accelerations of the target or their differences.
VISUAL_SCALE = (1.0, 10.0, 10.0, 1.0)


def pooled_visual(visual: Tensor, weight: Tensor, agent_mask: Tensor, *, use_weight: bool) -> Tensor:
    """(B, A, T, 4) ``H * S`` (or ``S`` when ``use_weight`` is off) / ``VISUAL_SCALE``,
    zero for absent agents.

    ``visual`` (B, A, T, 4), ``weight`` (B, A, T), ``agent_mask`` (B, A) bool.
    """
    keep = agent_mask.to(visual.dtype)[:, :, None, None]  # (B, A, 1, 1)
    scaled = visual / torch.tensor(VISUAL_SCALE, dtype=visual.dtype, device=visual.device)
    if use_weight:
        return scaled * weight[..., None] * keep
    return scaled * keep
