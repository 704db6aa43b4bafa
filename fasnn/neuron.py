"""``AdaptiveLeaky``: the FA-SNN neuron as an ``snntorch.Leaky`` subclass.

Shape legend: B batch, H neurons (``size``).

The module holds only parameters; state passes in and out explicitly (see
:func:`fasnn.functional.leaky_step` for the equations). It subclasses
``snntorch.Leaky`` so snntorch utilities that check ``isinstance(m, snn.Leaky)``
and read ``beta`` / ``threshold`` recognise it, but it takes itself out of
snntorch's class-level ``SpikingNeuron.instances`` registry and never stores a
membrane on the module, so snntorch's global resets cannot touch it.

Threshold ``U0`` (snntorch's ``threshold``) is per neuron, shape (H,): an
``nn.Parameter`` when ``adaptive_threshold=True`` (the paper's adaptive spike
threshold, AST), a buffer otherwise. To keep ``U0`` positive during training,
the forward pass uses ``threshold.clamp_min(min_threshold)``; the stored value
may drift lower, the neuron then behaves as if it were ``min_threshold`` (and
that neuron's threshold gets no gradient until it is raised again).

>>> import torch
>>> lif = AdaptiveLeaky(2, eta=1.0, dt=math.log(2.0))  # beta = 0.5
>>> state = lif.init_state(batch_size=1)
>>> for current in ([0.6, 0.2], [0.9, 0.2]):
...     spike, v_pre, state = lif(torch.tensor([current]), state)
>>> spike.tolist(), [round(v, 2) for v in v_pre[0].tolist()], [round(v, 2) for v in state.v[0].tolist()]
([[1.0, 0.0]], [1.2, 0.3], [0.2, 0.3])
"""

from __future__ import annotations

import math

import snntorch
import torch
from torch import Tensor

from .config import NeuronConfig, resolve_neuron_config
from .functional import RESETS, NeuronParams, NeuronState, decay, leaky_step, leaky_step_to_zero
from .surrogate import exp_surrogate


def _unregister(module: snntorch.SpikingNeuron) -> None:
    """Remove ``module`` from snntorch's class-level instance list (by identity)."""
    registry = snntorch.SpikingNeuron.instances
    registry[:] = [m for m in registry if m is not module]


class AdaptiveLeaky(snntorch.Leaky):
    """Leaky integrate-and-fire neuron with soft (or hard) reset and an optional learnable threshold.

    Args:
        size: number of neurons H.
        adaptive_threshold: learn ``U0`` per neuron (AST) or keep it fixed.
        reset: ``"subtract"`` (the paper's soft reset, ``V <- V - U0``) or ``"zero"``
            (``V <- 0``, :func:`~fasnn.functional.leaky_step_to_zero`: NIR's reset).
        neuron_config: the neuron's constants (:class:`~fasnn.NeuronConfig`: initial
            ``threshold`` U0, leak ``eta``, step ``dt``, ``rest`` voltage U, surrogate
            ``w_g`` and ``s``, ``min_threshold``); default ``NeuronConfig()``.
        **constants: any of those fields, overriding ``neuron_config``'s.

    Call ``neuron(current, state)`` with current (B, H) and a
    :class:`~fasnn.functional.NeuronState` (or ``None`` for the rest state);
    returns ``(spike (B, H), v_pre (B, H), next_state)``.
    """

    def __init__(
        self,
        size: int,
        *,
        adaptive_threshold: bool = True,
        reset: str = "subtract",
        neuron_config: NeuronConfig | None = None,
        **constants: float,
    ) -> None:
        if size < 1:
            raise ValueError(f"size must be a positive number of neurons, got {size}")
        if reset not in RESETS:
            raise ValueError(f"reset must be one of {RESETS}, got {reset!r}")
        cfg = resolve_neuron_config(neuron_config, constants)
        super().__init__(
            beta=decay(cfg.dt, cfg.eta),
            threshold=torch.full((size,), cfg.threshold),
            spike_grad=exp_surrogate(cfg.w_g, cfg.s),
            learn_threshold=adaptive_threshold,
            reset_mechanism="subtract" if reset == "subtract" else "zero",
        )
        _unregister(self)
        self.register_buffer("rest", torch.tensor(cfg.rest))
        self.size = size
        self.adaptive_threshold = adaptive_threshold
        self.reset = reset
        self.neuron_config = cfg

    @property
    def eta(self) -> float:
        return self.neuron_config.eta

    @property
    def dt(self) -> float:
        return self.neuron_config.dt

    @property
    def min_threshold(self) -> float:
        return self.neuron_config.min_threshold

    def extra_repr(self) -> str:
        return (f"{self.size}, adaptive_threshold={self.adaptive_threshold}, reset={self.reset!r}, "
                f"eta={self.eta}, "
                f"dt={self.dt}, w_g={self.spike_grad.w_g}, s={self.spike_grad.s}")

    def params(self) -> NeuronParams:
        """The step parameters, with ``U0`` clamped to ``min_threshold``."""
        return NeuronParams(
            beta=self.beta,
            rest=self.rest,
            threshold=self.threshold.clamp_min(self.min_threshold),
            surrogate=self.spike_grad,
        )

    def init_state(self, batch_size: int) -> NeuronState:
        """Every neuron at the rest voltage ``U``: v (B, H)."""
        v = self.rest.expand(batch_size, self.size).clone()  # (B, H)
        return NeuronState(v=v.to(self.threshold.dtype))

    def forward(
        self, current: Tensor, state: NeuronState | None = None
    ) -> tuple[Tensor, Tensor, NeuronState]:
        if current.dim() != 2 or current.shape[1] != self.size:
            raise ValueError(f"expected current of shape (B, {self.size}), got {tuple(current.shape)}")
        if state is None:
            state = self.init_state(current.shape[0])
        elif tuple(state.v.shape) != tuple(current.shape):
            raise ValueError(
                f"state has shape {tuple(state.v.shape)} but the current has shape "
                f"{tuple(current.shape)}; make a new state with init_state({current.shape[0]})"
            )
        step = leaky_step if self.reset == "subtract" else leaky_step_to_zero
        return step(current, state, self.params())
