"""The bivariate-Gaussian density of a forecast: one definition for losses, metrics and plots.

Shape legend: ``...`` any leading axes (e.g. B, M, T_f). A trajectory tensor's
last axis is ``(mu_x, mu_y, sigma_x, sigma_y, rho)``
(:data:`hltp.models.output.MU_X` ...).

With ``ux = (x - mu_x) / sigma_x``, ``uy = (y - mu_y) / sigma_y`` and
``q = 1 - rho^2``::

    z        = ux^2 + uy^2 - 2 rho ux uy
    log p(y) = -(log(2 pi) + log sigma_x + log sigma_y + 1/2 log q + z / (2 q))

Sigmas are floored at :data:`SIGMA_MIN` and ``|rho|`` capped at :data:`RHO_MAX`,
so the density stays finite whatever a model emits (CS-LSTM's authors' ``tanh``
correlation reaches exactly 1 in float32); ``q`` is formed as
``(1 - rho)(1 + rho)``, which keeps its relative precision near ``|rho| = 1``.
The computation runs in the inputs' dtype: metrics pass float64.

>>> import torch
>>> traj = torch.tensor([0.0, 0.0, 1.0, 1.0, 0.0])
>>> round(-bivariate_log_prob(traj, torch.tensor([0.0, 0.0])).item(), 4)   # log(2 pi)
1.8379
>>> torch.isfinite(bivariate_log_prob(torch.tensor([0.0, 0.0, 1.0, 1.0, 1.0]), torch.zeros(2))).item()
True
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from hltp.models.output import MU_X, MU_Y, RHO, SIGMA_X, SIGMA_Y

LOG_2PI = math.log(2.0 * math.pi)
# Floors that keep the density finite when a model drives sigma to 0 or |rho| to 1.
SIGMA_MIN = 1e-6
RHO_MAX = 1.0 - 1e-6


def bivariate_log_prob(traj: Tensor, target: Tensor) -> Tensor:
    """Log-density of ``target`` (..., 2) under the Gaussians ``traj`` (..., 5) -> (...)."""
    sx = traj[..., SIGMA_X].clamp_min(SIGMA_MIN)
    sy = traj[..., SIGMA_Y].clamp_min(SIGMA_MIN)
    rho = traj[..., RHO].clamp(-RHO_MAX, RHO_MAX)
    ux = (target[..., 0] - traj[..., MU_X]) / sx
    uy = (target[..., 1] - traj[..., MU_Y]) / sy
    q = (1.0 - rho) * (1.0 + rho)
    z = ux * ux + uy * uy - 2.0 * rho * ux * uy
    return -(LOG_2PI + torch.log(sx) + torch.log(sy) + 0.5 * torch.log(q) + 0.5 * z / q)
