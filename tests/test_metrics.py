"""Metric accumulators: closed forms, hand cases, exactness over batching and merging."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from hltp.metrics import MeanAccumulator, TrajectoryMetrics, horizon_steps
from hltp.models.output import Prediction


def random_prediction(n: int, *, seed: int = 0, n_lat: int = 3, n_lon: int = 2, fut_steps: int = 25):
    g = torch.Generator().manual_seed(seed)
    m = n_lat * n_lon
    traj = torch.empty(n, m, fut_steps, 5, dtype=torch.float64)
    traj[..., :2] = 3.0 * torch.randn(n, m, fut_steps, 2, generator=g, dtype=torch.float64)
    traj[..., 2:4] = 0.5 + torch.rand(n, m, fut_steps, 2, generator=g, dtype=torch.float64)
    traj[..., 4] = 0.9 * (2 * torch.rand(n, m, fut_steps, generator=g, dtype=torch.float64) - 1)
    lat = torch.softmax(torch.randn(n, n_lat, generator=g, dtype=torch.float64), 1)
    lon = torch.softmax(torch.randn(n, n_lon, generator=g, dtype=torch.float64), 1)
    fut = 3.0 * torch.randn(n, fut_steps, 2, generator=g, dtype=torch.float64)
    mask = (torch.rand(n, fut_steps, generator=g) > 0.2).double()
    mask[0] = 1.0
    lat_gt = torch.randint(0, n_lat, (n,), generator=g)
    lon_gt = torch.randint(0, n_lon, (n,), generator=g)
    return Prediction(traj, lat, lon), fut, mask, lat_gt, lon_gt


def test_horizon_steps_are_every_fifth_point():
    assert horizon_steps() == [4, 9, 14, 19, 24]


def test_rmse_matches_numpy_pooling_on_most_likely_predicted_mode():
    pred, fut, mask, lat, lon = random_prediction(37)
    acc = TrajectoryMetrics()
    acc.update(pred, fut, mask, lat, lon)
    out = acc.compute()

    t, f, mk = pred.traj.numpy(), fut.numpy(), mask.numpy()
    joint = (pred.lon_prob.numpy()[:, :, None] * pred.lat_prob.numpy()[:, None, :]).reshape(37, -1)
    best = joint.argmax(1)
    xy = t[np.arange(37), best, :, :2]  # (n, T_f, 2)
    se = ((xy - f) ** 2).sum(-1) * mk
    expected = np.sqrt(se.sum(0) / mk.sum(0))[[4, 9, 14, 19, 24]]
    np.testing.assert_allclose(out["rmse_m"], expected, rtol=1e-12)
    assert out["rmse_avg_m"] == pytest.approx(expected.mean(), rel=1e-12)

    # Scored on the predicted maneuver: the ground-truth mode gives a different number.
    gt_mode = lon.numpy() * 3 + lat.numpy()
    se_gt = ((t[np.arange(37), gt_mode, :, :2] - f) ** 2).sum(-1) * mk
    assert not np.allclose(np.sqrt(se_gt.sum(0) / mk.sum(0))[24], out["rmse_m"][4])


def test_min_ade_fde_and_maneuver_accuracy_on_hand_case():
    traj = torch.zeros(2, 2, 25, 5)
    traj[..., 2:4] = 1.0
    traj[0, 0, :, 0] = 4.0   # sample 0: mode 0 is 4 m off, mode 1 is 1 m off
    traj[0, 1, :, 0] = 1.0
    traj[1, 0, :, 1] = torch.arange(25.0)  # sample 1: mode 0 error grows 0..24, mode 1 is 2 m off
    traj[1, 1, :, 1] = 2.0
    lat = torch.tensor([[1.0], [1.0]])  # n_lat = 1
    lon = torch.tensor([[0.9, 0.1], [0.2, 0.8]])  # most likely: sample 0 mode 0, sample 1 mode 1
    fut = torch.zeros(2, 25, 2)
    mask = torch.ones(2, 25)
    mask[1, 10:] = 0.0  # sample 1's future ends after step 10
    acc = TrajectoryMetrics()
    acc.update(Prediction(traj, lat, lon), fut, mask, torch.tensor([0, 0]), torch.tensor([0, 0]))
    out = acc.compute()
    # ADE sample 0: min(4, 1) = 1; sample 1: min(mean(0..9) = 4.5, 2) = 2.
    assert out["min_ade_m"] == pytest.approx((1 + 2) / 2)
    # FDE sample 0: min(4, 1) = 1; sample 1 at its last valid step (9): min(9, 2) = 2.
    assert out["min_fde_m"] == pytest.approx((1 + 2) / 2)
    assert out["maneuver_acc"] == pytest.approx(0.5)  # sample 0 right (lon 0), sample 1 wrong
    # RMSE at 1 s: most likely modes are sample 0 mode 0 (4 m) and sample 1 mode 1 (2 m).
    assert out["rmse_m"][0] == pytest.approx(math.sqrt((16 + 4) / 2))
    # At 3 s only sample 0 is valid.
    assert out["rmse_m"][2] == pytest.approx(4.0)


def test_nll_matches_scipy_gaussian_mixture():
    pred, fut, mask, lat, lon = random_prediction(5, seed=3)
    acc = TrajectoryMetrics()
    acc.update(pred, fut, mask, lat, lon)
    weights = pred.mode_prob.numpy()
    total, count = 0.0, 0.0
    for i in range(5):
        for t in range(25):
            if mask[i, t] == 0:
                continue
            dens = 0.0
            for m in range(weights.shape[1]):
                mx, my, sx, sy, r = pred.traj[i, m, t].tolist()
                cov = [[sx * sx, r * sx * sy], [r * sx * sy, sy * sy]]
                dens += weights[i, m] * multivariate_normal.pdf(fut[i, t].numpy(), [mx, my], cov)
            total += -math.log(dens)
            count += 1
    assert acc.compute()["nll"] == pytest.approx(total / count, rel=1e-9)


def test_one_batch_equals_single_samples_equals_merged_halves():
    pred, fut, mask, lat, lon = random_prediction(20, seed=7)
    whole = TrajectoryMetrics()
    whole.update(pred, fut, mask, lat, lon)

    singles = TrajectoryMetrics()
    for i in range(20):
        sl = slice(i, i + 1)
        singles.update(Prediction(pred.traj[sl], pred.lat_prob[sl], pred.lon_prob[sl]),
                       fut[sl], mask[sl], lat[sl], lon[sl])

    halves = []
    for sl in (slice(0, 13), slice(13, 20)):
        a = TrajectoryMetrics()
        a.update(Prediction(pred.traj[sl], pred.lat_prob[sl], pred.lon_prob[sl]),
                 fut[sl], mask[sl], lat[sl], lon[sl])
        halves.append(a)
    merged = halves[0].merge(halves[1])

    ref = whole.compute()
    for other in (singles.compute(), merged.compute()):
        assert other["samples"] == ref["samples"] == 20
        for key in ("rmse_avg_m", "min_ade_m", "min_fde_m", "nll", "maneuver_acc"):
            assert other[key] == pytest.approx(ref[key], rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(other["rmse_m"], ref["rmse_m"], rtol=1e-12)


def test_unimodal_prediction_has_no_maneuver_accuracy():
    traj = torch.zeros(3, 1, 25, 5)
    traj[..., 2:4] = 1.0
    acc = TrajectoryMetrics()
    acc.update(Prediction(traj, None, None), torch.ones(3, 25, 2), torch.ones(3, 25))
    out = acc.compute()
    assert out["maneuver_acc"] is None
    assert out["rmse_m"] == pytest.approx([math.sqrt(2)] * 5)


def test_mean_accumulator_state_roundtrip():
    m = MeanAccumulator()
    m.update({"a": 1.0, "b": 3.0}, 2)
    n = MeanAccumulator()
    n.load_state_dict(m.state_dict())
    n.update({"a": 4.0, "b": 0.0}, 1)
    assert n.compute() == {"a": pytest.approx(2.0), "b": pytest.approx(2.0)}
