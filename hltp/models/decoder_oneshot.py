"""One-shot trajectory decoder: every mode's whole future in one pass, no recurrence.

Shape legend: B batch, F encoding features, K maneuver one-hot width, M'
modes decoded (all M, or 1 per sample on the training path), D hidden width,
T_f future steps, R temporal basis functions.

    h   = act(W_e enc + W_c code_m)            (B, M', D)   W_e enc once per sample
    h   = act(W_h h + b_h)                     (B, M', D)
    raw = W_o h + b_o                          (B, M', T_f * 5)                basis = 0
    raw = C(h) . Phi                           (B, M', 5, R) x (R, T_f)        basis = R > 0

The maneuver code enters as its own synapse added to the encoding's, which is
the concatenation ``[enc | code]`` of the LSTM decoder written so that the
encoding's product runs once per sample, not once per mode. With ``basis = R``
each of the 5 output channels is a mix of R learned temporal basis functions
``Phi`` (R, T_f), initialised to the first R cosines of a DCT-II, so the
per-mode output costs ``D * 5 R + 5 R T_f`` MACs instead of ``D * 5 T_f``.

>>> import torch
>>> body = OneShotTrajectory(8, 5, hidden=16, fut_steps=25, basis=4)
>>> body(torch.randn(3, 8), torch.eye(5)[None, :2]).shape
torch.Size([3, 2, 25, 5])
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

OUTPUTS = 5  # mu_x, mu_y, sigma_x, sigma_y, rho (raw)
SLOPE = 0.1  # leaky ReLU slope of the hidden layers


def dct_basis(functions: int, steps: int) -> Tensor:
    """(R, T) the first ``functions`` DCT-II cosines over ``steps`` steps, unit norm.

    >>> b = dct_basis(3, 8)
    >>> [round(float(v), 4) for v in (b @ b.t()).diagonal()]
    [1.0, 1.0, 1.0]
    """
    t = torch.arange(steps, dtype=torch.float32) + 0.5  # (T,)
    r = torch.arange(functions, dtype=torch.float32)[:, None]  # (R, 1)
    basis = torch.cos(math.pi * r * t / steps)  # (R, T)
    return basis / basis.norm(dim=1, keepdim=True)


class OneShotTrajectory(nn.Module):
    """``(enc (B, F), codes (B | 1, M', K) or None) -> raw (B, M', T_f, 5)``."""

    def __init__(self, in_features: int, code_width: int, *, hidden: int, fut_steps: int, basis: int = 0) -> None:
        super().__init__()
        if basis < 0 or basis > fut_steps:
            raise ValueError(f"oneshot basis must be 0 (none) or 1..{fut_steps} functions, got {basis}")
        self.fut_steps = fut_steps
        self.enc_in = nn.Linear(in_features, hidden)
        self.code_in = nn.Linear(code_width, hidden, bias=False) if code_width else None
        self.hidden = nn.Linear(hidden, hidden)
        if basis:
            self.coef = nn.Linear(hidden, OUTPUTS * basis)
            self.basis = nn.Parameter(dct_basis(basis, fut_steps))  # (R, T_f)
        else:
            self.out = nn.Linear(hidden, fut_steps * OUTPUTS)

    def forward(self, enc: Tensor, codes: Tensor | None) -> Tensor:
        h = self.enc_in(enc)[:, None]  # (B, 1, D)
        if codes is not None:
            h = h + self.code_in(codes)  # (B, M', D): one synapse per maneuver code
        h = F.leaky_relu(self.hidden(F.leaky_relu(h, SLOPE)), SLOPE)  # (B, M', D)
        b, m, _ = h.shape
        if hasattr(self, "basis"):
            coef = self.coef(h).view(b, m, OUTPUTS, -1)  # (B, M', 5, R)
            return (coef @ self.basis).transpose(-1, -2)  # (B, M', T_f, 5)
        return self.out(h).view(b, m, self.fut_steps, OUTPUTS)  # (B, M', T_f, 5)
