"""The quantized-ANN baseline of a spiking network, and the spike rate at which the SNN breaks even.

Yan, Bai, Tang and Wong, "Reconsidering the energy efficiency of spiking
neural networks" (arXiv 2409.08290) argue that the fair baseline of a
rate-coded SNN whose neurons run ``T`` steps is not the same network made
dense in fp32 but a quantized ANN (QANN) of the same architecture whose
activations carry what a spike count over ``T`` steps can: ``b =
ceil(log2(T + 1))`` bits, computed once instead of at every step.

Priced from the counts of :mod:`hltp_energy.counts`, layer by layer, with the
same preset and memory model as the SNN:

* a product on non-spike operands costs the same MACs as in the SNN;
* a product on a spike train of a population that runs ``T`` steps (the
  layer's ``source_steps``) becomes one dense product with ``b``-bit
  activations: ``spike_dense_macs / T`` MACs, each priced
  :func:`qmac_pj` = ``min(b x add, mac)`` (a ``b``-bit activation times a
  weight is at most ``b`` shifted additions, never more than a full MAC), and
  each reading its weight once. Spikes that no neuron emitted (a one-hot
  code) have ``T = 1``, ``b = 1``;
* a spiking neuron becomes one quantized activation per window
  (``spiking updates / steps``), priced one addition (the quantizer's
  comparison); it keeps no state between steps, so no state traffic;
* a leaky integrator (an analog readout) stays, priced one MAC per update
  with its state read and written; LSTM/GRU state and FFTs are as in the SNN.

The break-even spike rate of a layer that reads spikes is where the SNN's
cost over the window, ``T x rate x (AC + weight read)``, equals the QANN's
``qmac + weight read`` for each (input, output) pair: :func:`break_even_rate`.
Under ``loihi`` the SNN's weight read is inside the 23.6 pJ per synaptic
operation, and the QANN runs on the 45 nm host (Horowitz fp32) with its
weights read from the memory model's SRAM. Neuron updates are outside the
break-even rate (they do not scale with the rate).

>>> from hltp_energy.presets import get_preset
>>> activation_bits(8), activation_bits(25), activation_bits(1)
(4, 5, 1)
>>> qmac_pj(4, get_preset("fp32"))  # 4 shifted additions of 0.9 pJ, below the 4.6 pJ MAC
3.6
>>> round(break_even_rate(8, get_preset("fp32"), weight_pj=5.0, spike_weight_pj=5.0), 4)  # (3.6 + 5) / (8 x 5.9)
0.1822
"""

from __future__ import annotations

import math

from hltp_energy.counts import LayerCounts
from hltp_energy.memory import MemoryModel
from hltp_energy.presets import EnergyPreset


def activation_bits(steps: int) -> int:
    """``ceil(log2(steps + 1))``: the bits of a spike count over ``steps`` steps (at least 1)."""
    return max(1, math.ceil(math.log2(steps + 1)))


def qmac_pj(bits: int, p: EnergyPreset) -> float:
    """One product of a ``bits``-bit activation and a weight: shifted additions, at most a MAC."""
    return min(bits * p.add_pj, p.mac_pj)


def qann_macs(c: LayerCounts) -> float:
    """The QANN's products of layer ``c``: its analog MACs plus its spike products once per window."""
    return c.macs + (c.spike_dense_macs / c.source_steps if c.source_steps else 0.0)


def _activations(c: LayerCounts) -> float:
    """Quantized activations that replace the layer's spiking neurons: one per neuron and window."""
    return c.spiking_updates / c.calls if c.calls else 0.0


def _integrator_updates(c: LayerCounts) -> int:
    return c.neuron_updates - c.spiking_updates


def qann_energy_pj(c: LayerCounts, p: EnergyPreset) -> float:
    """Arithmetic energy (pJ) of the QANN of layer counts ``c`` (see the module docstring)."""
    spike_products = 0.0
    if c.source_steps:
        spike_products = c.spike_dense_macs / c.source_steps * qmac_pj(activation_bits(c.source_steps), p)
    return (c.macs * p.mac_pj + spike_products + _activations(c) * p.add_pj
            + _integrator_updates(c) * p.mac_pj + c.fft_mults * p.mult_pj + c.fft_adds * p.add_pj)


def qann_memory_energy_pj(c: LayerCounts, m: MemoryModel) -> float:
    """Memory energy (pJ) of the QANN: a weight read per product, integrator and LSTM/GRU state."""
    state = _integrator_updates(c) + c.recurrent_state_updates
    return qann_macs(c) * m.weight_pj + 2 * state * m.state_pj


def break_even_rate(steps: int, p: EnergyPreset, weight_pj: float, spike_weight_pj: float) -> float:
    """Spike rate below which a layer reading a ``steps``-step spike train costs less than its QANN.

    ``weight_pj`` is the QANN's weight read, ``spike_weight_pj`` the SNN's per synaptic
    operation (0 where the preset's AC already pays it); both 0 for compute only.
    """
    return (qmac_pj(activation_bits(steps), p) + weight_pj) / (steps * (p.ac_pj + spike_weight_pj))
