"""Small spiking networks that energy tests count by hand."""

from __future__ import annotations

from torch import nn

import fasnn


class SpikesIntoLinear(nn.Module):
    """FASNN (features -> hidden, no Fourier feature) whose spike train drives Linear(hidden, outputs):
    every synaptic operation after the first layer is spike-driven."""

    def __init__(self, features: int, hidden: int, outputs: int) -> None:
        super().__init__()
        self.snn = fasnn.FASNN(features, hidden, fourier=False)
        self.readout = nn.Linear(hidden, outputs)

    def forward(self, x):
        return self.readout(self.snn(x).spikes)
