"""Fusion module: an iTransformer over the temporal and spatial features, and L_st.

Shape legend: B batch, Q = 4 quarter-time steps, V variates (D temporal + O
spatial feature channels), d token size.

iTransformer (Liu et al. 2023) inverts the usual tokens: every variate's
whole series over the Q steps is embedded as ONE token, attention runs across
variates (here: across temporal and spatial feature channels, which is where
the two modalities meet) and the feed-forward acts on each token, i.e. over
its time series. Each output token is projected back to one value, giving
the fused hidden state ``I`` (B, V).

The spatio-temporal loss ``L_st`` is the disparity of the two modalities:
the mean squared difference between the mean temporal token and the mean
spatial token after the encoder (tokens are layer-normed, so it cannot be
shrunk by scaling), averaged over the batch.

The encoder layers are ``nn.TransformerEncoderLayer`` (post-norm, ReLU; their
parameters and names), run by :func:`encoder_layer` rather than their own
forward: the same math without the (V, B, d) transposes of batch-first
multi-head attention, through ``scaled_dot_product_attention``. Dropout on the
attention weights is ``attention_dropout``, 0 by default (the residual and
feed-forward dropouts are ``dropout``): its random mask, one draw per (B, H, V, V)
attention weight, is a large share of a teacher training step on a CPU.

>>> import torch
>>> fuse = FusionModule(FusionConfig(d_model=8, heads=2, ff=16, layers=1)).eval()
>>> hidden, st_loss = fuse(torch.randn(3, 4, 5), torch.randn(3, 4, 6))
>>> hidden.shape, st_loss.shape
(torch.Size([3, 11]), torch.Size([]))
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from hltp.config import Probability, Size
from hltp.models.temporal import QUARTERS


@dataclass
class FusionConfig:
    d_model: Size = 64  # d
    heads: Size = 4
    ff: Size = 150
    layers: Size = 2
    dropout: Probability = 0.1      # residual and feed-forward dropout
    attention_dropout: Probability = 0.0  # on the attention weights (see the module docstring)

    def __post_init__(self) -> None:  # ranges first: hltp.config checks them after this
        if self.heads >= 1 and self.d_model % self.heads:
            raise ValueError(f"heads = {self.heads} must divide d_model = {self.d_model} (multi-head attention)")


def modality_disparity(temporal_tokens: Tensor, spatial_tokens: Tensor) -> Tensor:
    """Scalar L_st: batch mean of ``mean((mean_v t - mean_v s)^2)`` over token features.

    ``temporal_tokens`` (B, V_t, d), ``spatial_tokens`` (B, V_s, d).

    >>> import torch
    >>> modality_disparity(torch.ones(2, 3, 4), torch.zeros(2, 5, 4)).item()
    1.0
    """
    gap = temporal_tokens.mean(1) - spatial_tokens.mean(1)  # (B, d)
    return gap.pow(2).mean()


def self_attention(attn: nn.MultiheadAttention, x: Tensor, dropout: float) -> Tensor:
    """Multi-head self-attention of ``attn``'s weights over tokens ``x`` (B, V, d) -> (B, V, d).

    ``dropout`` is the probability of dropping each attention weight (0 in eval mode).
    """
    b, v, d = x.shape
    heads = attn.num_heads
    qkv = F.linear(x, attn.in_proj_weight, attn.in_proj_bias)  # (B, V, 3 d)
    q, k, val = qkv.view(b, v, 3, heads, d // heads).permute(2, 0, 3, 1, 4).unbind(0)  # 3 x (B, H, V, d_h)
    if q.device.type == "cpu" and q.dtype == torch.bfloat16:
        # On a CPU, bf16 attention's backward is slower than fp32's at these small head sizes
        # (benchmarks/model_speed.py --precision fp32 bf16); the products around it stay bf16.
        with torch.autocast("cpu", enabled=False):
            out = F.scaled_dot_product_attention(q.float(), k.float(), val.float(),
                                                 dropout_p=dropout).to(q.dtype)  # (B, H, V, d_h)
    else:
        out = F.scaled_dot_product_attention(q, k, val, dropout_p=dropout)  # (B, H, V, d_h)
    return attn.out_proj(out.transpose(1, 2).reshape(b, v, d))


def encoder_layer(layer: nn.TransformerEncoderLayer, x: Tensor) -> Tensor:
    """A post-norm, ReLU ``TransformerEncoderLayer``'s output for tokens ``x`` (B, V, d)."""
    attn_dropout = layer.self_attn.dropout if layer.training else 0.0
    x = layer.norm1(x + layer.dropout1(self_attention(layer.self_attn, x, attn_dropout)))
    return layer.norm2(x + layer.dropout2(layer.linear2(layer.dropout(F.relu(layer.linear1(x))))))


class FusionModule(nn.Module):
    def __init__(self, cfg: FusionConfig, steps: int = QUARTERS) -> None:
        super().__init__()
        self.embed = nn.Linear(steps, cfg.d_model)
        layer = nn.TransformerEncoderLayer(cfg.d_model, cfg.heads, cfg.ff, cfg.dropout, batch_first=True)
        layer.self_attn.dropout = cfg.attention_dropout
        self.encoder = nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)
        self.project = nn.Linear(cfg.d_model, 1)

    def forward(self, temporal: Tensor, spatial: Tensor | None) -> tuple[Tensor, Tensor | None]:
        """``temporal`` (B, Q, D), ``spatial`` (B, Q, O) or None -> (I (B, V), L_st or None)."""
        series = temporal if spatial is None else torch.cat([temporal, spatial], dim=2)  # (B, Q, V)
        tokens = self.embed(series.transpose(1, 2))  # (B, V, d)
        for layer in self.encoder.layers:
            tokens = encoder_layer(layer, tokens)  # (B, V, d)
        hidden = self.project(tokens).squeeze(-1)  # (B, V)
        if spatial is None:
            return hidden, None
        n_t = temporal.shape[2]
        return hidden, modality_disparity(tokens[:, :n_t], tokens[:, n_t:])
