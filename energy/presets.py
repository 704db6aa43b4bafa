"""Energy per operation: the presets an estimate is priced with.

A preset gives the energy of one multiply-accumulate (MAC, a dense operation
on a non-spike input), one accumulate (AC, the synaptic operation a binary
spike triggers: the weight is added, nothing is multiplied), one neuron
state update, and the real multiply and real addition of the arithmetic unit
that runs what the synapses cannot (FFTs; the quantized-ANN baseline's
shift-and-add products). For the Horowitz presets ``mult + add = mac`` and
``add = ac``; they are separate fields because on Loihi a synaptic operation
(23.6 pJ, memory included) is dearer than a host MAC (4.6 pJ), so ``mac - ac``
would price a multiply at -19 pJ.

Sources:

* ``fp32``, ``fp16``, ``int8``: M. Horowitz, "Computing's energy problem (and
  what we can do about it)", ISSCC 2014, 45 nm, 0.9 V: 32-bit float MAC 4.6 pJ
  (mult 3.7 + add 0.9), AC 0.9 pJ; 16-bit float 1.5 / 0.4 pJ; 8-bit integer
  0.23 / 0.03 pJ. A neuron update (``beta * V + I``) is charged one MAC; the
  threshold comparison and the reset are not charged.
* ``loihi``: M. Davies et al., "Loihi: A neuromorphic manycore processor with
  on-chip learning", IEEE Micro 38(1), 2018, Table 2: 23.6 pJ per synaptic
  spike op (min), 81 pJ per active neuron update (every neuron is counted as
  active in every step, an upper bound; inactive is 52 pJ). Layers fed with
  non-spike values cannot run on Loihi's synapses; they are priced at the
  fp32 MAC of Horowitz, as if run on a 45 nm host processor, and so are the
  FFT's multiplies and additions (3.7 and 0.9 pJ): Loihi has no multiplier
  for them.

>>> PRESETS["fp32"].mac_pj, PRESETS["fp32"].ac_pj
(4.6, 0.9)
>>> round(PRESETS["int8"].mult_pj, 2)
0.2
>>> PRESETS["loihi"].mult_pj, PRESETS["loihi"].add_pj  # host fp32, never negative
(3.7, 0.9)
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EnergyPreset:
    """Energy in picojoules of one operation of each kind."""

    name: str
    mac_pj: float              # multiply-accumulate on a non-spike input
    ac_pj: float               # accumulate: one synaptic operation (SOP) of a spike
    neuron_update_pj: float    # one neuron's state update in one time step
    mult_pj: float             # one real multiply on the arithmetic unit (FFTs, host)
    add_pj: float              # one real addition on that unit
    source: str

    def __post_init__(self) -> None:
        for name in ("mac_pj", "ac_pj", "neuron_update_pj", "mult_pj", "add_pj"):
            if getattr(self, name) < 0:
                raise ValueError(f"energy preset {self.name}: {name} must be >= 0, got {getattr(self, name)}")


HOROWITZ_2014 = "Horowitz, ISSCC 2014, 45 nm"
DAVIES_2018 = "Davies et al., IEEE Micro 2018 (Loihi), Table 2"

PRESETS: dict[str, EnergyPreset] = {
    "fp32": EnergyPreset("fp32", 4.6, 0.9, 4.6, 3.7, 0.9, HOROWITZ_2014),
    "fp16": EnergyPreset("fp16", 1.5, 0.4, 1.5, 1.1, 0.4, HOROWITZ_2014),
    "int8": EnergyPreset("int8", 0.23, 0.03, 0.23, 0.2, 0.03, HOROWITZ_2014),
    "loihi": EnergyPreset("loihi", 4.6, 23.6, 81.0, 3.7, 0.9,
                          f"{DAVIES_2018}; MACs, multiplies and additions at {HOROWITZ_2014} fp32"),
}


def get_preset(name: str) -> EnergyPreset:
    """The preset called ``name``; an unknown name is a ``ValueError`` naming the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown energy preset {name!r}; known: {', '.join(PRESETS)}") from None
