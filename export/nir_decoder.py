"""NIR export of the spiking trajectory decoder, and an importer back that round-trips exactly.

Shape legend: F encoding features, K maneuver one-hot width, D spiking neurons,
T_f future steps (one spiking step each).

The decoder of ``model.decoder.kind = "spiking"``
(:class:`hltp.models.decoder_spiking.SpikingTrajectory`) becomes the graph

    input (F + K) -> synapse: Affine (D, F + K) -> neuron: LIF (D) -> readout: Affine (5, D)
                                                   ^          |        -> integrator: LI (5) -> output (5)
                                                   +- recurrent: Linear (D, D) <-+

The input is ``[enc | code]`` held for T_f steps (the encoding's and the code's
synapses are one Affine over the concatenation); the output at step t is the
raw Gaussian parameters of future step t. NIR's LI is ``tau dv/dt = (v_leak - v)
+ r I``; our ``V = beta V + I`` is its Euler step with ``tau = dt / (1 - beta)``,
``r = tau / dt``, ``v_leak = 0``, as for the LIF (:func:`hltp_export.nir.lif_node`).

What NIR cannot express, carried in metadata: the LIF's soft reset (see
:mod:`hltp_export.nir`); that the input is held for ``steps`` = T_f steps; the
exact ``beta`` of the LI (``tau`` is infinite at ``beta = 1``). The maneuver
heads (softmax), the running sum of displacements and the variance/correlation
squashing of :func:`hltp.models.decoder.gaussian_params` are not neuromorphic
operations and stay on the host.

>>> import torch
>>> from hltp.models.decoder_spiking import SpikingTrajectory
>>> _ = torch.manual_seed(0)
>>> traj = SpikingTrajectory(6, 5, hidden=8, fut_steps=4)
>>> graph = decoder_to_nir(traj)
>>> sorted(graph.nodes)
['input', 'integrator', 'neuron', 'output', 'readout', 'recurrent', 'synapse']
>>> enc, codes = torch.randn(3, 6), torch.eye(5)[None, :2]
>>> with torch.no_grad():
...     bool(torch.equal(decoder_from_nir(graph)(enc, codes), traj(enc, codes)))
True
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

import fasnn
from hltp.errors import UserError
from hltp.models.decoder_spiking import SpikingTrajectory
from hltp_export.nir import _numpy, lif_neuron_config, lif_node


def decoder_to_nir(traj) -> Any:
    """The NIR graph of a ``SpikingTrajectory`` (weights as float32 arrays)."""
    import nir

    cell, readout = traj.cell, traj.readout
    weight = cell.synapse.weight
    if traj.code_in is not None:
        weight = torch.cat([weight, traj.code_in.weight], dim=1)  # (D, F + K): [enc | code]
    beta = readout.integrator.beta.clamp(0.0, 1.0)  # what the forward pass uses
    dt = 1.0
    with np.errstate(divide="ignore"):
        tau = (dt / (1.0 - _numpy(beta))).astype(np.float32)
    nodes = {
        "input": nir.Input(input_type={"input": np.array([weight.shape[1]])}),
        "synapse": nir.Affine(weight=_numpy(weight), bias=_numpy(cell.synapse.bias)),
        "neuron": lif_node(cell.neuron),
        "recurrent": nir.Linear(weight=_numpy(cell.recurrent.weight)),
        "readout": nir.Affine(weight=_numpy(readout.synapse.weight), bias=_numpy(readout.synapse.bias)),
        "integrator": nir.LI(tau=tau, r=tau / np.float32(dt), v_leak=np.zeros_like(tau),
                             metadata={"beta": _numpy(beta).tolist(), "dt": dt}),
        "output": nir.Output(output_type={"output": np.array([readout.synapse.out_features])}),
    }
    edges = [("input", "synapse"), ("synapse", "neuron"), ("neuron", "recurrent"), ("recurrent", "neuron"),
             ("neuron", "readout"), ("readout", "integrator"), ("integrator", "output")]
    meta = {"producer": "hltp_export.nir_decoder", "layer": "hltp SpikingTrajectory", "steps": traj.fut_steps,
            "encoding_features": cell.in_features, "held_input": True}
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata=meta)


def decoder_from_nir(graph, code_width: int | None = None):
    """A ``SpikingTrajectory`` from a graph made by :func:`decoder_to_nir` (or read back by ``nir.read``)."""
    nodes, meta = graph.nodes, dict(graph.metadata or {})
    lif = nodes["neuron"]
    neuron_config = lif_neuron_config(lif)
    lif_meta = dict(lif.metadata or {})
    weight = np.asarray(nodes["synapse"].weight, dtype=np.float32)  # (D, F + K)
    hidden, width = weight.shape
    features = int(meta.get("encoding_features", width if code_width is None else width - code_width))
    traj = SpikingTrajectory(features, width - features, hidden=hidden, fut_steps=int(meta["steps"]))
    cell, readout = traj.cell, traj.readout
    cell.neuron = fasnn.AdaptiveLeaky(hidden, adaptive_threshold=bool(lif_meta.get("adaptive_threshold", True)),
                                      neuron_config=neuron_config)
    with torch.no_grad():
        cell.neuron.beta.fill_(float(lif_meta["beta"]))
        cell.synapse.weight.copy_(torch.from_numpy(weight[:, :features]))
        if traj.code_in is not None:
            traj.code_in.weight.copy_(torch.from_numpy(weight[:, features:]))
        cell.synapse.bias.copy_(torch.from_numpy(np.asarray(nodes["synapse"].bias, dtype=np.float32)))
        cell.recurrent.weight.copy_(torch.from_numpy(np.asarray(nodes["recurrent"].weight, dtype=np.float32)))
        cell.neuron.threshold.copy_(torch.from_numpy(np.asarray(lif.v_threshold, dtype=np.float32)))
        readout.synapse.weight.copy_(torch.from_numpy(np.asarray(nodes["readout"].weight, dtype=np.float32)))
        readout.synapse.bias.copy_(torch.from_numpy(np.asarray(nodes["readout"].bias, dtype=np.float32)))
        readout.integrator.beta.copy_(torch.tensor(nodes["integrator"].metadata["beta"], dtype=torch.float32))
    return traj


def spiking_decoder(model: torch.nn.Module):
    """The ``SpikingTrajectory`` of ``model``'s decoder, or a :class:`~hltp.errors.UserError`."""
    traj = getattr(getattr(model, "decoder", None), "trajectory", None)
    if not isinstance(traj, SpikingTrajectory):
        raise UserError(f"{type(model).__name__} has no spiking decoder (train it with "
                        "--set model.decoder.kind=spiking)")
    return traj


def export_decoder_nir(model: torch.nn.Module, path, *, check: bool = True, seed: int = 0) -> dict[str, Any]:
    """Write ``model``'s spiking decoder to ``path``; with ``check``, read it back and compare outputs."""
    import nir

    traj = spiking_decoder(model)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    nir.write(str(path), decoder_to_nir(traj))
    summary = {"path": str(path), "neurons": traj.cell.hidden_features, "steps": traj.fut_steps}
    if check:
        imported = decoder_from_nir(nir.read(str(path)))
        g = torch.Generator().manual_seed(seed)
        enc = torch.randn(16, traj.cell.in_features, generator=g)  # (B, F)
        width = 0 if traj.code_in is None else traj.code_in.in_features
        codes = torch.eye(width)[None] if width else None  # (1, K, K): every one-hot code
        with torch.no_grad():
            summary["identical"] = bool(torch.equal(imported(enc, codes), traj(enc, codes)))
    return summary
