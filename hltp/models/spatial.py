"""Spatial encoder: context matrices in quarter-time segments, convolutions, graph attention.

Shape legend: B batch, A = 40 agents (agent 0 the target, agent 1 + g in grid
cell g), G = 39 grid cells (3 lanes x 13 rows), T history steps, Q = 4
quarter-time segments, C convolution channels, O = heads * head features.

The context matrices ``M`` (B, A, T, 2) are averaged over each quarter of the
history and laid out on the 3 x 13 neighbour grid, with the target placed in
its own cell (cell 19, always empty of neighbours). Each quarter's grid goes
through a 1 x 1 convolution (channel expansion), a 3 x 3 convolution, batch
norm and dropout; the cells then become graph nodes for masked GATv2
attention over the present agents, and ELU. The target node's output per
quarter is the spatial vector ``O_s`` (B, Q, O).

Absent agents are zeroed before the convolutions and excluded from the graph,
so their features never reach ``O_s``.

>>> import torch
>>> enc = SpatialEncoder(SpatialConfig(channels=8, head_features=4, heads=2)).eval()
>>> enc(torch.randn(2, 40, 16, 2), torch.ones(2, 40, dtype=torch.bool)).shape
torch.Size([2, 4, 8])
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from hltp.config import Probability, Size
from hltp.data.batch import AGENTS, GRID_CELLS, GRID_LANES, GRID_ROWS, TARGET_CELL
from hltp.models.graph_attention import DenseGATv2
from hltp.models.temporal import QUARTERS

# Agent shown in each grid cell: the neighbour of that cell, the target in its own.
CELL_AGENT = torch.tensor([0 if g == TARGET_CELL else 1 + g for g in range(GRID_CELLS)])


# Typical magnitudes of M's features (m/s, rad), as VISUAL_SCALE for S: the convolutions
# see speeds in tens of m/s and headings in hundredths of a radian otherwise.
CONTEXT_SCALE = (10.0, 0.1)


@dataclass
class SpatialConfig:
    channels: Size = 64     # C
    heads: Size = 4
    head_features: Size = 16
    dropout: Probability = 0.1


def quarter_means(x: Tensor, dim: int) -> Tensor:
    """Mean over each of the four quarters of axis ``dim``, stacked on a new axis 1.

    >>> import torch
    >>> quarter_means(torch.arange(8.0)[None], dim=1).tolist()
    [[0.5, 2.5, 4.5, 6.5]]
    """
    if x.shape[dim] < QUARTERS:
        raise ValueError(f"need at least {QUARTERS} history steps, got {x.shape[dim]}")
    return torch.stack([seg.mean(dim) for seg in x.tensor_split(QUARTERS, dim=dim)], dim=1)


class SpatialEncoder(nn.Module):
    def __init__(self, cfg: SpatialConfig, in_features: int = 2) -> None:
        super().__init__()
        self.expand = nn.Conv2d(in_features, cfg.channels, kernel_size=1)
        self.conv = nn.Conv2d(cfg.channels, cfg.channels, kernel_size=3, padding=1)
        self.norm = nn.BatchNorm2d(cfg.channels)
        self.dropout = nn.Dropout(cfg.dropout)
        self.gat = DenseGATv2(cfg.channels, cfg.head_features, heads=cfg.heads)
        self.register_buffer("cell_agent", CELL_AGENT, persistent=False)
        self.register_buffer("scale", torch.tensor(CONTEXT_SCALE), persistent=False)
        self.out_features = self.gat.out_features

    def forward(self, context: Tensor, agent_mask: Tensor) -> Tensor:
        """``context`` (B, A, T, 2), ``agent_mask`` (B, A) -> O_s (B, Q, O)."""
        b, a, _, f = context.shape
        if a != AGENTS:
            raise ValueError(f"spatial encoder expects {AGENTS} agents, got {a}")
        present = agent_mask.to(context.dtype)[:, :, None, None]  # (B, A, 1, 1)
        quarters = quarter_means(context * present / self.scale, dim=2)  # (B, Q, A, 2)
        cells = quarters[:, :, self.cell_agent]  # (B, Q, G, 2)
        grid = cells.reshape(b * QUARTERS, GRID_LANES, GRID_ROWS, f).permute(0, 3, 1, 2)  # (B*Q, 2, 3, 13)
        # A nonlinearity between the convolutions, or the two collapse into one linear map.
        x = F.leaky_relu(self.expand(grid), 0.1)  # (B*Q, C, 3, 13)
        x = self.dropout(self.norm(self.conv(x)))  # (B*Q, C, 3, 13)
        nodes = x.flatten(2).transpose(1, 2)  # (B*Q, G, C), node g = lane * 13 + row
        node_mask = agent_mask[:, self.cell_agent].repeat_interleave(QUARTERS, dim=0)  # (B*Q, G)
        # Only the target node is read, so only its attention row is computed.
        out = F.elu(self.gat(nodes, node_mask, query=TARGET_CELL))  # (B*Q, O)
        return out.view(b, QUARTERS, -1)  # (B, Q, O)
