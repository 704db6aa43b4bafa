"""``RecurrentFASNN``: a spiking cell whose spikes feed back through a recurrent synapse.

Shape legend: T steps, B batch, F input features, H neurons.

Per step, with ``W`` the input synapse and ``R`` the recurrent one (no bias):

    I_t = W x_t + b + R s_{t-1}         (s_0 = 0)
    then :func:`fasnn.functional.leaky_step` (leak, fire, soft reset)

The recurrent term is a product with a binary spike vector, so on spiking
hardware it costs one accumulate per spike and target (a synaptic operation),
and an operation counter that detects spike operands sees it so.

Three ways to run, all through ``cell.neuron`` once per step (so forward
hooks on the :class:`~fasnn.AdaptiveLeaky` see every step):

* ``cell(x)`` on a sequence ``x`` (T, B, F) from the rest state, or on one
  input ``x`` (B, F) held for ``steps`` steps (its synaptic current is
  computed once): :class:`RecurrentOutput` ``(spikes (T, B, H), voltage (T, B, H))``;
* ``cell.step(x_t, state)`` with ``x_t`` (B, F);
* ``cell.step_current(current, state)`` with the feed-forward current
  (B, H) already computed (e.g. once for a constant input).

>>> import torch
>>> _ = torch.manual_seed(0)
>>> cell = RecurrentFASNN(3, 5)
>>> out = cell(torch.randn(2, 3), steps=4)
>>> out.spikes.shape, out.voltage.shape
(torch.Size([4, 2, 5]), torch.Size([4, 2, 5]))
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

from .config import NeuronConfig
from .functional import RecurrentState
from .neuron import AdaptiveLeaky


class RecurrentOutput(NamedTuple):
    """What ``RecurrentFASNN`` returns for a sequence."""

    spikes: Tensor  # (T, B, H) in {0, 1}
    voltage: Tensor  # (T, B, H) pre-firing voltage V_pre


class RecurrentFASNN(nn.Module):
    """``Linear(F, H)`` + ``Linear(H, H)`` on the last spikes -> ``AdaptiveLeaky(H)``.

    Args:
        in_features: F.
        hidden_features: H.
        bias: bias of the input synapse.
        recurrent_scale: the recurrent weights start uniform in
            ``±recurrent_scale / sqrt(H)``; small values start the cell close to
            a feed-forward one, which trains more easily.
        adaptive_threshold, neuron_config, **constants: passed to :class:`AdaptiveLeaky`
            (:class:`~fasnn.NeuronConfig`, its fields as keywords overriding it).
    """

    def __init__(
        self,
        in_features: int,
        hidden_features: int,
        *,
        bias: bool = True,
        recurrent_scale: float = 0.5,
        adaptive_threshold: bool = True,
        neuron_config: NeuronConfig | None = None,
        **constants: float,
    ) -> None:
        super().__init__()
        if in_features < 1 or hidden_features < 1:
            raise ValueError(f"feature sizes must be positive, got {in_features} -> {hidden_features}")
        if recurrent_scale < 0:
            raise ValueError(f"recurrent_scale must be >= 0, got {recurrent_scale}")
        self.in_features = in_features
        self.hidden_features = hidden_features
        self.synapse = nn.Linear(in_features, hidden_features, bias=bias)
        self.recurrent = nn.Linear(hidden_features, hidden_features, bias=False)
        bound = recurrent_scale / hidden_features**0.5
        nn.init.uniform_(self.recurrent.weight, -bound, bound)
        self.neuron = AdaptiveLeaky(hidden_features, adaptive_threshold=adaptive_threshold,
                                    neuron_config=neuron_config, **constants)

    def init_state(self, batch_size: int) -> RecurrentState:
        """Rest voltage and no previous spikes, for ``batch_size`` samples."""
        neuron = self.neuron.init_state(batch_size)
        return RecurrentState(neuron=neuron, spike=torch.zeros_like(neuron.v))

    def step_current(self, current: Tensor, state: RecurrentState) -> tuple[Tensor, Tensor, RecurrentState]:
        """One step from the feed-forward current (B, H): ``(spike, v_pre, next_state)``."""
        if tuple(state.spike.shape) != tuple(current.shape):
            raise ValueError(f"state has shape {tuple(state.spike.shape)} but the current has shape "
                             f"{tuple(current.shape)}; make a new state with init_state({current.shape[0]})")
        # I_t = current + R s_{t-1} (fasnn.functional.recurrent_current), through the Linear module so
        # per-layer counters and hooks see the recurrent synapse as a layer of its own.
        spike, v_pre, neuron = self.neuron(current + self.recurrent(state.spike), state.neuron)  # (B, H)
        return spike, v_pre, RecurrentState(neuron=neuron, spike=spike)

    def step(self, x_t: Tensor, state: RecurrentState) -> tuple[Tensor, Tensor, RecurrentState]:
        """One step: ``x_t`` (B, F) -> ``(spike (B, H), v_pre (B, H), next_state)``."""
        return self.step_current(self.synapse(x_t), state)

    def forward(self, x: Tensor, steps: int | None = None) -> RecurrentOutput:
        """Run ``x`` (T, B, F), or ``x`` (B, F) held for ``steps`` steps, from the rest state."""
        if x.shape[-1] != self.in_features or x.dim() not in (2, 3):
            raise ValueError(f"expected input of shape (T, B, {self.in_features}) or "
                             f"(B, {self.in_features}), got {tuple(x.shape)}")
        if (x.dim() == 2) != (steps is not None):
            raise ValueError("give steps exactly when x is one (B, F) input held constant")
        if steps is not None and steps < 1:
            raise ValueError(f"steps must be at least 1, got {steps}")
        current = self.synapse(x)  # (T, B, H) or (B, H): every step's input in one matmul
        currents = current.unbind(0) if steps is None else [current] * steps
        state = self.init_state(current.shape[-2])
        spikes, voltages = [], []
        for c in currents:
            spike, v_pre, state = self.step_current(c, state)
            spikes.append(spike)
            voltages.append(v_pre)
        return RecurrentOutput(spikes=torch.stack(spikes), voltage=torch.stack(voltages))
