"""What an exported graph says about itself: ``metadata_props`` and a doc string on
every input and output, so a user can run the file without this package.

Every graph (features, tracks, streaming) carries these ``metadata_props``
(all strings; lists and tables as JSON):

=====================  =================================================================
key                    value
=====================  =================================================================
``hltp.graph``         ``features``, ``tracks`` or ``streaming``
``hltp.model_kind``    ``teacher``, ``student`` or ``cslstm``
``hltp.config_hash``   sha256 of the model config (canonical JSON), first 16 hex digits
``hltp.model_config``  the model config as JSON
``units``              ``metres, seconds, m/s, m/s^2, radians``
``frame``              x lateral (+ right), y longitudinal (+ driving direction)
``sample_rate_hz``     5 (history and future steps are 0.2 s apart)
``history_steps``      T_h the graph takes, the present last
``future_steps``       T_f predicted (0.2 s ... T_f * 0.2 s ahead)
``traj_layout``        ``mu_x,mu_y,sigma_x,sigma_y,rho`` (the last axis of ``traj``)
``mode_order``         ``m = lon * n_lat + lat``
``lat_classes``        JSON list, e.g. ``["keep", "left", "right"]``
``lon_classes``        JSON list, e.g. ``["normal", "brake"]``
``hltp_version``       the exporting ``hltp``
``fasnn_version``      the exporting ``fasnn``
=====================  =================================================================

>>> meta = graph_metadata("student", {"hist_steps": 8, "n_lat": 3, "n_lon": 2},
...                       graph="tracks", hist_steps=8, fut_steps=25)
>>> meta["mode_order"], meta["lon_classes"], meta["history_steps"]
('m = lon * n_lat + lat', '["normal", "brake"]', '8')
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any

import fasnn
import hltp
from hltp.config import to_dict
from hltp.data.batch import STEP_S
from hltp.data.maneuvers import LAT_NAMES, LON_NAMES
from hltp.io import atomic_open
from hltp.models.output import TRAJ_FIELDS
from hltp_export.samples import model_hist_steps
from hltp_export.tracks import INPUT_DOCS as TRACKS_INPUT_DOCS

TRAJ_DOC = (f"(B, M, T_f, 5) per mode m and future step k (k + 1) * {STEP_S:g} s ahead: mu_x, mu_y (metres, "
            "relative to the target's present position, x lateral + right, y longitudinal + driving "
            "direction), sigma_x, sigma_y (m, > 0), rho (correlation, |rho| < 1); mode m = lon * n_lat + lat")

OUTPUT_DOCS = {
    "traj": TRAJ_DOC,
    "lat_prob": "(B, n_lat) probabilities of the lateral maneuvers (metadata lat_classes), sum 1",
    "lon_prob": "(B, n_lon) probabilities of the longitudinal maneuvers (metadata lon_classes), sum 1",
    "spike": "(B, H) spikes of the FA-SNN at this step (0 or 1)",
}

INPUT_DOCS = {
    # Feature graph: the model-input fields of hltp.data.batch.TrajBatch.
    "hist": "(B, T_h, 2) target positions (m), relative to its present position, oldest first",
    "nbr_hist": "(B, 39, T_h, 2) neighbour positions per grid cell g = lane * 13 + row (m, relative "
                "to the target's present position), 0 where empty",
    "nbr_mask": "(B, 39) bool, grid cell holds a neighbour",
    "visual": "(B, 40, T_h, 4) visual vectors S: agent 0 the target (x, y, v, a), agent 1 + g the "
              "neighbour of cell g relative to the target (dx, dy, dv, da); m, m/s, m/s^2",
    "visual_weight": "(B, 40, T_h) visual-sector weights H in [0, 1], agent 0 always 1",
    "context": "(B, 40, T_h, 2) context matrices M: agent 0 (v, heading), others (dv, dheading); "
               "m/s, rad",
    "agent_mask": "(B, 40) bool, agent present (agent 0 always)",
    # Streaming graph.
    "visual_t": "(B, 40, 4) visual vectors S of this 5 Hz step",
    "weight_t": "(B, 40) visual-sector weights H of this step",
    "v": "(B, H) state: membrane voltage after the last reset; zeros at a window's start",
    "dft_re": "(K, B, H) state: running DFT sums of the pre-firing voltage, real part; zeros at start",
    "dft_im": "(K, B, H) state: the same, imaginary part; zeros at start",
    "step": "() float state: position in the window, 0 .. T_h - 1; 0 at start",
    "spike_count": "(B, H) state: spikes so far in the window; zeros at start",
    "prev_pos": "(B, 2) state: the target's position at the previous step (m); zeros at start",
}


def output_doc(name: str) -> str:
    """The doc string of an output, state outputs (``*_next``) and spike probes included."""
    if name in OUTPUT_DOCS:
        return OUTPUT_DOCS[name]
    if name.endswith("_next") and name[:-5] in INPUT_DOCS:
        return f"next value of the state input {name[:-5]}: feed it back at the next step"
    kind, _, neuron = name.partition(".")
    if kind == "spikes":
        return f"(S, B, H) spikes of spiking layer {neuron} at every step (0 or 1)"
    if kind == "v_margin":
        return f"(S, B, H) pre-firing voltage minus threshold of {neuron} (a spike where > 0)"
    raise KeyError(f"no doc string for graph output {name!r}")


def config_hash(model_config: dict[str, Any]) -> str:
    """First 16 hex digits of the sha256 of the config's canonical JSON."""
    text = json.dumps(model_config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def graph_metadata(kind: str, model_config: dict[str, Any], *, graph: str, hist_steps: int,
                   fut_steps: int) -> dict[str, str]:
    """The ``metadata_props`` of a graph of a ``kind`` model (see the module doc)."""
    n_lat = int(model_config.get("n_lat", len(LAT_NAMES)))
    n_lon = int(model_config.get("n_lon", 2))
    return {
        "hltp.graph": graph,
        "hltp.model_kind": kind,
        "hltp.config_hash": config_hash(model_config),
        "hltp.model_config": json.dumps(model_config, sort_keys=True),
        "units": "metres, seconds, m/s, m/s^2, radians",
        "frame": "x lateral (+ right), y longitudinal (+ driving direction); trajectories relative "
                 "to the target's present position",
        "sample_rate_hz": f"{1 / STEP_S:g}",
        "history_steps": str(hist_steps),
        "future_steps": str(fut_steps),
        "traj_layout": ",".join(TRAJ_FIELDS),
        "mode_order": "m = lon * n_lat + lat",
        "lat_classes": json.dumps(list(LAT_NAMES[:n_lat])),
        "lon_classes": json.dumps(list(LON_NAMES[:n_lon])),
        "hltp_version": hltp.__version__,
        "fasnn_version": fasnn.__version__,
    }


def annotate(path: str | Path, metadata: dict[str, str], input_docs: dict[str, str] | None = None) -> None:
    """Write ``metadata`` and a doc string on every input and output into the ONNX file.

    ``input_docs`` adds to (or overrides) :data:`INPUT_DOCS`; a graph value with
    no doc string is an error, so no input or output can go undocumented. The
    file is rewritten atomically.
    """
    import onnx

    docs = {**INPUT_DOCS, **(input_docs or {})}
    proto = onnx.load(str(path))
    for value in proto.graph.input:
        if value.name not in docs:
            raise KeyError(f"no doc string for graph input {value.name!r}")
        value.doc_string = docs[value.name]
    for value in proto.graph.output:
        value.doc_string = output_doc(value.name)
    del proto.metadata_props[:]
    for key, text in metadata.items():
        proto.metadata_props.add(key=key, value=text)
    proto.doc_string = (f"HLTP++ {metadata.get('hltp.model_kind', '')} predictor "
                        f"({metadata.get('hltp.graph', '')} inputs); see metadata_props for units, "
                        "rates and the output layout")
    with atomic_open(path, "wb") as f:
        f.write(proto.SerializeToString())


def describe(path: str | Path, kind: str, model, *, graph: str, hist_steps: int, fut_steps: int,
             pooling=None, quantization: str | None = None) -> dict[str, str]:
    """Annotate the exported graph of ``model`` at ``path`` (the ``hltp-export onnx`` hook).

    ``hist_steps``/``fut_steps`` are those of the export's sample batch; the graph
    takes the model's own history of them. A tracks graph also records the
    visual-pooling config it builds H with (``hltp.pooling``), a quantized one how
    (``hltp.quantization``). Returns the metadata.
    """
    meta = graph_metadata(kind, to_dict(model.cfg), graph=graph,
                          hist_steps=model_hist_steps(model, hist_steps), fut_steps=fut_steps)
    docs = None
    if graph == "tracks":
        docs = TRACKS_INPUT_DOCS
        meta["hltp.pooling"] = json.dumps(dataclasses.asdict(pooling), sort_keys=True)
    if quantization:
        meta["hltp.quantization"] = quantization
    annotate(path, meta, docs)
    return meta
