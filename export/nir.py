"""NIR export of ``fasnn.FASNN`` layers, and an importer back to ``fasnn`` that round-trips exactly.

Shape legend: F input features, H neurons.

A layer becomes the graph ``input (F) -> synapse: Affine (H, F) -> neuron: LIF (H) -> output (H)``.
NIR's LIF is ``tau dv/dt = (v_leak - v) + r I``, spike when ``v > v_threshold``.
Our step ``V_pre = beta (V - U) + U + I`` is its forward-Euler step with

    tau = dt / (1 - beta),   r = tau / dt,   v_leak = U,

the convention snntorch's NIR bridge uses, so NIR tools that step with Euler
reproduce the leak and the input scaling. Each threshold ``U0`` is its own
entry of ``v_threshold`` (a vector of H, not one shared value).

What NIR can and cannot express:

* it **can** express the leak, the rest voltage, the input scaling, per-neuron
  thresholds, the synaptic weights and bias;
* it **cannot** express fasnn's **soft reset** ``V <- V - U0`` (subtract the
  threshold): NIR's LIF resets *to a value*, ``v <- v_reset``. The graph
  carries ``v_reset = 0`` and the node metadata ``{"reset": "subtract"}``;
  a NIR tool that ignores metadata runs a hard reset to 0 and will diverge
  after the first spike. For the same reason :func:`from_nir` refuses an LIF
  node without that metadata (a genuine reset-to-value neuron fasnn cannot run);
* it has no node for the **Fourier features** (the spectrum of ``V_pre``) nor
  for the surrogate gradient, the threshold floor or the adaptive-threshold
  flag: these travel in the node metadata: the layer's ``fourier``, ``spectrum``,
  ``window`` and ``adaptive_threshold``, the neuron's whole
  :class:`fasnn.NeuronConfig` (``threshold``, ``eta``, ``dt``, ``rest``, ``w_g``,
  ``s``, ``min_threshold``: the exact ``eta`` and ``dt`` so that ``beta`` is
  recomputed bit for bit) and ``beta`` itself; :func:`lif_neuron_config` reads
  the config back.

>>> import torch, fasnn
>>> torch.manual_seed(0) and None
>>> layer = fasnn.FASNN(3, 4, window=5)
>>> graph = to_nir(layer)
>>> sorted(graph.nodes), graph.nodes["neuron"].v_threshold.shape
(['input', 'neuron', 'output', 'synapse'], (4,))
>>> x = torch.randn(5, 2, 3)
>>> bool((from_nir(graph)(x).spikes == layer(x).spikes).all())
True
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

import fasnn
from fasnn.config import FIELDS as NEURON_FIELDS
from hltp.errors import UserError

RESET_KEY = "reset"
SUBTRACT = "subtract"


def _numpy(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().copy()


def lif_node(neuron, extra: dict[str, Any] | None = None) -> Any:
    """The NIR LIF of a ``fasnn.AdaptiveLeaky`` (Euler convention, soft reset and fasnn's own
    parameters in the metadata, plus ``extra``)."""
    import nir

    h, cfg = neuron.size, neuron.neuron_config
    beta = float(neuron.beta)
    tau = np.full(h, cfg.dt / (1.0 - beta), dtype=np.float32)
    meta = {RESET_KEY: SUBTRACT, **cfg.to_dict(), "beta": beta,
            "adaptive_threshold": bool(neuron.adaptive_threshold), **(extra or {})}
    return nir.LIF(tau=tau, r=tau / np.float32(cfg.dt), v_leak=np.full(h, cfg.rest, dtype=np.float32),
                   v_threshold=_numpy(neuron.threshold), v_reset=np.zeros(h, dtype=np.float32), metadata=meta)


def lif_neuron_config(lif) -> fasnn.NeuronConfig:
    """The :class:`fasnn.NeuronConfig` of a NIR LIF: the one :func:`lif_node` stores in its
    metadata, else (a graph of another tool) what its arrays imply, fasnn's defaults for the rest."""
    meta = dict(lif.metadata or {})
    if meta.get(RESET_KEY) != SUBTRACT:
        raise ValueError("this NIR LIF resets to v_reset; fasnn neurons reset by subtracting the "
                         "threshold, so the graph cannot be run by fasnn exactly")
    thresholds = np.asarray(lif.v_threshold, dtype=np.float32)  # (H,)
    known = {k: float(meta[k]) for k in NEURON_FIELDS if k in meta}
    dt = known.setdefault("dt", 1.0)
    if "eta" not in known:  # invert the Euler step of lif_node
        known["eta"] = float(-dt / np.log(1.0 - dt / _uniform(np.asarray(lif.tau), "time constant")))
    known.setdefault("rest", _uniform(np.asarray(lif.v_leak), "rest voltage"))
    known.setdefault("threshold", float(thresholds.max()))
    known.setdefault("min_threshold", min(fasnn.NeuronConfig.min_threshold, float(thresholds.min())))
    return fasnn.NeuronConfig(**known)


