"""Temporal encoder: an LSTM over every agent's visual vectors, then attention.

Shape legend: B batch, A agents (agent 0 the target), T history steps, E
embedding size, D LSTM hidden size, Q = 4 quarter-time segments.

Each agent's pooled visual vectors ``S~`` (B, A, T, 4) are embedded and run
through one shared LSTM, run only on the present agents (and the target): an
absent agent's hidden states are never attended to, so they are not computed.
At the last step of each quarter of the history the target's hidden state
queries the hidden states of all present agents with multi-head attention (the
paper's attention allocation), giving ``O_t`` (B, Q, D); so the teacher runs on
any history length of at least Q steps. The attention, too, runs on the
present agents only (:func:`attend_present`), with the weights of
``nn.MultiheadAttention``: padding every sample to 40 agents made its key and
value projections cost a third of the encoder's evaluation.

>>> import torch
>>> enc = TemporalEncoder(TemporalConfig(embed=8, hidden=16, heads=2))
>>> enc(torch.randn(2, 40, 16, 4), torch.ones(2, 40, dtype=torch.bool)).shape
torch.Size([2, 4, 16])
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from hltp.config import Size
from hltp.runtime.precision import run_recurrent

QUARTERS = 4


@dataclass
class TemporalConfig:
    embed: Size = 64   # E
    hidden: Size = 128  # D
    heads: Size = 4

    def __post_init__(self) -> None:  # ranges first: hltp.config checks them after this
        if self.heads >= 1 and self.hidden % self.heads:
            raise ValueError(f"heads = {self.heads} must divide hidden = {self.hidden} (multi-head attention)")


def quarter_ends(steps: int) -> list[int]:
    """Index of the last step of each of the four quarters of ``steps`` steps.

    Plain numbers (the quarters split as ``tensor_split`` does: the first
    ``steps % 4`` quarters one step longer), so graph capture sees constants.

    >>> quarter_ends(16), quarter_ends(8), quarter_ends(6)
    ([3, 7, 11, 15], [1, 3, 5, 7], [1, 3, 4, 5])
    """
    if steps < QUARTERS:
        raise ValueError(f"need at least {QUARTERS} history steps, got {steps}")
    base, extra = divmod(steps, QUARTERS)
    sizes = [base + (q < extra) for q in range(QUARTERS)]
    return [sum(sizes[: q + 1]) - 1 for q in range(QUARTERS)]


def _capturing_graph() -> bool:
    """True while torch.compile, torch.export or the ONNX exporter traces the model."""
    return torch.compiler.is_compiling() or torch.onnx.is_in_onnx_export()


def attend_present(attn: nn.MultiheadAttention, h: Tensor, rows: Tensor, agent_mask: Tensor) -> Tensor:
    """``attn``'s attention of each target over its sample's present agents -> (B, Q, D).

    ``h`` (P, Q, D) hidden states of the rows ``rows`` (P,) of the flattened
    (B, A) agent grid, in increasing order and holding every sample's target
    (agent 0); ``agent_mask`` (B, A) says which of them are keys. The same
    numbers as ``attn(query=target, keys=all A agents, key_padding_mask=absent)``
    (without attention dropout), with a softmax over each sample's keys instead
    of padding: the projections run on the P rows, not on all B * A. A sample
    without a present agent attends to nothing (the output projection's bias).
    """
    b, a = agent_mask.shape
    heads, d = attn.num_heads, h.shape[-1]
    w_q, w_kv = attn.in_proj_weight.split([d, 2 * d])
    b_q, b_kv = attn.in_proj_bias.split([d, 2 * d])
    agent = rows % a
    q = F.linear(h[agent == 0], w_q, b_q)  # (B, Q, D): one target row per sample, in order
    is_key = agent_mask.flatten()[rows]  # (P,)
    sample = (rows // a)[is_key]  # (K,) the sample of each key row
    k, v = F.linear(h[is_key], w_kv, b_kv).chunk(2, dim=-1)  # 2 x (K, Q, D)
    q, k, v = (t.unflatten(-1, (heads, d // heads)) for t in (q, k, v))  # (B or K, Q, H, d_h)
    score = (q[sample] * k).sum(-1).float() * (d // heads) ** -0.5  # (K, Q, H)
    # Softmax within each sample: shifted by the sample's largest score (not differentiated,
    # the softmax does not depend on it), normalised by the sum of its keys.
    top = score.new_full((b, *score.shape[1:]), float("-inf"))
    top = top.scatter_reduce(0, sample[:, None, None].expand_as(score), score.detach(), "amax")  # (B, Q, H)
    e = torch.exp(score - top[sample])  # (K, Q, H)
    weight = e / e.new_zeros(top.shape).index_add(0, sample, e)[sample]  # (K, Q, H)
    out = v.new_zeros(b, *v.shape[1:])
    out = out.index_add(0, sample, weight.to(v.dtype)[..., None] * v)  # (B, Q, H, d_h)
    return attn.out_proj(out.flatten(2))  # (B, Q, D)


class TemporalEncoder(nn.Module):
    def __init__(self, cfg: TemporalConfig, in_features: int = 4) -> None:
        super().__init__()
        self.embed = nn.Linear(in_features, cfg.embed)
        self.lstm = nn.LSTM(cfg.embed, cfg.hidden, batch_first=True)
        self.attention = nn.MultiheadAttention(cfg.hidden, cfg.heads, batch_first=True)
        self.out_features = cfg.hidden

    def forward(self, visual: Tensor, agent_mask: Tensor) -> Tensor:
        """``visual`` (B, A, T, 4) pooled and masked, ``agent_mask`` (B, A) -> O_t (B, Q, D)."""
        b, a, t, _ = visual.shape
        ends = quarter_ends(t)
        flat = visual.reshape(b * a, t, -1)  # (B * A, T, 4)
        if _capturing_graph():
            # torch.export / ONNX need static shapes: run every row and pad the keys (absent
            # rows are masked, so the outputs are the same; tested).
            h = run_recurrent(self.lstm, F.leaky_relu(self.embed(flat), 0.1))[0][:, ends]  # (B * A, Q, D)
            h = h.view(b, a, QUARTERS, -1).transpose(1, 2).reshape(b * QUARTERS, a, -1)  # (B * Q, A, D)
            absent = (~agent_mask)[:, None].expand(b, QUARTERS, a).reshape(b * QUARTERS, a)  # (B * Q, A)
            attended, _ = self.attention(h[:, :1], h, h, key_padding_mask=absent, need_weights=False)
            return attended.view(b, QUARTERS, -1)  # (B, Q, D)
        # The target's row always runs: it is the attention query even if marked absent.
        run = agent_mask.clone()
        run[:, 0] = True
        rows = run.flatten().nonzero().squeeze(1)  # (P,) present (b, a) rows
        x = F.leaky_relu(self.embed(flat[rows]), 0.1)  # (P, T, E)
        # Only the quarter ends are read, so only there does the target attend.
        h = run_recurrent(self.lstm, x)[0][:, ends]  # (P, Q, D)
        return attend_present(self.attention, h, rows, agent_mask)
