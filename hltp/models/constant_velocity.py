"""Constant-velocity baseline: extrapolate the last 5 Hz history step.

Shape legend: B batch, T_h history steps, T_f future steps, M = 1 mode.

The velocity is ``(p_0 - p_{-1}) / 0.2 s`` from the last two history points
(the present and 0.2 s before), so the k-th future point (k = 1..T_f, also at
5 Hz) is ``p_0 + k * (p_0 - p_{-1})``. The forecast has one mode and no maneuver
probabilities; its Gaussian is a fixed isotropic ``sigma_m`` (the baseline has no
uncertainty model, so its NLL says nothing and is not reported for it).

>>> import torch
>>> from hltp.data.batch import TrajBatch
>>> hist = torch.tensor([[[0.0, -2.0], [0.1, -1.0], [0.0, 0.0]]])  # (1, 3, 2)
>>> ConstantVelocity(fut_steps=3).predict_means(hist)[0, 0]  # (T_f, 2)
tensor([[-0.1000,  1.0000],
        [-0.2000,  2.0000],
        [-0.3000,  3.0000]])
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from hltp.data.batch import TrajBatch
from hltp.models.output import Prediction


class ConstantVelocity(nn.Module):
    """Predicts ``p_0 + k * (p_0 - p_{-1})``; no parameters."""

    def __init__(self, fut_steps: int = 25, sigma_m: float = 1.0) -> None:
        super().__init__()
        self.fut_steps = fut_steps
        self.sigma_m = sigma_m

    def predict_means(self, hist: Tensor) -> Tensor:
        """(B, 1, T_f, 2) mean trajectory from ``hist`` (B, T_h, 2)."""
        if hist.shape[1] < 2:
            raise ValueError("constant velocity needs at least 2 history points")
        step = hist[:, -1] - hist[:, -2]  # (B, 2) displacement per 0.2 s
        k = torch.arange(1, self.fut_steps + 1, dtype=hist.dtype, device=hist.device)  # (T_f,)
        means = hist[:, -1, None, :] + k[None, :, None] * step[:, None, :]  # (B, T_f, 2)
        return means[:, None]  # (B, 1, T_f, 2)

    def forward(self, batch: TrajBatch) -> Prediction:
        means = self.predict_means(batch.hist)  # (B, 1, T_f, 2)
        sigma = torch.full_like(means, self.sigma_m)  # (B, 1, T_f, 2)
        rho = torch.zeros_like(means[..., :1])  # (B, 1, T_f, 1)
        return Prediction(torch.cat([means, sigma, rho], dim=-1), None, None)
