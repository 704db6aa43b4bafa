"""``PredictorConfig``: what the teacher's and the student's configs share.

Both predict ``fut_steps`` future points through the same multimodal GMM
decoder (:mod:`hltp.models.decoder`) over ``n_lat`` x ``n_lon`` maneuvers, read
the visual vectors of the same pooling, and anchor their means the same way.
:class:`~hltp.models.teacher.TeacherConfig` and
:class:`~hltp.models.student.StudentConfig` add their own history length and
encoder; the student also changes the decoder's default size.

>>> cfg = PredictorConfig()
>>> cfg.fut_steps, cfg.n_lat * cfg.n_lon, cfg.decoder.kind
(25, 6, 'lstm')
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hltp.config import Size
from hltp.models.decoder import DecoderConfig


@dataclass
class PredictorConfig:
    fut_steps: Size = 25
    n_lat: Size = 3
    n_lon: Size = 2
    visual_pooling: bool = True   # ablation A when False
    multimodal: bool = True       # ablation E when False
    # Not in the paper, which leaves the mean's parameterisation open: predict corrections
    # to a constant-velocity extrapolation of the target's last history step. On by default
    # because with CPU-sized training budgets a decoder that must first learn the drift
    # loses to constant velocity; False gives displacements from rest.
    velocity_anchor: bool = True
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
