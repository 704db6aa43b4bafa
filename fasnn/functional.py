"""Pure step function of the FA-SNN neuron: no modules, no hidden state.

Shape legend: B batch, H neurons.

One step, with ``beta = exp(-dt / eta)`` (Liao et al., "Student Model"):

    V_pre  = beta * (V - U) + U + I_t     leak towards the rest voltage U, then charge
    spike  = [V_pre > U0]                 fire (surrogate gradient in backward)
    V_next = V_pre - spike * U0           soft reset

``V_pre`` is the pre-firing voltage that the Fourier features are taken from.
The reset term is not detached: gradients flow through ``spike * U0`` into both
the spike (surrogate) and the threshold.

>>> import torch
>>> from fasnn.surrogate import exp_surrogate
>>> p = NeuronParams(beta=torch.tensor(0.5), rest=torch.tensor(0.0),
...                  threshold=torch.tensor([1.0]), surrogate=exp_surrogate())
>>> s = NeuronState(v=torch.tensor([[0.8]]))
>>> spike, v_pre, s = leaky_step(torch.tensor([[0.7]]), s, p)
>>> spike.item(), round(v_pre.item(), 4), round(s.v.item(), 4)
(1.0, 1.1, 0.1)
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import torch
from torch import Tensor


class NeuronParams(NamedTuple):
    """Parameters of one step; tensors so they may be learnable."""

    beta: Tensor  # () or (H,): decay per step, exp(-dt / eta)
    rest: Tensor  # () or (H,): equilibrium voltage U
    threshold: Tensor  # (H,) or (): spike threshold U0, positive
    surrogate: Callable[[Tensor, Tensor], Tensor]  # (v_pre, threshold) -> spike


class NeuronState(NamedTuple):
    """Membrane state between steps."""

    v: Tensor  # (B, H): voltage after the last reset


def decay(dt: float, eta: float) -> float:
    """``beta = exp(-dt / eta)``, the exact solution of ``U - V = -eta dV/dt`` over ``dt``."""
    if not eta > 0:
        raise ValueError(f"leak time constant eta must be positive, got {eta}")
    if not dt > 0:
        raise ValueError(f"time step dt must be positive, got {dt}")
    return math.exp(-dt / eta)


def leaky_step(
    current: Tensor, state: NeuronState, params: NeuronParams
) -> tuple[Tensor, Tensor, NeuronState]:
    """One leak-charge-fire-reset step.

    Args:
        current: synaptic input ``I_t``, (B, H).
        state: voltage after the previous step.
        params: see :class:`NeuronParams`.

    Returns:
        ``(spike, v_pre, next_state)``: spikes (B, H) in {0, 1}, the pre-firing
        voltage (B, H) and the state after the soft reset.
    """
    # beta * (V - U) + U + I, as one fused multiply-add on the (B, H) tensors.
    v_pre = torch.addcmul(current + (1.0 - params.beta) * params.rest, params.beta, state.v)
    spike = params.surrogate(v_pre, params.threshold)
    v_next = torch.addcmul(v_pre, spike, params.threshold, value=-1.0)  # V_pre - spike * U0
    return spike, v_pre, NeuronState(v=v_next)


RESETS = ("subtract", "zero")


def leaky_step_to_zero(
    current: Tensor, state: NeuronState, params: NeuronParams
) -> tuple[Tensor, Tensor, NeuronState]:
    """:func:`leaky_step` with a hard reset: ``V_next = V_pre * (1 - spike)``.

    NIR's LIF resets to ``v_reset``, and the NIR importers of snntorch and norse
    both run exactly this (``reset_mechanism="zero"``, ``reset_value`` with
    ``v_reset = 0``); the deployable student uses it so that its graph runs the
    same in them as here.

    >>> from fasnn.surrogate import exp_surrogate
    >>> p = NeuronParams(beta=torch.tensor(0.5), rest=torch.tensor(0.0),
    ...                  threshold=torch.tensor([1.0]), surrogate=exp_surrogate())
    >>> spike, v_pre, s = leaky_step_to_zero(torch.tensor([[0.7]]), NeuronState(v=torch.tensor([[0.8]])), p)
    >>> spike.item(), round(v_pre.item(), 4), s.v.item()
    (1.0, 1.1, 0.0)
    """
    v_pre = torch.addcmul(current + (1.0 - params.beta) * params.rest, params.beta, state.v)
    spike = params.surrogate(v_pre, params.threshold)
    return spike, v_pre, NeuronState(v=v_pre * (1.0 - spike))


class IntegratorState(NamedTuple):
    """State of a non-spiking leaky integrator between steps."""

    v: Tensor  # (B, H): membrane voltage, the readout's output


class RecurrentState(NamedTuple):
    """State of a recurrent spiking cell between steps."""

    neuron: NeuronState  # v (B, H)
    spike: Tensor  # (B, H): the last step's spikes, fed back through the recurrent synapse


def integrator_step(current: Tensor, state: IntegratorState, beta: Tensor) -> IntegratorState:
    """One step of a leaky integrator that never fires: ``V = beta * V + I``.

    The usual regression readout of a spiking network: the membrane voltage is
    the output, so it stays analog while its input stays spikes.

    >>> s = integrator_step(torch.tensor([[1.0]]), IntegratorState(torch.tensor([[2.0]])), torch.tensor(0.5))
    >>> s.v.item()
    2.0
    """
    return IntegratorState(v=torch.addcmul(current, beta, state.v))


def recurrent_current(current: Tensor, spike: Tensor, weight: Tensor) -> Tensor:
    """Synaptic input of a recurrent cell: ``I_t = current + R s_{t-1}``.

    ``current`` (B, H) is the feed-forward part, ``spike`` (B, H) the previous
    step's spikes, ``weight`` R (H, H). Each spike adds one column of R: on
    spiking hardware, ``H`` accumulates per spike, no multiplies.
    """
    return torch.addmm(current, spike, weight.t())  # (B, H)


def recurrent_step(
    current: Tensor, state: RecurrentState, weight: Tensor, params: NeuronParams
) -> tuple[Tensor, Tensor, RecurrentState]:
    """One step of a recurrent FA-SNN cell, from the feed-forward ``current`` (B, H).

    ``I_t = current + R s_{t-1}``, then :func:`leaky_step`; the new spikes are
    the state's ``spike`` for the next step.

    >>> from fasnn.surrogate import exp_surrogate
    >>> p = NeuronParams(beta=torch.tensor(0.5), rest=torch.tensor(0.0),
    ...                  threshold=torch.tensor([1.0, 1.0]), surrogate=exp_surrogate())
    >>> s = RecurrentState(NeuronState(torch.zeros(1, 2)), spike=torch.tensor([[1.0, 0.0]]))
    >>> spike, v_pre, s = recurrent_step(torch.tensor([[0.2, 0.2]]), s, torch.tensor([[0.0, 0.0], [1.0, 0.0]]), p)
    >>> spike.tolist(), [round(v, 2) for v in v_pre[0].tolist()]
    ([[0.0, 1.0]], [0.2, 1.2])
    """
    spike, v_pre, neuron = leaky_step(recurrent_current(current, state.spike, weight), state.neuron, params)
    return spike, v_pre, RecurrentState(neuron=neuron, spike=spike)
