"""A graph that starts from tracks: positions in, the scene features built in-graph.

Shape legend: B batch, N neighbour slots, T = T_h the model's own history steps
(the student's 8, the teacher's and CS-LSTM's 16), G = 39 grid cells, A = 1 + G
agents.

Inputs (metres, 5 Hz, oldest step first, the present last; x lateral, + to the
right; y longitudinal, + in the driving direction; any fixed origin):

==================  ===========  ==================================================
input               shape        meaning
==================  ===========  ==================================================
``target_xy``       (B, T, 2)    the target's positions
``neighbour_xy``    (B, N, T, 2) up to N other vehicles' positions at the same times
``neighbour_lane``  (B, N) int64 each one's lane minus the target's at the present:
                                 -1 left, 0 same, +1 right (anything else: ignored)
``neighbour_mask``  (B, N) bool  slot holds a vehicle seen at all T steps
==================  ===========  ==================================================

In the graph, as :mod:`hltp.data` prepares a sample (``grid``, ``scene``,
``dataset``): positions are taken relative to the target's present position;
each neighbour within +-90 ft lands in cell ``(lane + 1) * 13 + round((dy + 90 ft)
/ 15 ft)`` of the 13 x 3 grid (several in one cell: the **last slot wins**, as
CS-LSTM keeps the highest vehicle id, so order the slots by vehicle id); speeds,
accelerations and headings come from the positions (:func:`step_kinematics`);
then S, H and M and the model.

The one difference from prepared data: a prepared sample takes speed and
acceleration from its source (NGSIM's ``v_Vel``/``v_Acc``, or 10 Hz position
differences) and its first step's heading from the step before the window,
which a graph of T positions does not see. :func:`verify_tracks` therefore
checks the geometry exactly, by feeding the prepared kinematics to the same
torch code, and reports what deriving them from positions changes.

>>> import torch
>>> pos = torch.tensor([[0.0, 0.0], [0.0, 6.0], [0.0, 13.0]])   # 30 then 35 m/s
>>> v, a, heading = step_kinematics(pos)
>>> v.tolist(), a.tolist(), heading.tolist()
([30.0, 30.0, 35.0], [25.0, 25.0, 25.0], [0.0, 0.0, 0.0])
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from hltp.config import from_dict
from hltp.data.batch import GRID_CELLS, GRID_ROWS, STEP_S, TrajBatch
from hltp.data.dataset import open_prepared
from hltp.data.grid import CELL_LENGTH_M, GRID_RANGE_M
from hltp.data.scene import HEADING_MIN_STEP_M, KMH, VisualPoolingConfig
from hltp_export.onnx import (ExportError, ExportReport, FlatPredictor, VerifyReport, _compare_float,
                              _compare_spikes, _graph_summary, _numpy, _onnx_export, _summary,
                              ort_session, passes_checker)
from hltp_export.adapters import export_view
from hltp_export.samples import data_samples, model_hist_steps, repeat_to

INPUT_NAMES = ("target_xy", "neighbour_xy", "neighbour_lane", "neighbour_mask")
INPUT_DOCS = {
    "target_xy": "(B, T_h, 2) the target's positions (m) at 5 Hz, oldest first, the present last; "
                 "x lateral (+ right), y longitudinal (+ driving direction), any fixed origin",
    "neighbour_xy": "(B, N, T_h, 2) other vehicles' positions (m) at the same times and frame; "
                    "within +-90 ft of the target at the present; order slots by vehicle id "
                    "(in a shared grid cell the last slot wins)",
    "neighbour_lane": "(B, N) int64 lane of each neighbour minus the target's at the present: "
                      "-1 left, 0 same, +1 right; other values are ignored",
    "neighbour_mask": "(B, N) bool, slot holds a vehicle observed at all T_h steps",
}
FEATURE_FIELDS = ("nbr_hist", "nbr_mask", "visual", "visual_weight", "context")


def wrap_angle(a: Tensor) -> Tensor:
    """Angles in [-pi, pi) (:func:`hltp.data.scene.wrap_angle`)."""
    return a - (2 * math.pi) * torch.floor((a + math.pi) / (2 * math.pi))


def step_kinematics(pos: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Speed (m/s), acceleration (m/s^2) and heading (rad) per step from 5 Hz positions.

    ``pos`` (..., T, 2), T >= 3 -> three (..., T). Backward differences over one
    0.2 s step; the first step takes the second's values (it has no step before
    it). The heading is :func:`hltp.data.scene.headings`' rule: ``atan2(dx, dy)``
    of the increment, 0 where it is under 0.1 m.
    """
    d = pos[..., 1:, :] - pos[..., :-1, :]                       # (..., T-1, 2)
    dist = torch.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)           # (..., T-1)
    heading = torch.where(dist < HEADING_MIN_STEP_M, torch.zeros_like(dist),
                          torch.atan2(d[..., 0], d[..., 1]))
    speed = dist / STEP_S
    accel = (speed[..., 1:] - speed[..., :-1]) / STEP_S          # (..., T-2)
    first = lambda x: x[..., :1]  # noqa: E731
    return (torch.cat([first(speed), speed], -1), torch.cat([first(accel), first(accel), accel], -1),
            torch.cat([first(heading), heading], -1))


