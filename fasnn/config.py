"""``NeuronConfig``: the FA-SNN neuron's constants, with their defaults and checks in one place.

Every spiking layer (:class:`~fasnn.AdaptiveLeaky`, :class:`~fasnn.FASNN`,
:class:`~fasnn.RecurrentFASNN`) takes ``neuron_config=NeuronConfig(...)`` and,
for convenience, any of its fields as keywords, which override the config's:
``FASNN(4, 8, w_g=0.3)`` is ``FASNN(4, 8, neuron_config=NeuronConfig(w_g=0.3))``.
The config is frozen and validated when made, so a layer never holds an
invalid neuron, and it is plain data: :meth:`NeuronConfig.to_dict` is what the
NIR export stores as metadata.

>>> cfg = NeuronConfig(w_g=0.3)
>>> cfg.w_g, cfg.threshold, resolve_neuron_config(cfg, {"eta": 2.0}).eta
(0.3, 1.0, 2.0)
>>> NeuronConfig(eta=0.0)
Traceback (most recent call last):
...
ValueError: leak time constant eta must be positive, got 0.0
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

from .functional import decay
from .surrogate import ExpSurrogate


@dataclass(frozen=True)
class NeuronConfig:
    """Constants of a leaky integrate-and-fire neuron with soft reset (the paper's notation)."""

    threshold: float = 1.0        # initial spike threshold U0 (> 0); learned per neuron with AST
    eta: float = 1.0              # leak time constant (> 0): beta = exp(-dt / eta)
    dt: float = 1.0               # time step (> 0)
    rest: float = 0.0             # equilibrium voltage U
    w_g: float = 0.5              # surrogate-gradient width relative to U0: w_a = U0 * w_g (> 0)
    s: float = 1.0                # surrogate-gradient scale (> 0)
    min_threshold: float = 1e-3   # floor of U0 in the forward pass, in (0, threshold]

    def __post_init__(self) -> None:
        for name in ("threshold", "eta", "dt", "rest", "w_g", "s", "min_threshold"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"neuron constant {name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not self.threshold > 0:
            raise ValueError(f"threshold U0 must be positive, got {self.threshold}")
        decay(self.dt, self.eta)  # checks eta and dt
        ExpSurrogate(self.w_g, self.s)  # checks w_g and s
        if not 0 < self.min_threshold <= self.threshold:
            raise ValueError(f"min_threshold must be in (0, threshold], got {self.min_threshold}")

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


FIELDS = tuple(f.name for f in dataclasses.fields(NeuronConfig))


def resolve_neuron_config(neuron_config: NeuronConfig | None, constants: Mapping[str, Any]) -> NeuronConfig:
    """``neuron_config`` (default :class:`NeuronConfig`) with the keyword ``constants`` applied."""
    unknown = sorted(set(constants) - set(FIELDS))
    if unknown:
        raise TypeError(f"unknown neuron constant(s) {', '.join(unknown)}; known: {', '.join(FIELDS)}")
    base = NeuronConfig() if neuron_config is None else neuron_config
    if not isinstance(base, NeuronConfig):
        raise TypeError(f"neuron_config must be a fasnn.NeuronConfig, got {type(base).__name__}")
    return dataclasses.replace(base, **constants) if constants else base
