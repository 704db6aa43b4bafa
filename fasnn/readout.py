"""Non-spiking readouts of a spike train: ``LeakyIntegrator`` and ``LeakyReadout``.

Shape legend: T steps, B batch, F input features (spikes), H integrators.

A regression target (a position, a variance) is analog, so a spiking network
usually reads it from the membrane voltage of neurons that never fire: the
leaky integrator (LI, as NIR calls it)

    V_t = beta * V_{t-1} + W s_t + b,     beta = exp(-dt / eta)

whose input ``s_t`` is a spike train (a synaptic operation per spike and
target) and whose output is ``V_t`` itself. snntorch has no non-firing
neuron; :class:`LeakyIntegrator` is ``snntorch.Leaky``'s membrane update with
``reset_mechanism="none"`` and no threshold, with explicit state as
:class:`~fasnn.AdaptiveLeaky` (see :func:`fasnn.functional.integrator_step`).

>>> import torch
>>> li = LeakyIntegrator(1, eta=1.0, dt=math.log(2.0))  # beta = 0.5
>>> state = li.init_state(1)
>>> for current in (1.0, 0.0, 2.0):
...     v, state = li(torch.tensor([[current]]), state)
>>> v.item()
2.25
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from .functional import IntegratorState, decay, integrator_step


class LeakyIntegrator(nn.Module):
    """``size`` leaky integrators; ``li(current (B, H), state) -> (v (B, H), next_state)``.

    Args:
        size: H.
        eta, dt: leak time constant and step (> 0); ``beta = exp(-dt / eta)``.
        learn_beta: learn ``beta`` per integrator (clamped to [0, 1] in the
            forward pass, so the integrator never amplifies).
    """

    def __init__(self, size: int, *, eta: float = 1.0, dt: float = 1.0, learn_beta: bool = False) -> None:
        super().__init__()
        if size < 1:
            raise ValueError(f"size must be a positive number of integrators, got {size}")
        self.size = size
        beta = torch.full((size,), decay(dt, eta))
        if learn_beta:
            self.beta = nn.Parameter(beta)
        else:
            self.register_buffer("beta", beta)

    def extra_repr(self) -> str:
        return f"{self.size}, learn_beta={isinstance(self.beta, nn.Parameter)}"

    def init_state(self, batch_size: int) -> IntegratorState:
        """Every integrator at 0: v (B, H)."""
        return IntegratorState(v=self.beta.new_zeros(batch_size, self.size))

    def forward(self, current: Tensor, state: IntegratorState | None = None) -> tuple[Tensor, IntegratorState]:
        if current.dim() != 2 or current.shape[1] != self.size:
            raise ValueError(f"expected current of shape (B, {self.size}), got {tuple(current.shape)}")
        if state is None:
            state = self.init_state(current.shape[0])
        elif tuple(state.v.shape) != tuple(current.shape):
            raise ValueError(f"state has shape {tuple(state.v.shape)} but the current has shape "
                             f"{tuple(current.shape)}; make a new state with init_state({current.shape[0]})")
        nxt = integrator_step(current, state, self.beta.clamp(0.0, 1.0))
        return nxt.v, nxt


class LeakyReadout(nn.Module):
    """``Linear(F, H)`` on spikes -> :class:`LeakyIntegrator` (H): spikes in, voltages out.

    ``readout(spikes)`` on a spike train (T, B, F) from 0 returns the voltages
    (T, B, H); ``readout.step(s_t, state)`` one step with explicit state.

    >>> import torch
    >>> readout = LeakyReadout(4, 2)
    >>> readout(torch.randint(0, 2, (6, 3, 4)).float()).shape
    torch.Size([6, 3, 2])
    """

    def __init__(self, in_features: int, out_features: int, *, bias: bool = True, eta: float = 1.0,
                 dt: float = 1.0, learn_beta: bool = False) -> None:
        super().__init__()
        if in_features < 1:
            raise ValueError(f"in_features must be positive, got {in_features}")
        self.synapse = nn.Linear(in_features, out_features, bias=bias)
        self.integrator = LeakyIntegrator(out_features, eta=eta, dt=dt, learn_beta=learn_beta)

    def init_state(self, batch_size: int) -> IntegratorState:
        return self.integrator.init_state(batch_size)

    def step(self, s_t: Tensor, state: IntegratorState) -> tuple[Tensor, IntegratorState]:
        """``s_t`` (B, F) -> ``(v (B, H), next_state)``."""
        return self.integrator(self.synapse(s_t), state)

    def forward(self, spikes: Tensor) -> Tensor:
        """Voltages (T, B, H) of the spike train ``spikes`` (T, B, F), from 0."""
        if spikes.dim() != 3:
            raise ValueError(f"expected spikes of shape (T, B, F), got {tuple(spikes.shape)}")
        currents = self.synapse(spikes)  # (T, B, H): one product over the whole train
        state = self.init_state(spikes.shape[1])
        out = []
        for current in currents.unbind(0):
            v, state = self.integrator(current, state)  # through the module, so hooks see each step
            out.append(v)
        return torch.stack(out)
