"""The memory model an energy estimate's memory traffic is priced with.

What moves, per sample (counted by :mod:`hltp_energy.counts`):

* weight reads: every MAC and every synaptic operation reads its weight once
  (batch 1, no reuse across samples or time steps: what a streaming
  accelerator that keeps no weights in registers pays);
* state reads and writes: every membrane update reads and writes its voltage
  (spiking neurons and leaky integrators), and an LSTM/GRU layer reads and
  writes its hidden (and cell) state each step.

Activations between layers are taken to stay in registers or a local buffer
and are not priced; nor are control, leakage and off-chip I/O.

Energies per access, from M. Horowitz, "Computing's energy problem (and what
we can do about it)", ISSCC 2014, 45 nm: a 64-bit SRAM read costs 10 pJ from
8 KB, 20 pJ from 32 KB and 100 pJ from 1 MB; a 64-bit DRAM read 1.3-2.6 nJ
(the low end, 1.3 nJ, is used). A word of ``bits`` bits costs ``bits / 64``
of that (one 64-bit access carries ``64 / bits`` words). The weights live in
the smallest of these memories that holds all of them at the preset's word
size; the state in the 8 KB SRAM. Writes are priced as reads (Horowitz gives
reads). Under the ``loihi`` preset Davies et al.'s per-operation figures
already include Loihi's on-chip synapse and neuron-state memory, so
synaptic operations and membrane updates add no memory energy there; only
the dense MACs (run on a 45 nm fp32 host) pay for their weight reads.

>>> m = memory_model("fp32", weight_bytes=4 * 100_000)  # 400 KB of weights: the 1 MB SRAM
>>> m.weight_pj, m.state_pj, m.weight_memory
(50.0, 5.0, 'SRAM 1 MB')
>>> memory_model("int8", weight_bytes=20_000).weight_pj  # 20 KB: the 32 KB SRAM, 8-bit words
2.5
"""

from __future__ import annotations

from dataclasses import dataclass

HOROWITZ_MEMORY = "Horowitz, ISSCC 2014, 45 nm: 64-bit SRAM read 10/20/100 pJ (8 KB/32 KB/1 MB), DRAM 1.3 nJ"
# (name, capacity in bytes, energy of one 64-bit read in pJ), smallest first.
MEMORIES = (("SRAM 8 KB", 8 * 1024, 10.0), ("SRAM 32 KB", 32 * 1024, 20.0),
            ("SRAM 1 MB", 1024 * 1024, 100.0), ("DRAM", None, 1300.0))
WORD_BITS = {"fp32": 32, "fp16": 16, "int8": 8, "loihi": 32}


@dataclass(frozen=True)
class MemoryModel:
    """Energy in picojoules of one word access, for one preset and model size."""

    preset: str
    word_bits: int
    weight_memory: str        # where the weights are read from
    weight_pj: float          # one weight read
    state_pj: float           # one state read or write (8 KB SRAM)
    spike_ops_included: bool  # synaptic operations and membrane updates already pay their memory

    def to_dict(self) -> dict:
        return {"word_bits": self.word_bits, "weight_memory": self.weight_memory, "weight_pj": self.weight_pj,
                "state_pj": self.state_pj, "spike_ops_include_memory": self.spike_ops_included,
                "source": HOROWITZ_MEMORY}


def memory_model(preset: str, weight_bytes: int) -> MemoryModel:
    """The memory model for ``preset`` with ``weight_bytes`` of weights at the preset's word size."""
    bits = WORD_BITS.get(preset, 32)
    name, _, read_pj = next(m for m in MEMORIES if m[1] is None or weight_bytes <= m[1])
    per_word = bits / 64.0
    return MemoryModel(preset=preset, word_bits=bits, weight_memory=name, weight_pj=read_pj * per_word,
                       state_pj=MEMORIES[0][2] * per_word, spike_ops_included=preset == "loihi")
