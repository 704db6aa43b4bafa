"""Energy estimate of a model: config in, report out.

Scope: the inference of one forward pass per sample, from the operation
counts of :mod:`hltp_energy.counts` (measured on real samples, so firing
rates are the model's own) priced with a preset of :mod:`hltp_energy.presets`
and, separately, the memory traffic priced with :mod:`hltp_energy.memory`.
Control, leakage and static power are not priced, so the figures are a lower
bound on a real chip's energy and meaningful mostly as ratios between models
under the same preset.

* SNN estimate (compute): ``MACs x E_mac + SOPs x E_ac + membrane updates x
  E_neuron + FFT multiplies x E_mult + FFT additions x E_add``.
* Memory: ``weight reads x E_weight + (state reads + writes) x E_state``.
  Compute + memory is the headline (``total_energy_pj``): without memory a
  synaptic operation looks 5x cheaper than a MAC, with it both pay the same
  weight read.
* Quantized-ANN baseline (:mod:`hltp_energy.qann`): the same architecture
  with ``ceil(log2(T + 1))``-bit activations once per window, priced by the
  same preset and memory model; and per layer that reads spikes, the spike
  rate at which the SNN breaks even with it (``break_even``).
* ANN-equivalent (compute): the same network with every product dense,
  ``(dense MACs + membrane updates) x E_mac`` plus the same FFT cost; its
  memory reads a weight for every dense MAC.

``energy_pj``, ``qann_energy_pj`` and ``ann_energy_pj`` are compute only;
``memory_energy_pj``, ``qann_memory_energy_pj`` and ``ann_memory_energy_pj``
the memory; ``total_energy_pj``, ``qann_total_energy_pj`` and
``ann_total_energy_pj`` their sums. ``neurobench`` repeats the counts
under NeuroBench's metric names (Yik et al., "NeuroBench", Nature
Communications 2025): effective MACs, effective ACs (= SOPs), synaptic
operations (dense, every product counted), activation sparsity, membrane
updates. Tables print every energy in nJ per sample.

>>> import torch
>>> lin = torch.nn.Linear(4, 3)
>>> report = estimate_energy(lin, torch.tensor([[1.0, 0.0, 1.0, 0.0]]), EnergyConfig(presets=("fp32",)))
>>> report["sops_per_sample"], report["macs_per_sample"], report["energy_pj"]["fp32"]
(6.0, 0.0, 5.4)
>>> report["ann_energy_pj"]["fp32"]  # 12 MACs x 4.6 pJ
55.2
>>> report["memory_energy_pj"]["fp32"]  # 6 weight reads x 5 pJ (8 KB SRAM, 32-bit words)
30.0
>>> report["qann_energy_pj"]["fp32"]  # spikes no neuron emitted: 1-bit activations, 12 x 0.9 pJ
10.8
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from torch import nn

from hltp_energy.counts import LayerCounts, count_operations
from hltp_energy.memory import MemoryModel, memory_model
from hltp_energy.presets import EnergyPreset, get_preset
from hltp_energy.qann import (activation_bits, break_even_rate, qann_energy_pj, qann_macs,
                              qann_memory_energy_pj)


# Bumped whenever the report's keys or figures change, so caches of older reports are measured again.
REPORT_VERSION = 2


@dataclass
class EnergyConfig:
    presets: tuple[str, ...] = ("fp32", "fp16", "int8", "loihi")
    samples: int = 256       # samples counted (from the data's split)
    split: str = "test"


def snn_energy_pj(c: LayerCounts, p: EnergyPreset) -> float:
    """Arithmetic energy (pJ) of the counts ``c`` as counted, spikes as accumulates."""
    return (c.macs * p.mac_pj + c.sops * p.ac_pj + c.neuron_updates * p.neuron_update_pj
            + c.fft_mults * p.mult_pj + c.fft_adds * p.add_pj)


def ann_energy_pj(c: LayerCounts, p: EnergyPreset) -> float:
    """Arithmetic energy (pJ) of the same network with every operation a MAC."""
    return (c.dense_macs + c.neuron_updates) * p.mac_pj + c.fft_mults * p.mult_pj + c.fft_adds * p.add_pj


def weight_reads(c: LayerCounts) -> int:
    """Weights read: one per MAC and per synaptic operation."""
    return c.macs + c.sops


def state_accesses(c: LayerCounts) -> int:
    """State reads (= writes): each membrane update and each LSTM/GRU state element rewritten."""
    return c.neuron_updates + c.recurrent_state_updates


def memory_energy_pj(c: LayerCounts, m: MemoryModel) -> float:
    """Memory energy (pJ) of the counts ``c``: weight reads plus state reads and writes."""
    if m.spike_ops_included:  # Loihi: SOPs and neuron updates pay their memory in their own figures
        return c.macs * m.weight_pj + 2 * c.recurrent_state_updates * m.state_pj
    return weight_reads(c) * m.weight_pj + 2 * state_accesses(c) * m.state_pj


def ann_memory_energy_pj(c: LayerCounts, m: MemoryModel) -> float:
    """Memory energy (pJ) of the ANN-equivalent: a weight read per dense MAC, the same state."""
    return c.dense_macs * m.weight_pj + 2 * state_accesses(c) * m.state_pj


def _round(x: float) -> float:
    return float(f"{x:.6g}")


def _size(module: nn.Module) -> str:
    """A layer's size as its shape: ``in->out`` of a synapse, ``n`` neurons, ``in->hidden`` of an RNN."""
    for a, b in (("in_features", "out_features"), ("input_size", "hidden_size"), ("in_channels", "out_channels")):
        if hasattr(module, a) and hasattr(module, b):
            return f"{getattr(module, a)}->{getattr(module, b)}"
    return str(module.size) if isinstance(getattr(module, "size", None), int) else ""


