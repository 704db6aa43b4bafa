"""Recurrent spiking trajectory decoder: FA-SNN spikes in, leaky-integrator voltages out.

Shape legend: B batch, F encoding features, K maneuver one-hot width, M'
modes decoded, D spiking neurons, T_f future steps (one spiking step each).

    I   = W_e enc + W_c code_m                       (B, M', D)  once, held every step
    s_t = FA-SNN(I + R s_{t-1})                      (B M', D)   spikes, fasnn.RecurrentFASNN
    v_t = beta v_{t-1} + W_o s_t + b_o               (B M', 5)   fasnn.LeakyReadout, no spikes
    raw[..., t, :] = v_t

Between the cell and the readout only spikes travel, so both the recurrent and
the readout synapses are synaptic operations (spikes x fan-out); the readout
never fires, the usual way to read a regression target from an SNN. The
input current is the encoding's product once per sample plus the maneuver
code's synapse (as in :mod:`hltp.models.decoder_oneshot`); it is held for all
T_f steps, as the LSTM decoder is fed the same vector every step.

>>> import torch
>>> body = SpikingTrajectory(8, 5, hidden=16, fut_steps=25)
>>> body(torch.randn(3, 8), torch.eye(5)[None, :2]).shape
torch.Size([3, 2, 25, 5])
"""

from __future__ import annotations

import fasnn
import torch
from torch import Tensor, nn

OUTPUTS = 5  # mu_x, mu_y, sigma_x, sigma_y, rho (raw)


class SpikingTrajectory(nn.Module):
    """``(enc (B, F), codes (B | 1, M', K) or None) -> raw (B, M', T_f, 5)``."""

    def __init__(self, in_features: int, code_width: int, *, hidden: int, fut_steps: int) -> None:
        super().__init__()
        self.fut_steps = fut_steps
        self.cell = fasnn.RecurrentFASNN(in_features, hidden)
        self.code_in = nn.Linear(code_width, hidden, bias=False) if code_width else None
        # eta = 4 steps (beta = 0.78): the readout keeps a short memory of the spikes.
        self.readout = fasnn.LeakyReadout(hidden, OUTPUTS, eta=4.0, learn_beta=True)

    def forward(self, enc: Tensor, codes: Tensor | None) -> Tensor:
        current = self.cell.synapse(enc)[:, None]  # (B, 1, D)
        if codes is not None:
            current = current + self.code_in(codes)  # (B, M', D)
        b, m = enc.shape[0], current.shape[1]
        current = current.expand(b, m, -1).reshape(b * m, -1)  # (B M', D)
        state = self.cell.init_state(b * m)
        spikes = []
        for _ in range(self.fut_steps):
            spike, _, state = self.cell.step_current(current, state)
            spikes.append(spike)
        v = self.readout(torch.stack(spikes))  # (T_f, B M', 5)
        return v.permute(1, 0, 2).reshape(b, m, self.fut_steps, OUTPUTS)  # (B, M', T_f, 5)
