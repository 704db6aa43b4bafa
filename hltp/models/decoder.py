"""The multimodal GMM decoder shared by the teacher and the student.

Shape legend: B batch, F encoding features, M modes (n_lon * n_lat, or 1 when
unimodal), K = n_lat + n_lon maneuver one-hot width, T_f future steps, D
decoder LSTM hidden size.

The forecast is the paper's Gaussian mixture

    P(Y | X) = sum_c P(c | X) N(Y | mu_c(X), Sigma_c(X))

with ``P(c | X) = P(lon | X) P(lat | X)`` from two softmax heads and, per
maneuver ``c`` (one-hot appended to the encoding, as in CS-LSTM), a
trajectory decoder that emits a bivariate Gaussian ``(mu_x, mu_y, sigma_x,
sigma_y, rho)`` for each future step. Mode ``m`` is ``(lon, lat) =
divmod(m, n_lat)``, the ordering of :class:`hltp.models.output.Prediction`.

``DecoderConfig.kind`` picks the trajectory decoder:

* ``"lstm"`` (the paper's, as we read "softmax activation and a MLP layer": the
  softmax heads above, and ``Linear(D, 5)`` after the LSTM of CS-LSTM's and the authors'
  HLTP code; docs/departures.md): an LSTM fed ``[enc | code]`` at each of the T_f
  steps, then ``Linear(D, 5)``;
* ``"oneshot"``: every step of every mode in one pass, no recurrence
  (:mod:`hltp.models.decoder_oneshot`; ``basis`` > 0 for a low-rank temporal
  basis);
* ``"spiking"``: a recurrent FA-SNN cell read by a leaky integrator, spikes
  between them (:mod:`hltp.models.decoder_spiking`).

>>> import torch
>>> dec = MultimodalDecoder(8, DecoderConfig(hidden=16), n_lat=3, n_lon=2, fut_steps=5)
>>> pred = dec(torch.randn(4, 8))
>>> pred.traj.shape, pred.lat_prob.shape, pred.lon_prob.shape
(torch.Size([4, 6, 5, 5]), torch.Size([4, 3]), torch.Size([4, 2]))
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from hltp.config import Count, Size
from hltp.models.decoder_oneshot import OneShotTrajectory
from hltp.models.decoder_spiking import SpikingTrajectory
from hltp.models.output import Prediction
from hltp.runtime.precision import run_recurrent

# Smallest predicted standard deviation (metres) and largest |correlation|:
# keeps the bivariate-Gaussian NLL finite however the raw outputs drift.
SIGMA_MIN = 1e-3
RHO_MAX = 0.999


DECODER_KINDS = ("lstm", "oneshot", "spiking")


@dataclass
class DecoderConfig:
    hidden: Size = 128  # D: LSTM hidden size, one-shot hidden width, or spiking neurons
    kind: Literal["lstm", "oneshot", "spiking"] = "lstm"
    basis: Count = 0   # oneshot only: R temporal basis functions, 0 to emit every step directly


def gaussian_params(raw: Tensor, drift: Tensor | None = None) -> Tensor:
    """(..., T_f, 5) raw outputs -> (mu_x, mu_y, sigma_x, sigma_y, rho).

    The means are running sums of per-step displacements (so an untrained
    decoder starts at the present position and learns velocities); with a
    ``drift`` (..., 2) added to every step's displacement, an untrained
    decoder starts on that constant-velocity line and learns corrections;
    ``sigma = softplus + SIGMA_MIN > 0`` and ``rho = RHO_MAX * tanh`` with
    ``|rho| < 1``.

    >>> import torch
    >>> out = gaussian_params(torch.tensor([[1.0, 2.0, 0.0, 0.0, 0.0], [1.0, 2.0, 0.0, 0.0, 0.0]]))
    >>> out[:, :2].tolist()
    [[1.0, 2.0], [2.0, 4.0]]
    >>> gaussian_params(torch.zeros(2, 5), drift=torch.tensor([0.5, 4.0]))[:, :2].tolist()
    [[0.5, 4.0], [1.0, 8.0]]
    """
    steps = raw[..., :2] if drift is None else raw[..., :2] + drift[..., None, :]  # (..., T_f, 2)
    mu = torch.cumsum(steps, dim=-2)  # (..., T_f, 2)
    sigma = F.softplus(raw[..., 2:4]) + SIGMA_MIN  # (..., T_f, 2)
    rho = RHO_MAX * torch.tanh(raw[..., 4:5])  # (..., T_f, 1)
    return torch.cat([mu, sigma, rho], dim=-1)


def last_step(hist: Tensor) -> Tensor:
    """(B, 2) the target's displacement over its last history step, ``hist`` (B, T, 2).

    The drift of a constant-velocity anchor (what the CV baseline extrapolates).

    >>> import torch
    >>> last_step(torch.tensor([[[0.0, -9.0], [0.5, -4.0], [0.0, 0.0]]])).tolist()
    [[-0.5, 4.0]]
    """
    if hist.shape[1] < 2:
        raise ValueError(f"a constant-velocity anchor needs 2 history steps, got {hist.shape[1]}")
    return hist[:, -1] - hist[:, -2]


def maneuver_codes(n_lat: int, n_lon: int) -> Tensor:
    """(M, n_lat + n_lon) one-hot [lat | lon] code of every mode m = lon * n_lat + lat."""
    lon, lat = torch.meshgrid(torch.arange(n_lon), torch.arange(n_lat), indexing="ij")
    return torch.cat([F.one_hot(lat.flatten(), n_lat), F.one_hot(lon.flatten(), n_lon)], dim=1).float()


class MultimodalDecoder(nn.Module):
    """Maneuver heads plus a maneuver-conditioned trajectory decoder of ``cfg.kind``."""

    def __init__(self, in_features: int, cfg: DecoderConfig, *, n_lat: int = 3, n_lon: int = 2,
                 multimodal: bool = True, fut_steps: int = 25) -> None:
        super().__init__()
        if n_lat < 1 or n_lon < 1:
            raise ValueError(f"n_lat and n_lon must be >= 1, got {n_lat} and {n_lon}")
        self.multimodal = multimodal
        self.fut_steps = fut_steps
        code_width = n_lat + n_lon if multimodal else 0
        if multimodal:
            self.lat_head = nn.Linear(in_features, n_lat)
            self.lon_head = nn.Linear(in_features, n_lon)
            self.register_buffer("codes", maneuver_codes(n_lat, n_lon), persistent=False)
        self.kind = cfg.kind
        if cfg.basis and cfg.kind != "oneshot":
            raise ValueError(f"decoder basis is a oneshot setting; kind {cfg.kind!r} takes basis = 0")
        if cfg.kind == "lstm":  # attribute names kept: checkpoints store decoder.lstm / decoder.out
            self.lstm = nn.LSTM(in_features + code_width, cfg.hidden, batch_first=True)
            self.out = nn.Linear(cfg.hidden, 5)
        elif cfg.kind == "oneshot":
            self.trajectory = OneShotTrajectory(in_features, code_width, hidden=cfg.hidden,
                                                fut_steps=fut_steps, basis=cfg.basis)
        elif cfg.kind == "spiking":
            self.trajectory = SpikingTrajectory(in_features, code_width, hidden=cfg.hidden, fut_steps=fut_steps)
        else:
            raise ValueError(f"decoder kind must be one of {DECODER_KINDS}, got {cfg.kind!r}")

    def forward(self, enc: Tensor, aux: dict[str, Tensor] | None = None,
                drift: Tensor | None = None) -> Prediction:
        """``enc`` (B, F) -> :class:`Prediction` with traj (B, M, T_f, 5).

        ``drift`` (B, 2), if given, is added to every predicted step (see
        :func:`gaussian_params`); ``aux`` is passed through to the prediction.
        """
        if not self.multimodal:
            return Prediction(self.decode(enc, None, drift), None, None, aux if aux is not None else {})
        lat_prob, lon_prob = self.maneuver_probs(enc)
        return Prediction(self.decode(enc, self.codes[None], drift), lat_prob, lon_prob,
                          aux if aux is not None else {})

    def forward_maneuver(self, enc: Tensor, lat: Tensor, lon: Tensor, aux: dict[str, Tensor] | None = None,
                         drift: Tensor | None = None) -> Prediction:
        """Like :meth:`forward`, but traj (B, 1, T_f, 5) is only mode ``lon[b] * n_lat + lat[b]``.

        The same numbers as that mode of :meth:`forward` at 1/M of the decoding
        cost: a training path for losses that score the ground-truth maneuver
        only. A unimodal decoder ignores ``lat`` and ``lon``.
        """
        if not self.multimodal:
            return self(enc, aux, drift)
        lat_prob, lon_prob = self.maneuver_probs(enc)
        codes = self.codes[lon * lat_prob.shape[1] + lat][:, None]  # (B, 1, K)
        return Prediction(self.decode(enc, codes, drift), lat_prob, lon_prob, aux if aux is not None else {})

    def maneuver_probs(self, enc: Tensor) -> tuple[Tensor, Tensor]:
        """(P(lat) (B, n_lat), P(lon) (B, n_lon)) of ``enc`` (B, F)."""
        return torch.softmax(self.lat_head(enc), dim=-1), torch.softmax(self.lon_head(enc), dim=-1)

    def decode(self, enc: Tensor, codes: Tensor | None, drift: Tensor | None) -> Tensor:
        """(B, M', T_f, 5) Gaussian parameters of ``enc`` (B, F) under maneuver ``codes``.

        ``codes`` (B or 1, M', K) one-hot, or None for one unconditioned mode.
        """
        if self.kind == "lstm":
            raw = self.decode_lstm(enc, codes)
        else:
            raw = self.trajectory(enc, codes)  # (B, M', T_f, 5)
        drift = None if drift is None else drift[:, None]  # (B, 1, 2), shared by the modes
        return gaussian_params(raw, drift)

    def decode_lstm(self, enc: Tensor, codes: Tensor | None) -> Tensor:
        """(B, M', T_f, 5) raw outputs of the LSTM fed ``[enc | code]`` at every step."""
        b = enc.shape[0]
        x = enc[:, None]  # (B, 1, F)
        if codes is not None:
            m = codes.shape[1]
            x = torch.cat([x.expand(b, m, -1), codes.expand(b, m, -1)], dim=-1)  # (B, M', F + K)
        m = x.shape[1]
        steps = x.reshape(b * m, 1, -1).expand(-1, self.fut_steps, -1)  # (B * M', T_f, F + K)
        h, _ = run_recurrent(self.lstm, steps)  # (B * M', T_f, D)
        return self.out(h).view(b, m, self.fut_steps, 5)  # (B, M', T_f, 5)
