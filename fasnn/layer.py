"""``FASNN``: charging (a linear synapse) + ``AdaptiveLeaky`` + optional Fourier features.

Shape legend: T steps, B batch, F input features, H hidden neurons,
K = T // 2 + 1 one-sided frequencies.

The paper's ablation (Liao et al., "Student Model") is two flags of this one layer:

============  ======================  =========
variant       adaptive_threshold      fourier
============  ======================  =========
SNN           False                   False
A-SNN         True                    False
F-SNN         False                   True
FA-SNN        True                    True
============  ======================  =========

Per step: ``I_t = W x_t + b``, then :func:`fasnn.functional.leaky_step`.

Two ways to run:

* ``layer(x)`` on a whole sequence ``x`` (T, B, F), from the rest state, returns
  :class:`FASNNOutput` ``(spikes (T, B, H), voltage (T, B, H), spectrum (K, B, H) or None)``;
  ``voltage`` is the pre-firing voltage ``V_pre`` and ``spectrum`` its spectrum
  along time (the one-sided DFT of ``torch.fft.rfft``, see :mod:`fasnn.fourier`).
* ``layer.step(x_t, state)`` on one step ``x_t`` (B, F) with an explicit
  :class:`FASNNState` from ``layer.init_state(B)``, returns
  ``(spike (B, H), v_pre (B, H), next_state)``. With ``fourier=True`` the state
  carries running DFT sums over ``window`` steps; ``layer.spectrum(state)`` after
  ``window`` steps equals the sequence path's spectrum.

Both paths call ``layer.neuron`` once per step, so forward hooks registered
on the :class:`~fasnn.AdaptiveLeaky` (spike probes, operation counters) see
every step's ``(spike, v_pre, next_state)``.

``FASNNOutput.features()`` flattens an output into one vector per sample for a
decoder: spike rate (B, H), last pre-firing voltage (B, H) and, with Fourier
features, the spectrum divided by T**2 (B, K * H); its width is
``layer.feature_size(T)``.

>>> import torch
>>> _ = torch.manual_seed(0)
>>> layer = FASNN(4, 8, window=6)
>>> out = layer(torch.randn(6, 2, 4))
>>> out.spikes.shape, out.voltage.shape, out.spectrum.shape
(torch.Size([6, 2, 8]), torch.Size([6, 2, 8]), torch.Size([4, 2, 8]))
>>> out.features().shape[1] == layer.feature_size(6) == 8 * (2 + 4)
True
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn

from .fourier import (DFTState, check_spectrum, dft_init, dft_spectrum, dft_step, spectrum_features,
                      voltage_spectrum)
from .config import NeuronConfig
from .functional import NeuronState
from .neuron import AdaptiveLeaky


class FASNNState(NamedTuple):
    """State between single steps."""

    neuron: NeuronState  # v (B, H)
    dft: DFTState | None  # running DFT sums (K, B, H), None without Fourier features


class FASNNOutput(NamedTuple):
    """What ``FASNN`` returns for a sequence."""

    spikes: Tensor  # (T, B, H) in {0, 1}
    voltage: Tensor  # (T, B, H) pre-firing voltage V_pre
    spectrum: Tensor | None  # (T // 2 + 1, B, H), None without Fourier features

    def features(self) -> Tensor:
        """Per-sample features (B, H * (2 + K)), or (B, 2 * H) without a spectrum.

        Concatenates the spike rate over time, the last pre-firing voltage and
        the spectrum divided by ``T**2`` (so its scale does not grow with T),
        frequency-major: column ``2 H + k H + h`` is frequency k of neuron h.
        """
        spectrum = None if self.spectrum is None else self.spectrum_features()
        return readout_features(self.spikes.mean(dim=0), self.voltage[-1], spectrum)

    def spectrum_features(self) -> Tensor:
        """(B, K * H) the spectrum divided by ``T**2``, frequency-major (the tail of :meth:`features`)."""
        if self.spectrum is None:
            raise ValueError("this output carries no spectrum (fourier=False)")
        return spectrum_features(self.spectrum, self.spikes.shape[0])


def readout_features(rate: Tensor, v_last: Tensor, spectrum: Tensor | None = None) -> Tensor:
    """The columns of :meth:`FASNNOutput.features` from their parts: spike rate (B, H), last
    pre-firing voltage (B, H) and, with Fourier features, :func:`fasnn.fourier.spectrum_features`
    (B, K * H). A step-by-step host builds the same vector from its running state."""
    return torch.cat([rate, v_last] + ([] if spectrum is None else [spectrum]), dim=1)


class FASNN(nn.Module):
    """Fourier adaptive spiking layer: ``Linear(F, H)`` -> ``AdaptiveLeaky(H)`` -> spectrum.

    Args:
        in_features: F.
        hidden_features: H.
        adaptive_threshold: learnable per-neuron threshold ``U0`` (AST).
        fourier: compute the voltage spectrum (FT).
        spectrum: ``"paper"`` for ``(|Re| + |Im|)^2`` or ``"power"`` for ``|X|^2``.
        window: steps per Fourier window. Needed by :meth:`step` with Fourier
            features; when given, sequences must have exactly ``window`` steps.
        bias: bias of the synaptic ``Linear``.
        reset: the neuron's reset, ``"subtract"`` (the paper's) or ``"zero"`` (NIR's).
        neuron_config, **constants: the neuron's constants, passed to :class:`AdaptiveLeaky`
            (:class:`~fasnn.NeuronConfig`, its fields as keywords overriding it).
    """

    def __init__(
        self,
        in_features: int,
        hidden_features: int,
        *,
        adaptive_threshold: bool = True,
        fourier: bool = True,
        spectrum: str = "paper",
        window: int | None = None,
        bias: bool = True,
        reset: str = "subtract",
        neuron_config: NeuronConfig | None = None,
        **constants: float,
    ) -> None:
        super().__init__()
        if in_features < 1 or hidden_features < 1:
            raise ValueError(f"feature sizes must be positive, got {in_features} -> {hidden_features}")
        if window is not None and window < 1:
            raise ValueError(f"Fourier window must be at least 1 step, got {window}")
        self.in_features = in_features
        self.hidden_features = hidden_features
        self.fourier = fourier
        self.spectrum_kind = check_spectrum(spectrum)
        self.window = window
        self.synapse = nn.Linear(in_features, hidden_features, bias=bias)
        self.neuron = AdaptiveLeaky(hidden_features, adaptive_threshold=adaptive_threshold,
                                    reset=reset, neuron_config=neuron_config, **constants)

    def extra_repr(self) -> str:
        return f"fourier={self.fourier}, spectrum={self.spectrum_kind!r}, window={self.window}"

    def feature_size(self, steps: int) -> int:
        """Width of :meth:`FASNNOutput.features` for sequences of ``steps`` steps."""
        freqs = steps // 2 + 1 if self.fourier else 0
        return self.hidden_features * (2 + freqs)

    def init_state(self, batch_size: int) -> FASNNState:
        """Rest state for ``batch_size`` samples (DFT sums need ``window`` when ``fourier``)."""
        neuron = self.neuron.init_state(batch_size)
        if not self.fourier:
            return FASNNState(neuron=neuron, dft=None)
        if self.window is None:
            raise ValueError("step() with fourier=True needs FASNN(..., window=T), the steps per spectrum")
        dft = dft_init(self.window, batch_size, self.hidden_features,
                       device=neuron.v.device, dtype=neuron.v.dtype)
        return FASNNState(neuron=neuron, dft=dft)

    def step(self, x_t: Tensor, state: FASNNState) -> tuple[Tensor, Tensor, FASNNState]:
        """One step: ``x_t`` (B, F) -> ``(spike (B, H), v_pre (B, H), next_state)``."""
        if x_t.dim() != 2 or x_t.shape[1] != self.in_features:
            raise ValueError(f"expected a step of shape (B, {self.in_features}), got {tuple(x_t.shape)}")
        if state.neuron.v.shape[0] != x_t.shape[0]:
            raise ValueError(
                f"state is for batch size {state.neuron.v.shape[0]} but the input has batch size "
                f"{x_t.shape[0]}; make a new state with init_state({x_t.shape[0]})"
            )
        if self.fourier and state.dft is None:
            raise ValueError("this layer has fourier=True but the state has no DFT sums; use init_state()")
        spike, v_pre, neuron = self.neuron(self.synapse(x_t), state.neuron)
        dft = dft_step(v_pre, state.dft, self.window) if self.fourier else None
        return spike, v_pre, FASNNState(neuron=neuron, dft=dft)

    def spectrum(self, state: FASNNState) -> Tensor:
        """Spectrum (K, B, H) of the running DFT sums in ``state``."""
        if state.dft is None:
            raise ValueError("this state carries no DFT sums (fourier=False)")
        return dft_spectrum(state.dft, self.spectrum_kind)

    def forward(self, x: Tensor) -> FASNNOutput:
        """Run a whole sequence ``x`` (T, B, F) from the rest state."""
        if x.dim() != 3 or x.shape[2] != self.in_features:
            raise ValueError(f"expected input of shape (T, B, {self.in_features}), got {tuple(x.shape)}")
        if self.fourier and self.window is not None and x.shape[0] != self.window:
            raise ValueError(f"expected {self.window} steps (the Fourier window), got {x.shape[0]}")
        currents = self.synapse(x)  # (T, B, H), all steps in one matmul
        state = self.neuron.init_state(x.shape[1])
        spikes, voltages = [], []
        for current in currents.unbind(0):
            # Through the module, so forward hooks on the neuron see every step.
            spike, v_pre, state = self.neuron(current, state)
            spikes.append(spike)
            voltages.append(v_pre)
        voltage = torch.stack(voltages)  # (T, B, H)
        spectrum = voltage_spectrum(voltage, self.spectrum_kind) if self.fourier else None
        return FASNNOutput(spikes=torch.stack(spikes), voltage=voltage, spectrum=spectrum)