def _layer(c: LayerCounts, n: int, module: nn.Module, presets, memories) -> dict[str, Any]:
    sparsity = c.activation_sparsity
    return {
        "module": c.module, "size": _size(module), "macs": c.macs / n, "effective_macs": c.effective_macs / n,
        "sops": c.sops / n, "dense_macs": c.dense_macs / n, "neuron_updates": c.neuron_updates / n,
        "membrane_updates": c.neuron_updates / n, "fft_ops": (c.fft_mults + c.fft_adds) / n,
        "activation_sparsity": None if sparsity is None else _round(sparsity),
        "weight_reads": weight_reads(c) / n, "state_reads": state_accesses(c) / n,
        "state_writes": state_accesses(c) / n,
        "energy_pj": {p.name: _round(snn_energy_pj(c, p) / n) for p in presets},
        "memory_energy_pj": {m.preset: _round(memory_energy_pj(c, m) / n) for m in memories},
        "qann_energy_pj": {p.name: _round(qann_energy_pj(c, p) / n) for p in presets},
        "qann_memory_energy_pj": {m.preset: _round(qann_memory_energy_pj(c, m) / n) for m in memories},
    }


def _break_even(c: LayerCounts, presets, memories) -> dict[str, Any]:
    """A layer that reads spikes: its spike rate, their source, and the rate at which it breaks even."""
    steps = c.source_steps
    return {
        "source": c.spike_source or None, "steps": steps, "bits": activation_bits(steps),
        "spike_rate": _round(c.input_spike_rate),
        "rate_with_memory": {p.name: _round(break_even_rate(
            steps, p, m.weight_pj, 0.0 if m.spike_ops_included else m.weight_pj)) for p, m in zip(presets, memories)},
        "rate_compute_only": {p.name: _round(break_even_rate(steps, p, 0.0, 0.0)) for p in presets},
    }


