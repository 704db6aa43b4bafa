"""The HLTP++ teacher: temporal + spatial encoders, iTransformer fusion, GMM decoder.

Shape legend: B batch, A = 40 agents, T history steps (16 by default; any
T >= 4 runs), Q = 4 quarter-time steps, D temporal features, O spatial
features, V = D + O fused variates, M modes, T_f future steps.

    S~ = H * S (B, A, T, 4) --temporal--> O_t (B, Q, D) --+
                                                          +--fusion--> I (B, V) --decoder--> Prediction
    M (B, A, T, 2)          --spatial---> O_s (B, Q, O) --+        (+ L_st in aux["st_loss"])

Ablation switches (the paper's table), all on by default:
``visual_pooling`` (A: off feeds S unweighted), ``spatial_encoder`` (B: off
fuses O_t alone), ``fusion`` (C: off feeds the flattened O_t, O_s straight to
the decoder), ``multimodal`` (E: off predicts one mode, lat/lon_prob None).
``aux["st_loss"]`` is present only when both the spatial encoder and the
fusion module are on. ``velocity_anchor`` (on by default; not in the paper)
makes the decoder predict corrections to the target's constant-velocity
extrapolation.

>>> import torch
>>> from hltp.config import from_dict
>>> cfg = from_dict(TeacherConfig, {"temporal": {"embed": 8, "hidden": 8, "heads": 2},
...     "spatial": {"channels": 4, "heads": 2, "head_features": 2},
...     "itransformer": {"d_model": 8, "heads": 2, "ff": 8, "layers": 1}, "decoder": {"hidden": 8}})
>>> Teacher(cfg).num_parameters() < 20_000
True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated

import torch
from torch import Tensor, nn

from hltp.config import Range
from hltp.data.batch import TrajBatch
from hltp.models.decoder import MultimodalDecoder, last_step
from hltp.models.fusion import FusionConfig, FusionModule
from hltp.models.output import Prediction
from hltp.models.predictor_config import PredictorConfig
from hltp.models.spatial import SpatialConfig, SpatialEncoder
from hltp.models.summary import count_parameters
from hltp.models.temporal import QUARTERS, TemporalConfig, TemporalEncoder
from hltp.models.visual_pooling import pooled_visual


@dataclass
class TeacherConfig(PredictorConfig):
    """:class:`~hltp.models.predictor_config.PredictorConfig` plus the teacher's encoders."""

    # None: the whole history given; n: its last n steps (a step per quarter at least)
    hist_steps: Annotated[int, Range(QUARTERS)] | None = None
    spatial_encoder: bool = True  # ablation B when False
    fusion: bool = True           # ablation C when False
    temporal: TemporalConfig = field(default_factory=TemporalConfig)
    spatial: SpatialConfig = field(default_factory=SpatialConfig)
    itransformer: FusionConfig = field(default_factory=FusionConfig)


class Teacher(nn.Module):
    """HLTP++ teacher; ``forward(batch) -> Prediction`` on the batch's history."""

    def __init__(self, cfg: TeacherConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg if cfg is not None else TeacherConfig()
        self.temporal = TemporalEncoder(cfg.temporal)
        width = self.temporal.out_features
        if cfg.spatial_encoder:
            self.spatial = SpatialEncoder(cfg.spatial)
            width += self.spatial.out_features
        if cfg.fusion:
            self.fusion = FusionModule(cfg.itransformer)
        else:
            width *= QUARTERS  # the flattened quarter series
        self.decoder = MultimodalDecoder(width, cfg.decoder, n_lat=cfg.n_lat, n_lon=cfg.n_lon,
                                         multimodal=cfg.multimodal, fut_steps=cfg.fut_steps)

    def num_parameters(self) -> int:
        return count_parameters(self)

    def forward(self, batch: TrajBatch) -> Prediction:
        hidden, aux, drift = self.encode(batch)
        return self.decoder(hidden, aux, drift)

    def forward_maneuver(self, batch: TrajBatch, lat: Tensor, lon: Tensor) -> Prediction:
        """Training path: decode only maneuver ``(lat[b], lon[b])`` of each sample.

        ``traj`` is (B, 1, T_f, 5), mode ``lon * n_lat + lat`` of :meth:`forward`
        (probabilities and ``aux`` as there), without decoding the other modes.
        Not a forecast: it is given the labels.
        """
        hidden, aux, drift = self.encode(batch)
        return self.decoder.forward_maneuver(hidden, lat, lon, aux, drift)

    def encode(self, batch: TrajBatch) -> tuple[Tensor, dict[str, Tensor], Tensor | None]:
        """(fused hidden state (B, V) or (B, Q * V), aux, drift (B, 2) or None) of ``batch``."""
        if self.cfg.hist_steps is not None:
            if batch.hist_steps < self.cfg.hist_steps:
                raise ValueError(f"teacher needs {self.cfg.hist_steps} history steps, "
                                 f"the batch has {batch.hist_steps}")
            batch = batch.last_steps(self.cfg.hist_steps)
        visual = pooled_visual(batch.visual, batch.visual_weight, batch.agent_mask,
                               use_weight=self.cfg.visual_pooling)  # (B, A, T, 4)
        o_t = self.temporal(visual, batch.agent_mask)  # (B, Q, D)
        o_s = self.spatial(batch.context, batch.agent_mask) if self.cfg.spatial_encoder else None
        aux = {}
        if self.cfg.fusion:
            hidden, st_loss = self.fusion(o_t, o_s)  # (B, V)
            if st_loss is not None:
                aux["st_loss"] = st_loss
        else:
            parts = [o_t] if o_s is None else [o_t, o_s]
            hidden = torch.cat(parts, dim=2).flatten(1)  # (B, Q * V)
        drift = last_step(batch.hist) if self.cfg.velocity_anchor else None  # (B, 2)
        return hidden, aux, drift