def to_nir(layer) -> Any:
    """The NIR graph of one ``fasnn.FASNN`` layer (weights as float32 arrays)."""
    import nir

    h = layer.hidden_features
    bias = layer.synapse.bias
    meta = {"fourier": bool(layer.fourier), "spectrum": layer.spectrum_kind,
            "window": -1 if layer.window is None else int(layer.window)}
    nodes = {
        "input": nir.Input(input_type={"input": np.array([layer.in_features])}),
        "synapse": nir.Affine(
            weight=_numpy(layer.synapse.weight),
            bias=_numpy(bias) if bias is not None else np.zeros(h, dtype=np.float32),
            metadata={"has_bias": bias is not None},
        ),
        "neuron": lif_node(layer.neuron, meta),
        "output": nir.Output(output_type={"output": np.array([h])}),
    }
    edges = [("input", "synapse"), ("synapse", "neuron"), ("neuron", "output")]
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata={"producer": "hltp_export.nir", "layer": "fasnn.FASNN"})


def _uniform(values: np.ndarray, what: str) -> float:
    if not np.all(values == values.flat[0]):
        raise ValueError(f"fasnn neurons share one {what}; this NIR LIF has per-neuron values")
    return float(values.flat[0])


def from_nir(graph) -> "torch.nn.Module":
    """A ``fasnn.FASNN`` from a graph made by :func:`to_nir` (or read back by ``nir.read``)."""
    kinds = {name: type(node).__name__ for name, node in graph.nodes.items()}
    affines = [n for n, k in kinds.items() if k == "Affine"]
    lifs = [n for n, k in kinds.items() if k == "LIF"]
    if len(affines) != 1 or len(lifs) != 1:
        raise ValueError(f"expected one Affine and one LIF node, got {kinds}")
    syn, lif = graph.nodes[affines[0]], graph.nodes[lifs[0]]
    neuron_config = lif_neuron_config(lif)
    meta = dict(lif.metadata or {})
    weight = np.asarray(syn.weight, dtype=np.float32)  # (H, F)
    hidden, in_features = weight.shape
    window = int(meta.get("window", -1))
    has_bias = bool((syn.metadata or {}).get("has_bias", True))
    thresholds = np.asarray(lif.v_threshold, dtype=np.float32)  # (H,)
    layer = fasnn.FASNN(
        in_features, hidden,
        adaptive_threshold=bool(meta.get("adaptive_threshold", True)),
        fourier=bool(meta.get("fourier", False)), spectrum=str(meta.get("spectrum", "paper")),
        window=None if window < 0 else window, bias=has_bias, neuron_config=neuron_config,
    )
    with torch.no_grad():
        layer.synapse.weight.copy_(torch.from_numpy(weight))
        if has_bias:
            layer.synapse.bias.copy_(torch.from_numpy(np.asarray(syn.bias, dtype=np.float32)))
        layer.neuron.threshold.copy_(torch.from_numpy(thresholds))
    return layer


def fasnn_layers(model: torch.nn.Module) -> list[tuple[str, torch.nn.Module]]:
    """(name, layer) of every ``fasnn.FASNN`` in ``model``."""
    return [(n, m) for n, m in model.named_modules() if isinstance(m, fasnn.FASNN)]


def export_nir(model: torch.nn.Module, path: str | Path) -> dict[str, Any]:
    """Write the NIR graph of ``model``'s one FASNN layer to ``path``; a summary dict.

    The rest of a predictor (visual pooling, decoder LSTM) has no NIR nodes;
    only the spiking layer is exported.
    """
    import nir

    layers = fasnn_layers(model)
    if len(layers) != 1:
        raise UserError(f"NIR export needs a model with one fasnn.FASNN layer; "
                        f"{type(model).__name__} has {len(layers)}")
    name, layer = layers[0]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    nir.write(str(path), to_nir(layer))
    return {"path": str(path), "layer": name, "in_features": layer.in_features,
            "neurons": layer.hidden_features, "nodes": ["input", "synapse", "neuron", "output"]}


def check_round_trip(model: torch.nn.Module, path: str | Path, *, steps: int | None = None,
                     batch: int = 16, seed: int = 0) -> tuple[bool, int]:
    """Read ``path``, import it to fasnn and run both layers on one random input.

    Returns (spikes and voltages identical, neuron steps compared).
    """
    import nir

    (_, layer), = fasnn_layers(model)
    imported = from_nir(nir.read(str(path)))
    steps = steps or layer.window or 8
    g = torch.Generator().manual_seed(seed)
    x = 2.0 * torch.randn(steps, batch, layer.in_features, generator=g)  # (T, B, F)
    with torch.no_grad():
        want, got = layer(x), imported(x)
    same = bool(torch.equal(want.spikes, got.spikes) and torch.equal(want.voltage, got.voltage))
    return same, want.spikes.numel()
