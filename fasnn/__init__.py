"""fasnn: Fourier Adaptive spiking neural-network layers for PyTorch, built on snntorch.

Public names:

* :class:`FASNN` — the layer (synapse + neuron + optional Fourier features),
  with :class:`FASNNOutput` and :class:`FASNNState`;
* :class:`AdaptiveLeaky` — the neuron, an ``snntorch.Leaky`` with explicit state;
* :func:`exp_surrogate` — the paper's exponential surrogate gradient;
* :class:`RecurrentFASNN` — a spiking cell with a recurrent synapse on its spikes,
  with :class:`RecurrentOutput` and :class:`RecurrentState`;
* :class:`LeakyIntegrator` and :class:`LeakyReadout` — non-spiking leaky
  integrators that read an analog value from a spike train;
* :class:`FlatStep` — one step with flat tensors, for ONNX export;
* :mod:`fasnn.functional` and :mod:`fasnn.fourier` — the pure step functions.
"""

from .flat_step import FlatStep
from .fourier import DFTState, dft_step, voltage_spectrum
from .functional import (IntegratorState, NeuronParams, NeuronState, RecurrentState, integrator_step,
                         leaky_step, recurrent_step)
from .layer import FASNN, FASNNOutput, FASNNState
from .neuron import AdaptiveLeaky
from .readout import LeakyIntegrator, LeakyReadout
from .recurrent import RecurrentFASNN, RecurrentOutput
from .surrogate import ExpSpike, ExpSurrogate, exp_surrogate

__all__ = [
    "FASNN",
    "FASNNOutput",
    "FASNNState",
    "FlatStep",
    "AdaptiveLeaky",
    "RecurrentFASNN",
    "RecurrentOutput",
    "RecurrentState",
    "LeakyIntegrator",
    "LeakyReadout",
    "IntegratorState",
    "integrator_step",
    "recurrent_step",
    "exp_surrogate",
    "ExpSurrogate",
    "ExpSpike",
    "NeuronParams",
    "NeuronState",
    "leaky_step",
    "DFTState",
    "dft_step",
    "voltage_spectrum",
]
__version__ = "0.1.0"
