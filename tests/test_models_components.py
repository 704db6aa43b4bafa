"""Model building blocks against closed forms and hand-made cases."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from hltp.models.decoder import RHO_MAX, SIGMA_MIN, DecoderConfig, MultimodalDecoder, gaussian_params, maneuver_codes
from hltp.models.fusion import FusionConfig, FusionModule, modality_disparity, self_attention
from hltp.models.graph_attention import DenseGATv2
from hltp.models.spatial import CELL_AGENT, CONTEXT_SCALE, TARGET_CELL, SpatialConfig, SpatialEncoder, quarter_means
from hltp.models.temporal import TemporalConfig, TemporalEncoder, quarter_ends
from hltp.models.visual_pooling import VISUAL_SCALE, pooled_visual


def gatv2_reference(gat: DenseGATv2, x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """GATv2 by explicit loops over nodes, edges and heads, in float64 numpy."""
    w_s = gat.lin_source.weight.detach().double().numpy()
    b_s = gat.lin_source.bias.detach().double().numpy()
    w_t = gat.lin_target.weight.detach().double().numpy()
    b_t = gat.lin_target.bias.detach().double().numpy()
    att = gat.att.detach().double().numpy()
    bias = gat.bias.detach().double().numpy()
    heads, c = att.shape
    n = x.shape[0]
    src = (x @ w_s.T + b_s).reshape(n, heads, c)
    dst = (x @ w_t.T + b_t).reshape(n, heads, c)
    out = np.zeros((n, heads, c))
    for i in range(n):
        for h in range(heads):
            nbrs = [j for j in range(n) if mask[j] or j == i]
            z = [dst[i, h] + src[j, h] for j in nbrs]
            e = np.array([att[h] @ np.where(v > 0, v, 0.2 * v) for v in z])
            a = np.exp(e - e.max())
            a /= a.sum()
            out[i, h] = sum(a_k * src[j, h] for a_k, j in zip(a, nbrs))
    return out.reshape(n, heads * c) + bias


def test_gatv2_matches_loop_reference():
    torch.manual_seed(0)
    gat = DenseGATv2(5, 3, heads=2)
    x = torch.randn(2, 6, 5)
    mask = torch.tensor([[1, 1, 0, 1, 0, 1], [1, 0, 0, 0, 0, 0]], dtype=torch.bool)
    out = gat(x, mask)
    for s in range(2):
        ref = gatv2_reference(gat, x[s].double().numpy(), mask[s].numpy())
        present = mask[s].numpy()
        np.testing.assert_allclose(out[s].detach().numpy()[present], ref[present], atol=1e-5)
    np.testing.assert_allclose(gat(x, mask, query=3).detach().numpy(), out[:, 3].detach().numpy(), atol=1e-6)


def test_gatv2_lonely_node_is_its_own_projection():
    # With no present neighbour, attention has only the self loop: out = W_s x + b.
    torch.manual_seed(1)
    gat = DenseGATv2(4, 2, heads=3)
    x = torch.randn(1, 5, 4)
    mask = torch.tensor([[True, False, False, False, False]])
    expected = gat.lin_source(x[:, 0]) + gat.bias
    torch.testing.assert_close(gat(x, mask, query=0), expected, atol=1e-6, rtol=0)


def test_gatv2_identical_nodes_average_to_the_same_value():
    # Identical features give equal scores, so the output is the (common) projection.
    torch.manual_seed(2)
    gat = DenseGATv2(3, 2, heads=2)
    x = torch.randn(1, 1, 3).expand(1, 4, 3)
    out = gat(x, torch.ones(1, 4, dtype=torch.bool))
    expected = (gat.lin_source(x[:, :1]) + gat.bias).expand(1, 4, 4)
    torch.testing.assert_close(out, expected, atol=1e-6, rtol=0)


def test_gatv2_batch_of_two_equals_two_batches_of_one():
    torch.manual_seed(3)
    gat = DenseGATv2(4, 4, heads=2)
    x = torch.randn(2, 7, 4)
    mask = torch.rand(2, 7) < 0.5
    mask[:, 0] = True
    both = gat(x, mask)
    for s in range(2):
        alone = gat(x[s:s + 1], mask[s:s + 1])
        torch.testing.assert_close(both[s:s + 1], alone, atol=1e-6, rtol=0)


def test_gatv2_ignores_absent_node_features():
    torch.manual_seed(4)
    gat = DenseGATv2(4, 4, heads=2)
    x = torch.randn(3, 6, 4)
    mask = torch.tensor([[1, 1, 0, 1, 0, 0]] * 3, dtype=torch.bool)
    changed = x.clone()
    changed[:, ~mask[0]] = 100 * torch.randn(3, 3, 4)
    torch.testing.assert_close(gat(x, mask)[:, mask[0]], gat(changed, mask)[:, mask[0]], atol=1e-6, rtol=0)
    assert not torch.allclose(gat(x, mask)[:, 0], gat(x, torch.ones_like(mask))[:, 0])


def test_quarters_of_a_history():
    assert quarter_ends(16) == [3, 7, 11, 15]
    assert quarter_ends(4) == [0, 1, 2, 3]
    assert quarter_ends(7) == [1, 3, 5, 6]  # as torch.arange(7).tensor_split(4)
    with pytest.raises(ValueError, match="at least 4"):
        quarter_ends(3)
    x = torch.arange(16.0).view(1, 16)
    assert quarter_means(x, dim=1).tolist() == [[1.5, 5.5, 9.5, 13.5]]


def test_pooled_visual_weights_and_masks():
    s = torch.arange(1.0, 9.0).view(1, 2, 1, 4)
    h = torch.tensor([[[2.0], [3.0]]])
    mask = torch.tensor([[True, False]])
    scale = torch.tensor(VISUAL_SCALE)
    out = pooled_visual(s, h, mask, use_weight=True)
    torch.testing.assert_close(out[0, 0, 0], torch.tensor([2.0, 4.0, 6.0, 8.0]) / scale)
    assert out[0, 1].abs().sum() == 0
    unweighted = pooled_visual(s, h, torch.ones(1, 2, dtype=torch.bool), use_weight=False)[0, 1, 0]
    torch.testing.assert_close(unweighted, torch.tensor([5.0, 6.0, 7.0, 8.0]) / scale)


def test_gaussian_params_bounds_and_cumulative_means():
    raw = torch.zeros(1, 3, 5)
    raw[0, :, 0] = torch.tensor([1.0, 2.0, 3.0])
    raw[0, 0, 2:4] = -1e4  # sigma floor
    raw[0, 1, 4] = 1e4    # rho saturates at RHO_MAX, never 1
    raw[0, 2, 4] = -1e4
    out = gaussian_params(raw)[0]
    assert out[:, 0].tolist() == [1.0, 3.0, 6.0]
    assert out[0, 2].item() == pytest.approx(SIGMA_MIN)
    assert out[1, 2].item() == pytest.approx(np.log(2) + SIGMA_MIN, rel=1e-6)
    assert out[1, 4].item() == pytest.approx(RHO_MAX) and out[2, 4].item() == pytest.approx(-RHO_MAX)
    assert out[:, 4].abs().max() < 1


def test_maneuver_codes_follow_prediction_mode_order():
    codes = maneuver_codes(3, 2)  # mode m = lon * 3 + lat
    assert codes.shape == (6, 5)
    for m in range(6):
        lon, lat = divmod(m, 3)
        expected = [0.0] * 5
        expected[lat] = 1.0
        expected[3 + lon] = 1.0
        assert codes[m].tolist() == expected


def test_decoder_mode_probabilities_and_unimodal():
    torch.manual_seed(5)
    dec = MultimodalDecoder(6, DecoderConfig(hidden=8), n_lat=3, n_lon=3, fut_steps=4)
    pred = dec(torch.randn(2, 6))
    assert pred.traj.shape == (2, 9, 4, 5)
    joint = pred.lon_prob[:, :, None] * pred.lat_prob[:, None, :]
    torch.testing.assert_close(pred.mode_prob, joint.flatten(1))
    torch.testing.assert_close(pred.mode_prob.sum(1), torch.ones(2), atol=1e-6, rtol=0)
    uni = MultimodalDecoder(6, DecoderConfig(hidden=8), multimodal=False, fut_steps=4)(torch.randn(2, 6))
    assert uni.traj.shape == (2, 1, 4, 5) and uni.lat_prob is None and uni.lon_prob is None
    with pytest.raises(ValueError):
        MultimodalDecoder(6, DecoderConfig(), n_lat=0)


def test_modality_disparity_closed_form():
    t = torch.tensor([[[1.0, 2.0], [3.0, 4.0]]])  # mean token (2, 3)
    s = torch.tensor([[[0.0, 1.0]]])              # mean token (0, 1)
    assert modality_disparity(t, s).item() == pytest.approx((4 + 4) / 2)


def test_fusion_st_loss_uses_its_tokens_and_spatial_is_optional():
    torch.manual_seed(6)
    fuse = FusionModule(FusionConfig(d_model=8, heads=2, ff=16, layers=1)).eval()
    o_t, o_s = torch.randn(2, 4, 3), torch.randn(2, 4, 5)
    hidden, st = fuse(o_t, o_s)
    tokens = fuse.encoder(fuse.embed(torch.cat([o_t, o_s], 2).transpose(1, 2)))
    assert st.item() == pytest.approx(modality_disparity(tokens[:, :3], tokens[:, 3:]).item(), rel=1e-6)
    assert hidden.shape == (2, 8)
    hidden_t, none = fuse(o_t, None)
    assert hidden_t.shape == (2, 3) and none is None


def test_spatial_grid_puts_the_target_in_its_own_cell():
    assert TARGET_CELL == 19 and CELL_AGENT[TARGET_CELL] == 0
    assert [CELL_AGENT[g].item() for g in (0, 18, 20, 38)] == [1, 19, 21, 39]
    torch.manual_seed(7)
    enc = SpatialEncoder(SpatialConfig(channels=4, heads=1, head_features=3)).eval()
    ctx = torch.randn(1, 40, 8, 2)
    only_target = torch.zeros(1, 40, dtype=torch.bool)
    only_target[0, 0] = True
    with torch.no_grad():
        base = enc(ctx, only_target)
        ctx2 = ctx.clone()
        ctx2[0, 1:] = torch.randn(39, 8, 2)  # absent neighbours change nothing
        torch.testing.assert_close(enc(ctx2, only_target), base, atol=1e-6, rtol=0)
        ctx2[0, 0] += 1.0  # the target's own context does
        assert not torch.allclose(enc(ctx2, only_target), base)
        with_leader = only_target.clone()
        with_leader[0, 1 + 1 * 13 + 7] = True  # the vehicle one row ahead in the own lane
        ctx3 = ctx.clone()
        ctx3[0, 1 + 1 * 13 + 7] += 1.0  # a present neighbour's context does too
        assert not torch.allclose(enc(ctx3, with_leader), enc(ctx, with_leader))


def test_spatial_encoder_reads_context_in_model_units():
    # The encoder on M equals the same weights on M / CONTEXT_SCALE with the scaling undone.
    torch.manual_seed(13)
    enc = SpatialEncoder(SpatialConfig(channels=4, heads=1, head_features=3)).eval()
    ctx = torch.randn(2, 40, 8, 2) * torch.tensor([10.0, 0.05])
    mask = torch.rand(2, 40) < 0.5
    mask[:, 0] = True
    with torch.no_grad():
        base = enc(ctx, mask)
        unit = copy.deepcopy(enc)
        unit.scale.fill_(1.0)
        torch.testing.assert_close(unit(ctx / torch.tensor(CONTEXT_SCALE), mask), base, atol=1e-6, rtol=0)
        assert not torch.allclose(unit(ctx, mask), base)


def test_temporal_encoder_ignores_absent_agents():
    torch.manual_seed(8)
    enc = TemporalEncoder(TemporalConfig(embed=4, hidden=6, heads=2)).eval()
    vis = torch.randn(2, 40, 8, 4)
    mask = torch.rand(2, 40) < 0.3
    mask[:, 0] = True
    changed = vis.clone()
    changed[~mask] = torch.randn(int((~mask).sum()), 8, 4)
    with torch.no_grad():
        torch.testing.assert_close(enc(changed, mask), enc(vis, mask), atol=1e-6, rtol=0)
        assert enc(vis, mask).shape == (2, 4, 6)


def temporal_reference(enc: TemporalEncoder, visual: torch.Tensor, agent_mask: torch.Tensor) -> torch.Tensor:
    """The temporal encoder computed the straightforward way: the LSTM over ALL agents."""
    b, a, t, _ = visual.shape
    h, _ = enc.lstm(torch.nn.functional.leaky_relu(enc.embed(visual), 0.1).reshape(b * a, t, -1))
    h = h.view(b, a, t, -1)[:, :, quarter_ends(t)].transpose(1, 2).reshape(b * 4, a, -1)  # (B * Q, A, D)
    absent = (~agent_mask).repeat_interleave(4, dim=0)  # (B * Q, A)
    return enc.attention(h[:, :1], h, h, key_padding_mask=absent, need_weights=False)[0].view(b, 4, -1)


@pytest.mark.parametrize("steps", [16, 6])
def test_temporal_encoder_present_agents_only_equals_all_agents(steps):
    torch.manual_seed(9)
    enc = TemporalEncoder(TemporalConfig(embed=8, hidden=12, heads=2))
    vis = torch.randn(5, 40, steps, 4)
    mask = torch.rand(5, 40) < 0.3
    mask[:, 0] = True
    mask[3, 0] = False  # a target marked absent is still the query
    mask[4] = False
    mask[4, 0] = True  # the target alone
    fast = enc(vis, mask)
    slow = temporal_reference(enc, vis, mask)
    torch.testing.assert_close(fast, slow, atol=1e-6, rtol=0)
    # The gradients agree too (the fast path is what trains).
    w = torch.randn(fast.shape)
    grad_fast = torch.autograd.grad((fast * w).sum(), list(enc.parameters()))
    grad_slow = torch.autograd.grad((slow * w).sum(), list(enc.parameters()))
    for g_f, g_s in zip(grad_fast, grad_slow):
        torch.testing.assert_close(g_f, g_s, atol=1e-5, rtol=1e-4)


def test_temporal_attention_of_a_sample_without_present_agents_is_the_output_bias():
    torch.manual_seed(11)
    enc = TemporalEncoder(TemporalConfig(embed=8, hidden=12, heads=3))
    vis = torch.randn(3, 40, 8, 4)
    mask = torch.rand(3, 40) < 0.5
    mask[1] = False  # nothing to attend to, not even the target
    out = enc(vis, mask)
    torch.testing.assert_close(out[1], enc.attention.out_proj.bias.expand(4, -1), atol=0, rtol=0)
    # The other samples do not see it: each alone gives the same numbers.
    for i in (0, 2):
        torch.testing.assert_close(out[i], enc(vis[i:i + 1], mask[i:i + 1])[0], atol=1e-6, rtol=0)


def test_fusion_layers_equal_torchs_transformer_encoder():
    torch.manual_seed(10)
    fuse = FusionModule(FusionConfig(d_model=8, heads=2, ff=12, layers=2, dropout=0.0))
    temporal, spatial = torch.randn(3, 4, 5), torch.randn(3, 4, 6)
    series = torch.cat([temporal, spatial], dim=2).transpose(1, 2)  # (B, V, Q)
    for training in (False, True):  # train mode without dropout: the same numbers and gradients
        fuse.train(training)
        hidden, st_loss = fuse(temporal, spatial)
        tokens = fuse.encoder(fuse.embed(series))
        torch.testing.assert_close(hidden, fuse.project(tokens).squeeze(-1), atol=1e-5, rtol=0)
        torch.testing.assert_close(st_loss, modality_disparity(tokens[:, :5], tokens[:, 5:]), atol=1e-6, rtol=0)
    grads = torch.autograd.grad(hidden.sum() + st_loss, list(fuse.parameters()))
    ref = torch.autograd.grad(fuse.project(tokens).sum() + modality_disparity(tokens[:, :5], tokens[:, 5:]),
                              list(fuse.parameters()))
    for g, r in zip(grads, ref):
        torch.testing.assert_close(g, r, atol=1e-5, rtol=1e-4)


def test_attention_dropout_keeps_the_expected_output():
    torch.manual_seed(11)
    attn = torch.nn.MultiheadAttention(4, 2, batch_first=True)
    x = torch.randn(1, 3, 4)
    with torch.no_grad():
        plain = self_attention(attn, x, 0.0)
        dropped = self_attention(attn, x.expand(4000, -1, -1), 0.5)  # 4000 independent draws
    assert not torch.allclose(dropped[:1], plain)
    # Dropped weights are rescaled by 1 / (1 - p), so the mean output is the plain one.
    torch.testing.assert_close(dropped.mean(0), plain[0], atol=0.03, rtol=0)


def test_fusion_attention_dropout_is_its_own_setting():
    torch.manual_seed(12)
    temporal, spatial = torch.randn(3, 4, 5), torch.randn(3, 4, 6)
    outs = {}
    for p in (0.0, 0.5):
        fuse = FusionModule(FusionConfig(d_model=8, heads=2, ff=12, layers=1, dropout=0.0,
                                         attention_dropout=p)).train()
        outs[p] = (fuse(temporal, spatial)[0], fuse(temporal, spatial)[0])
    torch.testing.assert_close(*outs[0.0], atol=0, rtol=0)  # residual dropout 0: deterministic
    assert not torch.allclose(*outs[0.5])  # the attention weights are dropped
