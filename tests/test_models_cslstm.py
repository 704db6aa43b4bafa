"""CS-LSTM baseline: shapes, valid distributions, gradients, batch invariance, size."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from hltp.data.batch import TrajBatch
from hltp.data.synthetic import synthetic_batch
from hltp.models.cslstm import CSLSTM, CSLSTMConfig
from single_thread import one_thread  # noqa: F401 (autouse fixture)


def _model(**changes) -> CSLSTM:
    torch.manual_seed(0)
    return CSLSTM(CSLSTMConfig(**changes))


def test_parameter_count_matches_published_model():
    n = sum(p.numel() for p in _model().parameters())
    # Published sizes (encoder 64, decoder 128, 3 x 2 maneuvers): 194,954.
    assert abs(n - 194_954) / 194_954 < 0.02
    assert n == 194_954


@pytest.mark.parametrize("multimodal", [True, False])
def test_shapes_and_valid_distributions(multimodal):
    model = _model(multimodal=multimodal)
    pred = model(synthetic_batch(5, seed=1))
    m = 6 if multimodal else 1
    assert pred.traj.shape == (5, m, 25, 5)
    assert torch.isfinite(pred.traj).all()
    assert (pred.traj[..., 2:4] > 0).all()
    assert (pred.traj[..., 4].abs() < 1).all()
    if multimodal:
        assert pred.lat_prob.shape == (5, 3) and pred.lon_prob.shape == (5, 2)
        torch.testing.assert_close(pred.lat_prob.sum(1), torch.ones(5))
        torch.testing.assert_close(pred.lon_prob.sum(1), torch.ones(5))
        torch.testing.assert_close(pred.mode_prob.sum(1), torch.ones(5))
    else:
        assert pred.lat_prob is None and pred.lon_prob is None


def test_every_parameter_gets_a_gradient_and_a_step_changes_weights():
    model = _model()
    batch = synthetic_batch(8, seed=2)
    assert batch.nbr_mask.any()
    pred = model(batch)
    loss = pred.traj.square().mean() + pred.lat_prob[:, 0].mean() + pred.lon_prob[:, 0].mean()
    loss.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name
    before = [p.detach().clone() for p in model.parameters()]
    torch.optim.Adam(model.parameters(), lr=1e-3).step()
    for (name, p), old in zip(model.named_parameters(), before):
        assert not torch.equal(p, old), name


def test_two_scenes_batched_equal_each_alone():
    model = _model().eval()
    a, b = synthetic_batch(1, seed=3), synthetic_batch(1, seed=4)
    with torch.no_grad():
        both = model(TrajBatch.cat([a, b]))
        pa, pb = model(a), model(b)
    torch.testing.assert_close(both.traj, torch.cat([pa.traj, pb.traj]), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(both.lat_prob, torch.cat([pa.lat_prob, pb.lat_prob]))
    torch.testing.assert_close(both.lon_prob, torch.cat([pa.lon_prob, pb.lon_prob]))


def test_neighbours_change_the_prediction_and_empty_grid_runs():
    model = _model().eval()
    batch = synthetic_batch(4, seed=5)
    empty = dataclasses.replace(
        batch, nbr_mask=torch.zeros_like(batch.nbr_mask), nbr_hist=torch.zeros_like(batch.nbr_hist)
    )
    with torch.no_grad():
        full, alone = model(batch), model(empty)
    assert torch.isfinite(alone.traj).all()
    has_nbr = batch.nbr_mask.any(1)
    assert (full.traj - alone.traj)[has_nbr].abs().max() > 1e-4


def test_history_is_taken_from_the_end():
    model = _model(hist_steps=8).eval()
    batch = synthetic_batch(3, seed=6)
    with torch.no_grad():
        torch.testing.assert_close(model(batch).traj, model(batch.last_steps(8)).traj)


def test_mode_m_is_decoded_with_maneuver_lon_major():
    model = _model().eval()
    batch = synthetic_batch(2, seed=7)
    with torch.no_grad():
        pred = model(batch)
        hist_enc = model.act(model.dyn_emb(model.encode_tracks(batch.hist)))
        enc = torch.cat([model.social_encoding(batch.nbr_hist, batch.nbr_mask), hist_enc], 1)
        for m in range(6):
            lon, lat = divmod(m, 3)
            code = torch.zeros(2, 5)
            code[:, lat] = 1.0
            code[:, 3 + lon] = 1.0
            want = model.decode(torch.cat([enc, code], 1))
            torch.testing.assert_close(pred.traj[:, m], want, rtol=1e-5, atol=1e-6)


def test_forward_maneuver_is_the_chosen_mode_of_forward():
    model = _model().eval()
    batch = synthetic_batch(5, seed=8)
    with torch.no_grad():
        full = model(batch)
        fast = model.forward_maneuver(batch, batch.lat, batch.lon)
    mode = batch.lon * 3 + batch.lat
    assert fast.traj.shape == (5, 1, 25, 5)
    torch.testing.assert_close(fast.traj[:, 0], full.traj[torch.arange(5), mode], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(fast.lat_prob, full.lat_prob)
    torch.testing.assert_close(fast.lon_prob, full.lon_prob)


@pytest.mark.parametrize("cell, row, lane", [(0, 0, 0), (5, 5, 0), (19, 6, 1), (31, 5, 2), (38, 12, 2)])
def test_grid_cell_lands_at_its_row_and_lane_in_the_social_tensor(cell, row, lane):
    # CS-LSTM's collate puts cell g at mask[b, g // 13, g % 13] and permutes to (B, E, 13, 3):
    # rows run along the road (behind -> ahead), columns are the left, own, right lanes.
    model = _model().eval()
    batch = synthetic_batch(2, seed=8)
    mask = torch.zeros_like(batch.nbr_mask)
    mask[1, cell] = True
    batch = dataclasses.replace(batch, nbr_mask=mask)
    seen = {}
    hook = model.soc_conv.register_forward_hook(lambda m, inp, out: seen.update(grid=inp[0]))
    with torch.no_grad():
        model(batch)
    hook.remove()
    occupied = seen["grid"].abs().sum(dim=1) > 0                     # (B, 13, 3)
    assert occupied.shape == (2, 13, 3)
    assert occupied.nonzero().tolist() == [[1, row, lane]]


@pytest.mark.parametrize("multimodal", [True, False])
def test_velocity_anchor_adds_the_constant_velocity_line_to_every_mode(multimodal):
    torch.manual_seed(3)
    plain = CSLSTM(CSLSTMConfig(multimodal=multimodal)).eval()
    anchored = CSLSTM(CSLSTMConfig(multimodal=multimodal, velocity_anchor=True)).eval()
    anchored.load_state_dict(plain.state_dict())  # the same weights: only the anchor differs
    batch = synthetic_batch(4, seed=2)
    with torch.no_grad():
        a, b = plain(batch), anchored(batch)
        one = anchored.forward_maneuver(batch, batch.lat, batch.lon)
    step = batch.hist[:, -1] - batch.hist[:, -2]  # (B, 2) the last history step
    line = torch.arange(1.0, 26.0)[None, None, :, None] * step[:, None, None, :]  # (B, 1, T_f, 2)
    torch.testing.assert_close(b.traj[..., :2], a.traj[..., :2] + line, atol=1e-4, rtol=1e-6)
    torch.testing.assert_close(b.traj[..., 2:], a.traj[..., 2:], atol=0, rtol=0)
    mode = batch.lon * 3 + batch.lat if multimodal else torch.zeros_like(batch.lat)
    torch.testing.assert_close(one.traj[:, 0], b.traj[torch.arange(4), mode], atol=1e-5, rtol=1e-6)
