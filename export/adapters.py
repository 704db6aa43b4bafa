"""Export-friendly views of models whose forward has data-dependent control flow.

``torch.export`` cannot trace a Python ``if`` on tensor values. CS-LSTM's
social encoding runs its encoder LSTM only on occupied grid cells, behind
``if nbr_mask.any()``. Its export view encodes every cell densely and zeroes
the empty ones, which gives the same grid (each cell's LSTM runs on its own
track, and empty cells are zero either way) without the branch, at the cost
of encoding all 39 cells. The view shares the model's parameters.

Shape legend: B batch, G = 39 grid cells (3 lanes x 13 rows), T_h history steps, E encoder size.

>>> import torch
>>> from hltp.models.cslstm import CSLSTM, CSLSTMConfig
>>> from hltp_export.samples import synthetic_batch
>>> model = CSLSTM(CSLSTMConfig()).eval()
>>> batch = synthetic_batch(3)
>>> with torch.no_grad():
...     same = torch.allclose(export_view(model)(batch).traj, model(batch).traj, atol=1e-5)
>>> same
True
"""

from __future__ import annotations

import copy
import types

from torch import Tensor, nn

from hltp.data.batch import GRID_LANES, GRID_ROWS
from hltp.models.cslstm import CSLSTM


def _dense_social_encoding(self, nbr_hist: Tensor, nbr_mask: Tensor) -> Tensor:
    """CS-LSTM's social encoding without the data-dependent branch."""
    b, g, t, _ = nbr_hist.shape
    encoded = self.encode_tracks(nbr_hist.reshape(b * g, t, 2)).view(b, g, -1)  # (B, G, E)
    grid = encoded * nbr_mask[..., None].to(encoded.dtype)  # empty cells zero
    grid = grid.view(b, GRID_LANES, GRID_ROWS, -1).permute(0, 3, 2, 1)  # (B, E, 13, 3)
    soc = self.act(self.conv_3x1(self.act(self.soc_conv(grid))))  # (B, C, 9, 1)
    return self.soc_maxpool(soc).flatten(1)  # (B, C * 5)


def export_view(model: nn.Module) -> nn.Module:
    """``model`` itself, or a parameter-sharing view of it that ``torch.export`` can trace."""
    if isinstance(model, CSLSTM):
        view = copy.copy(model)  # shares submodules and parameters
        view.social_encoding = types.MethodType(_dense_social_encoding, view)
        return view
    return model