def estimate_energy(model: nn.Module, batch: Any, cfg: EnergyConfig | None = None) -> dict[str, Any]:
    """The energy report of ``model`` on ``batch`` (a ``TrajBatch`` or a tensor).

    Keys: ``params``, ``samples``, ``macs_per_sample``, ``sops_per_sample``,
    ``dense_macs_per_sample``, ``neuron_updates_per_sample``,
    ``fft_ops_per_sample``, ``energy_pj`` and ``ann_energy_pj`` (compute only,
    per preset, per sample), ``firing_rate`` and ``input_spike_rate`` (per
    layer), ``layers`` (per-layer counts, memory traffic and energies per
    sample); and the memory: ``weight_reads_per_sample``,
    ``state_reads_per_sample``, ``state_writes_per_sample``, ``memory`` (the
    memory model per preset), ``memory_energy_pj``, ``ann_memory_energy_pj``,
    ``total_energy_pj``, ``ann_total_energy_pj``; the quantized-ANN baseline:
    ``qann_energy_pj``, ``qann_memory_energy_pj``, ``qann_total_energy_pj``,
    ``qann_macs_per_sample`` and ``break_even`` (per layer that reads spikes:
    ``source``, ``steps``, ``bits``, ``spike_rate``, ``rate_with_memory`` and
    ``rate_compute_only`` per preset); ``neurobench`` (the counts under
    NeuroBench's names) and ``activation_sparsity`` (spiking neurons only).
    """
    cfg = cfg or EnergyConfig()
    presets = [get_preset(name) for name in cfg.presets]
    params = sum(p.numel() for p in model.parameters())
    memories = [memory_model(p.name, weight_bytes=params * memory_model(p.name, 0).word_bits // 8)
                for p in presets]
    counts = count_operations(model.eval(), batch)
    total, n = counts.total(), counts.samples
    modules = dict(model.named_modules())
    layers = {name: _layer(c, n, modules[name], presets, memories) for name, c in counts.layers.items()}
    compute = {p.name: snn_energy_pj(total, p) / n for p in presets}
    ann = {p.name: ann_energy_pj(total, p) / n for p in presets}
    memory = {m.preset: memory_energy_pj(total, m) / n for m in memories}
    ann_memory = {m.preset: ann_memory_energy_pj(total, m) / n for m in memories}
    # The QANN is priced layer by layer: each layer's spikes have their own window.
    qann = {p.name: sum(qann_energy_pj(c, p) for c in counts.layers.values()) / n for p in presets}
    qann_memory = {m.preset: sum(qann_memory_energy_pj(c, m) for c in counts.layers.values()) / n
                   for m in memories}
    sparsity = total.activation_sparsity
    return {
        "params": params,
        "samples": n,
        "macs_per_sample": _round(total.macs / n),
        "sops_per_sample": _round(total.sops / n),
        "dense_macs_per_sample": _round(total.dense_macs / n),
        "neuron_updates_per_sample": _round(total.neuron_updates / n),
        "fft_ops_per_sample": _round((total.fft_mults + total.fft_adds) / n),
        "energy_pj": {k: _round(v) for k, v in compute.items()},
        "ann_energy_pj": {k: _round(v) for k, v in ann.items()},
        "weight_reads_per_sample": _round(weight_reads(total) / n),
        "state_reads_per_sample": _round(state_accesses(total) / n),
        "state_writes_per_sample": _round(state_accesses(total) / n),
        "memory_energy_pj": {k: _round(v) for k, v in memory.items()},
        "ann_memory_energy_pj": {k: _round(v) for k, v in ann_memory.items()},
        "total_energy_pj": {k: _round(compute[k] + memory[k]) for k in compute},
        "ann_total_energy_pj": {k: _round(ann[k] + ann_memory[k]) for k in ann},
        "qann_energy_pj": {k: _round(v) for k, v in qann.items()},
        "qann_memory_energy_pj": {k: _round(v) for k, v in qann_memory.items()},
        "qann_total_energy_pj": {k: _round(qann[k] + qann_memory[k]) for k in qann},
        "qann_macs_per_sample": _round(sum(qann_macs(c) for c in counts.layers.values()) / n),
        "break_even": {name: _break_even(c, presets, memories) for name, c in counts.layers.items()
                       if c.spike_input_elements},
        "activation_sparsity": None if sparsity is None else _round(sparsity),
        "neurobench": {
            "effective_macs": _round(total.effective_macs / n), "effective_acs": _round(total.sops / n),
            "synaptic_operations": _round(total.dense_macs / n),
            "activation_sparsity": None if sparsity is None else _round(sparsity),
            "membrane_updates": _round(total.neuron_updates / n),
        },
        "firing_rate": {name: _round(c.firing_rate) for name, c in counts.layers.items()
                        if c.firing_rate is not None},
        "input_spike_rate": {name: _round(c.input_spike_rate) for name, c in counts.layers.items()
                             if c.input_spike_rate is not None},
        "layers": layers,
        "presets": {p.name: {"mac_pj": p.mac_pj, "ac_pj": p.ac_pj, "neuron_update_pj": p.neuron_update_pj,
                             "mult_pj": p.mult_pj, "add_pj": p.add_pj, "source": p.source} for p in presets},
        "memory": {m.preset: m.to_dict() for m in memories},
    }


def _si(x: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("K", 1e3)):
        if abs(x) >= scale:
            return f"{x / scale:.2f} {unit}"
    return f"{x:.1f}"


def _nj(pj: float) -> str:
    """Picojoules as nanojoules: 3 significant digits, whole numbers with separators from 1,000."""
    nj = pj / 1e3
    return f"{nj:,.0f}" if abs(nj) >= 1e3 else f"{nj:.3g}"


def markdown_table(rows: dict[str, dict[str, Any]], preset: str = "fp32") -> str:
    """A paper-style table, one row per named report, energies in nJ per sample under ``preset``.

    Compute + memory leads, compute only beside it, for the SNN, its quantized-ANN baseline and
    its dense ANN-equivalent. Rows with latency figures (``latency_ms``, from ``hltp bench``) get
    their batch-1 onnxruntime latency too.
    """
    with_latency = any("latency_ms" in r for r in rows.values())
    head = ["Model", "Params (K)", "MACs/sample", "SOPs/sample", "Firing rate",
            f"Energy + memory {preset} (nJ)", f"compute only {preset} (nJ)",
            f"QANN + memory {preset} (nJ)", f"QANN compute {preset} (nJ)",
            f"ANN-equiv. + memory {preset} (nJ)", f"ANN-equiv. compute {preset} (nJ)"]
    if with_latency:
        head.append("Latency b=1 ORT (ms)")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, r in rows.items():
        rates = list(r["firing_rate"].values())
        rate = f"{sum(rates) / len(rates):.3f}" if rates else "-"
        cells = [name, f"{r['params'] / 1e3:.2f}", _si(r["macs_per_sample"]), _si(r["sops_per_sample"]), rate,
                 *(_nj(r[key][preset]) for key in ("total_energy_pj", "energy_pj", "qann_total_energy_pj",
                                                   "qann_energy_pj", "ann_total_energy_pj", "ann_energy_pj"))]
        if with_latency:
            ort = (r.get("latency_ms") or {}).get("onnxruntime")
            cells.append(f"{ort['median']:.3f}" if ort else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def layer_table(report: dict[str, Any], preset: str = "fp32") -> str:
    """The per-layer table of one report: counts, sparsity, memory traffic and energy (nJ) per sample."""
    head = ["Layer", "Module", "Size", "MACs", "Eff. MACs", "SOPs", "Membrane upd.", "Act. sparsity", "FFT ops",
            "Weight reads", "State R/W", f"Compute + memory {preset} (nJ)", f"Compute {preset} (nJ)",
            f"QANN + memory {preset} (nJ)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, c in report["layers"].items():
        sparsity = "-" if c["activation_sparsity"] is None else f"{c['activation_sparsity']:.3f}"
        cells = [name or "(top)", c["module"], c["size"] or "-", _si(c["macs"]), _si(c["effective_macs"]),
                 _si(c["sops"]), _si(c["membrane_updates"]), sparsity, _si(c["fft_ops"]), _si(c["weight_reads"]),
                 f"{_si(c['state_reads'])} / {_si(c['state_writes'])}",
                 _nj(c["energy_pj"][preset] + c["memory_energy_pj"][preset]), _nj(c["energy_pj"][preset]),
                 _nj(c["qann_energy_pj"][preset] + c["qann_memory_energy_pj"][preset])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def break_even_lines(report: dict[str, Any], preset: str = "fp32") -> list[str]:
    """Each layer that reads spikes: its spike rate against the rate at which it breaks even with the QANN."""
    if not report["break_even"]:
        return ["break-even spike rate: no layer reads spikes (the spiking layers' outputs leave as analog "
                "features), so no product is cheaper as synaptic operations"]
    lines = [f"spike rate against the break-even rate with its quantized-ANN layer ({preset}, with memory; "
             "compute only in brackets):"]
    for name, b in report["break_even"].items():
        be, be_c = b["rate_with_memory"][preset], b["rate_compute_only"][preset]
        verdict = "SNN cheaper" if b["spike_rate"] < be else f"SNN dearer, {b['spike_rate'] / be:.1f}x the rate"
        origin = (f"spikes of {b['source']} over {b['steps']} steps" if b["source"]
                  else "a binary input no neuron emitted (1 step)")
        lines.append(f"  {name}: {origin} ({b['bits']}-bit QANN activations): rate {b['spike_rate']:.4f} vs break-even "
                     f"{be:.4f} ({be_c:.4f}): {verdict}")
    return lines


def summary_lines(report: dict[str, Any]) -> list[str]:
    """Model size, NeuroBench metrics and energies per preset (nJ per sample), one line each."""
    nb = report["neurobench"]
    sparsity = "-" if nb["activation_sparsity"] is None else f"{nb['activation_sparsity']:.4f}"
    lines = [
        f"model size: {report['params']:,} parameters; layer sizes: "
        + (", ".join(f"{name} {c['size']}" for name, c in report["layers"].items() if c["size"]) or "-"),
        f"NeuroBench (per sample): effective MACs {_si(nb['effective_macs'])}, effective ACs "
        f"{_si(nb['effective_acs'])}, synaptic operations (dense) {_si(nb['synaptic_operations'])}, "
        f"activation sparsity {sparsity}, membrane updates {_si(nb['membrane_updates'])}",
        "energy per sample (nJ), SNN / quantized ANN / ANN-equivalent; with memory, then compute only:",
    ]
    for p in report["energy_pj"]:
        m = report["memory"][p]
        lines.append(f"  {p}: {_nj(report['total_energy_pj'][p])} / {_nj(report['qann_total_energy_pj'][p])} / "
                     f"{_nj(report['ann_total_energy_pj'][p])}; {_nj(report['energy_pj'][p])} / "
                     f"{_nj(report['qann_energy_pj'][p])} / {_nj(report['ann_energy_pj'][p])} "
                     f"(weights from {m['weight_memory']}, {m['weight_pj']:g} pJ per {m['word_bits']}-bit read)")
    return lines