def visual_weights(rel: Tensor, heading0: Tensor, v0: Tensor, cfg: VisualPoolingConfig) -> Tensor:
    """H (..., T) of neighbours at offsets ``rel`` (..., T, 2) (:func:`hltp.data.scene.visual_weights`)."""
    bearing = torch.abs(wrap_angle(torch.atan2(rel[..., 0], rel[..., 1]) - heading0))
    edges = torch.tensor([t * KMH for t in cfg.speed_thresholds_kmh[1:]], dtype=v0.dtype)
    band = (v0[..., None] >= edges).sum(-1)                      # (..., T) speed band index
    half = torch.tensor([math.radians(h) for h in cfg.central_half_angle_deg], dtype=rel.dtype)[band]
    peripheral = torch.tensor(cfg.peripheral_weight, dtype=rel.dtype)[band]
    beyond = torch.clamp(bearing - half, min=0.0)
    if cfg.ramp_deg > 0:
        fade = torch.clamp(1 - beyond / math.radians(cfg.ramp_deg), 0.0, 1.0)
    else:
        fade = (beyond == 0).to(rel.dtype)
    return peripheral + (1 - peripheral) * fade


def grid_neighbours(nbr_xy: Tensor, lane: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """Neighbour slots onto the 13 x 3 grid (:mod:`hltp.data.grid`).

    ``nbr_xy`` (B, N, T, 2) relative to the target's present position, ``lane``
    (B, N) relative lanes, ``mask`` (B, N) -> ``nbr_hist`` (B, G, T, 2) and
    ``nbr_mask`` (B, G); in a shared cell the highest slot wins.
    """
    dy = nbr_xy[:, :, -1, 1]                                     # (B, N) offset at the present
    row = torch.floor((dy + GRID_RANGE_M) / CELL_LENGTH_M + 0.5)
    ok = mask & (torch.abs(dy) < GRID_RANGE_M) & (lane >= -1) & (lane <= 1)
    cell = torch.where(ok, (lane + 1).to(dy.dtype) * GRID_ROWS + row, torch.full_like(dy, -1.0))
    cells = torch.arange(GRID_CELLS, dtype=dy.dtype)
    onehot = (cell[..., None] == cells).to(dy.dtype)             # (B, N, G)
    slot = torch.cumsum(torch.ones_like(dy), dim=1)              # (B, N) 1 .. N
    score = onehot * slot[..., None]                             # (B, N, G)
    best = score.amax(dim=1, keepdim=True)                       # (B, 1, G)
    chosen = onehot * (score == best).to(dy.dtype)               # (B, N, G) one slot per cell
    clean = torch.where(mask[..., None, None], nbr_xy, torch.zeros_like(nbr_xy))
    nbr_hist = torch.einsum("bng,bntc->bgtc", chosen, clean)     # (B, G, T, 2)
    return nbr_hist, best[:, 0] > 0


@dataclass
class Kinematics:
    """Per agent (B, A, T): speed, acceleration, heading; agent 0 the target."""

    v: Tensor
    a: Tensor
    heading: Tensor


def scene_batch(target_xy: Tensor, neighbour_xy: Tensor, neighbour_lane: Tensor, neighbour_mask: Tensor,
                pooling: VisualPoolingConfig, kinematics: Kinematics | None = None) -> TrajBatch:
    """The model-input fields of a :class:`TrajBatch` from tracks (ground truth zero).

    ``kinematics`` replaces the speeds, accelerations and headings derived
    from the positions (for checks against prepared data).
    """
    b = target_xy.shape[0]
    ref = target_xy[:, -1]                                       # (B, 2)
    hist = target_xy - ref[:, None]                              # (B, T, 2)
    nbr_hist, nbr_mask = grid_neighbours(neighbour_xy - ref[:, None, None], neighbour_lane,
                                         neighbour_mask)
    if kinematics is None:
        v, a, heading = step_kinematics(torch.cat([hist[:, None], nbr_hist], 1))  # (B, A, T) each
    else:
        v, a, heading = kinematics.v, kinematics.a, kinematics.heading
    v0, a0, h0 = v[:, :1], a[:, :1], heading[:, :1]              # (B, 1, T)
    rel = nbr_hist - hist[:, None]                               # (B, G, T, 2)
    dv, da = v[:, 1:] - v0, a[:, 1:] - a0                        # (B, G, T)
    present = nbr_mask.to(hist.dtype)[:, :, None]                # (B, G, 1)
    s_n = torch.cat([rel, dv[..., None], da[..., None]], -1) * present[..., None]
    m_n = torch.stack([dv, wrap_angle(heading[:, 1:] - h0)], -1) * present[..., None]
    h_n = visual_weights(rel, h0, v0, pooling) * present
    s0 = torch.cat([hist, v0[:, 0, :, None], a0[:, 0, :, None]], -1)[:, None]  # (B, 1, T, 4)
    m0 = torch.stack([v0[:, 0], h0[:, 0]], -1)[:, None]          # (B, 1, T, 2)
    zeros = hist.new_zeros
    return TrajBatch(
        hist=hist, fut=zeros(b, 1, 2), fut_mask=zeros(b, 1), nbr_hist=nbr_hist, nbr_mask=nbr_mask,
        visual=torch.cat([s0, s_n], 1), visual_weight=torch.cat([torch.ones_like(h_n[:, :1]), h_n], 1),
        context=torch.cat([m0, m_n], 1), agent_mask=torch.cat([torch.ones_like(nbr_mask[:, :1]), nbr_mask], 1),
        lat=torch.zeros(b, dtype=torch.long), lon=torch.zeros(b, dtype=torch.long))


class TracksPredictor(nn.Module):
    """``forward(target_xy, neighbour_xy, neighbour_lane, neighbour_mask)`` -> the
    outputs of :class:`~hltp_export.onnx.FlatPredictor` (``traj``, ``lat_prob``, ...)."""

    def __init__(self, model: nn.Module, fut_steps: int, multimodal: bool, pooling: VisualPoolingConfig) -> None:
        super().__init__()
        self.flat = FlatPredictor(model, fut_steps, multimodal)
        self.pooling = pooling
        self.output_names = self.flat.output_names

    def forward(self, target_xy, neighbour_xy, neighbour_lane, neighbour_mask, kinematics=None):
        s = scene_batch(target_xy, neighbour_xy, neighbour_lane, neighbour_mask, self.pooling, kinematics)
        return self.flat(s.hist, s.nbr_hist, s.nbr_mask, s.visual, s.visual_weight, s.context, s.agent_mask)


def tracks_inputs(batch: TrajBatch) -> dict[str, Tensor]:
    """Graph inputs holding the neighbours of a prepared batch: one slot per grid cell
    plus one empty slot (so the export does not tie N to the 39 cells)."""
    b, g, t, _ = batch.nbr_hist.shape
    lane = (torch.arange(g) // GRID_ROWS - 1).expand(b, g)
    pad = lambda x, fill: torch.cat([x, torch.full_like(x[:, :1], fill)], 1)  # noqa: E731
    return {"target_xy": batch.hist, "neighbour_xy": pad(batch.nbr_hist, 0.0),
            "neighbour_lane": pad(lane.to(torch.int64), 0), "neighbour_mask": pad(batch.nbr_mask, False)}


def _multimodal(model: nn.Module, batch: TrajBatch) -> bool:
    with torch.no_grad():
        return model(batch.index(slice(0, 1))).lat_prob is not None


def export_tracks(model: nn.Module, sample_batch: TrajBatch, path: str | Path, *,
                  pooling: VisualPoolingConfig, opset: int | None = None) -> ExportReport:
    """Export the tracks graph of ``model`` over its own history length (batch and N dynamic)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = model.eval()
    batch = repeat_to(sample_batch, max(2, len(sample_batch)))
    batch = batch.last_steps(model_hist_steps(model, batch.hist_steps))
    module = TracksPredictor(export_view(model), batch.fut_steps, _multimodal(model, batch), pooling)
    inputs = tracks_inputs(batch)
    bdim, ndim = torch.export.Dim("batch", min=1), torch.export.Dim("neighbours", min=1)
    dynamic = ({0: bdim}, {0: bdim, 1: ndim}, {0: bdim, 1: ndim}, {0: bdim, 1: ndim})
    start = time.perf_counter()
    try:
        _onnx_export(module, tuple(inputs.values()), path, list(INPUT_NAMES), module.output_names,
                     dynamic, opset)
    except Exception as e:
        raise ExportError(f"ONNX export of the tracks graph of {type(model).__name__} failed: "
                          f"{_summary(e)}") from e
    seconds = time.perf_counter() - start
    got_opset, ins, outs, ops = _graph_summary(path)
    return ExportReport(path=str(path), model=type(model).__name__, opset=got_opset, streaming=False,
                        inputs=ins, outputs=outs, ops=ops, seconds=round(seconds, 3),
                        size_bytes=path.stat().st_size)


@dataclass
class TracksVerifyReport(VerifyReport):
    """:class:`VerifyReport` of a tracks graph, plus what positions-derived kinematics change.

    ``max_abs_err``/``max_scaled_err`` keys: ``features.<field>`` (prepared
    kinematics through the graph's torch code vs the prepared sample),
    ``prepared.<output>`` (its model outputs vs ``hltp eval``'s), ``onnx.<output>``
    (onnxruntime vs torch, kinematics from positions). ``from_positions``: the
    graph's outputs vs ``hltp eval``'s, and both RMSEs against the ground truth.
    """

    from_positions: dict[str, float] = field(default_factory=dict)


def _rmse(traj: np.ndarray, lat: np.ndarray | None, lon: np.ndarray | None, fut: np.ndarray) -> float:
    """RMSE (m) over all steps of the most likely mode's mean against ``fut``."""
    if lat is None:
        best = np.zeros(len(traj), np.int64)
    else:
        best = (lon[:, :, None] * lat[:, None, :]).reshape(len(traj), -1).argmax(1)
    mean = traj[np.arange(len(traj)), best, :, :2]
    return float(np.sqrt(((mean - fut) ** 2).sum(-1).mean()))


def verify_tracks(model: nn.Module, path: str | Path, batch: TrajBatch, *, pooling: VisualPoolingConfig,
                  kinematics: Kinematics | None, source: str = "synthetic",
                  tolerance: float = 1e-5) -> TracksVerifyReport:
    """Check the tracks graph at ``path`` on ``batch`` (prepared samples where
    ``kinematics`` is given: their speeds, accelerations and headings per agent)."""
    report = TracksVerifyReport(checker=False, samples=len(batch), source=source, tolerance=tolerance)
    if not passes_checker(path, report):
        return report
    model = model.eval()
    steps = model_hist_steps(model, batch.hist_steps)
    batch = batch.last_steps(steps)
    session = ort_session(path)
    out_names = [o.name for o in session.get_outputs()]
    module = TracksPredictor(model, batch.fut_steps, "lat_prob" in out_names, pooling)
    heads = [n for n in out_names if not n.startswith(("spikes.", "v_margin."))]
    inputs = tracks_inputs(batch)
    with torch.no_grad():
        want = dict(zip(module.output_names, map(_numpy, module(*inputs.values()))))
        flat = module.flat
        evaluated = dict(zip(flat.output_names, map(_numpy, flat(
            batch.hist, batch.nbr_hist, batch.nbr_mask, batch.visual, batch.visual_weight, batch.context,
            batch.agent_mask))))
        if kinematics is not None:
            kin = Kinematics(*(x[..., -steps:] for x in (kinematics.v, kinematics.a, kinematics.heading)))
            rebuilt = scene_batch(*inputs.values(), pooling, kin)
            for name in FEATURE_FIELDS:
                _compare_float(report, f"features.{name}", _numpy(getattr(rebuilt, name)).astype(np.float32),
                               _numpy(getattr(batch, name)).astype(np.float64))
            prepared = dict(zip(module.output_names, map(_numpy, module(*inputs.values(), kinematics=kin))))
            for name in heads:
                _compare_float(report, f"prepared.{name}", prepared[name], evaluated[name])
    got = dict(zip(out_names, session.run(None, {k: _numpy(v) for k, v in inputs.items()})))
    for name in heads:
        _compare_float(report, f"onnx.{name}", got[name], want[name])
    for name in (n for n in out_names if n.startswith("spikes.")):
        _compare_spikes(report, f"onnx.{name}", got[name], want[name], want["v_margin." + name[len("spikes."):]])
    fut = _numpy(batch.fut)
    probs = lambda d: (d.get("lat_prob"), d.get("lon_prob"))  # noqa: E731
    report.from_positions = {
        "max_abs_traj_mean_m": float(np.abs(got["traj"][..., :2] - evaluated["traj"][..., :2]).max()),
        "rmse_eval_m": _rmse(evaluated["traj"], *probs(evaluated), fut),
        "rmse_graph_m": _rmse(got["traj"], *probs(got), fut),
    }
    return report


def pooling_config(data_dir: str | Path | None) -> VisualPoolingConfig:
    """The visual-pooling config a prepared dataset was built with (the defaults without one)."""
    if data_dir is None:
        return VisualPoolingConfig()
    return from_dict(VisualPoolingConfig, open_prepared(data_dir).manifest["config"]["pooling"])


def prepared_kinematics(data_dir: str | Path | None, size: int, *, split: str = "test",
                        seed: int = 0) -> Kinematics | None:
    """The per-agent kinematics of the samples :func:`~hltp_export.samples.sample_batch`
    draws with the same arguments (``None`` without a dataset)."""
    if data_dir is None:
        return None
    samples, idx = data_samples(data_dir, size, split=split, seed=seed)
    kin = samples.kinematics(idx)
    return Kinematics(*(torch.from_numpy(kin[k]) for k in ("v", "a", "heading")))
