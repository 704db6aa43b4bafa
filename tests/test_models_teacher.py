"""The HLTP++ teacher and each of its ablation variants, on random valid batches."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from model_batches import (assert_batched_equals_each_alone, assert_every_parameter_learns,
                           assert_forward_maneuver_is_gt_mode, assert_valid_prediction,
                           assert_valid_variant_prediction, with_absent_agents_scrambled)

from hltp.data.synthetic import synthetic_batch

from hltp.config import from_dict, to_dict
from hltp.models.decoder import DecoderConfig
from hltp.models.fusion import FusionConfig
from hltp.models.spatial import SpatialConfig
from hltp.models.teacher import Teacher, TeacherConfig
from hltp.models.temporal import TemporalConfig

# A small teacher keeps the tests fast; the default size is checked separately.
SMALL = TeacherConfig(
    temporal=TemporalConfig(embed=8, hidden=16, heads=2),
    spatial=SpatialConfig(channels=8, heads=2, head_features=4),
    itransformer=FusionConfig(d_model=16, heads=2, ff=32, layers=1),
    decoder=DecoderConfig(hidden=16),
)

VARIANTS = {
    "full": {},
    "A_no_visual_pooling": {"visual_pooling": False},
    "B_no_spatial_encoder": {"spatial_encoder": False},
    "C_no_fusion": {"fusion": False},
    "B_C_temporal_only": {"spatial_encoder": False, "fusion": False},
    "E_unimodal": {"multimodal": False},
    "maneuvers_3x3": {"n_lon": 3},
    "no_velocity_anchor": {"velocity_anchor": False},
    "oneshot_decoder": {"decoder": DecoderConfig(hidden=16, kind="oneshot", basis=4)},
    "spiking_decoder": {"decoder": DecoderConfig(hidden=16, kind="spiking")},
}


def small(**changes) -> Teacher:
    torch.manual_seed(0)
    return Teacher(dataclasses.replace(SMALL, **changes))


@pytest.mark.parametrize("name", VARIANTS)
def test_variant_predicts_valid_distributions_and_learns(name):
    changes = VARIANTS[name]
    model = small(**changes)
    batch = synthetic_batch(3, n_lon=changes.get("n_lon", 2))
    pred = model(batch)
    assert_valid_variant_prediction(pred, 3, changes)
    has_st = changes.get("spatial_encoder", True) and changes.get("fusion", True)
    assert ("st_loss" in pred.aux) == has_st
    if has_st:
        assert pred.aux["st_loss"].shape == () and pred.aux["st_loss"] >= 0
    assert_every_parameter_learns(model, batch)


@pytest.mark.parametrize("name", ["full", "C_no_fusion"])
def test_two_scenes_batched_equal_each_alone(name):
    model = small(**VARIANTS[name]).eval()
    assert_batched_equals_each_alone(model, synthetic_batch(2, seed=3))


def test_absent_agents_change_nothing():
    model = small().eval()
    batch = synthetic_batch(3, seed=4)
    with torch.no_grad():
        base = model(batch)
        scrambled = model(with_absent_agents_scrambled(batch))
    torch.testing.assert_close(scrambled.traj, base.traj, atol=1e-6, rtol=0)
    torch.testing.assert_close(scrambled.lat_prob, base.lat_prob, atol=1e-6, rtol=0)
    torch.testing.assert_close(scrambled.aux["st_loss"], base.aux["st_loss"], atol=1e-6, rtol=0)


def test_switches_cut_their_inputs():
    batch = synthetic_batch(2, seed=5)
    reweighted = dataclasses.replace(batch, visual_weight=torch.rand(batch.visual_weight.shape))
    recontext = dataclasses.replace(batch, context=torch.randn(batch.context.shape))
    with torch.no_grad():
        pooled = small().eval()
        assert not torch.allclose(pooled(reweighted).traj, pooled(batch).traj)
        assert not torch.allclose(pooled(recontext).traj, pooled(batch).traj)
        unpooled = small(visual_pooling=False).eval()
        torch.testing.assert_close(unpooled(reweighted).traj, unpooled(batch).traj, atol=0, rtol=0)
        no_spatial = small(spatial_encoder=False).eval()
        torch.testing.assert_close(no_spatial(recontext).traj, no_spatial(batch).traj, atol=0, rtol=0)


def test_runs_on_half_history_and_slices_its_own():
    model = small().eval()
    batch = synthetic_batch(2, seed=6)
    with torch.no_grad():
        assert_valid_prediction(model(batch.last_steps(8)), 2, 6)
        half = small(hist_steps=8).eval()
        torch.testing.assert_close(half(batch).traj, half(batch.last_steps(8)).traj, atol=0, rtol=0)
        with pytest.raises(ValueError, match="needs 8 history steps"):
            half(batch.last_steps(4))


def test_velocity_anchor_starts_on_the_constant_velocity_line():
    model = small(velocity_anchor=True).eval()
    torch.nn.init.zeros_(model.decoder.out.weight)
    torch.nn.init.zeros_(model.decoder.out.bias)
    batch = synthetic_batch(2, seed=7)
    step = batch.hist[:, -1] - batch.hist[:, -2]  # (B, 2)
    cv = batch.hist[:, -1:] + step[:, None] * torch.arange(1.0, 26.0)[None, :, None]  # (B, T_f, 2)
    with torch.no_grad():
        means = model(batch).means()  # (B, M, T_f, 2)
    torch.testing.assert_close(means, cv[:, None].expand_as(means), atol=1e-4, rtol=0)


def test_default_size_is_the_papers():
    model = Teacher()
    n = model.num_parameters()
    assert n == 453_431  # exact; the paper reports 453.45 K
    assert {name for name, _ in model.named_children()} == {"temporal", "spatial", "fusion", "decoder"}
    with torch.no_grad():
        assert_valid_prediction(model.eval()(synthetic_batch(2)), 2, 6)


def test_config_round_trips():
    cfg = dataclasses.replace(SMALL, fusion=False, hist_steps=8)
    assert from_dict(TeacherConfig, to_dict(cfg)) == cfg


@pytest.mark.parametrize("name", ["full", "E_unimodal", "maneuvers_3x3", "no_velocity_anchor",
                                  "oneshot_decoder", "spiking_decoder"])
def test_forward_maneuver_is_the_ground_truth_mode_of_forward(name):
    changes = VARIANTS[name]
    assert_forward_maneuver_is_gt_mode(small(**changes).eval(), changes.get("n_lon", 2),
                                       changes.get("multimodal", True))
