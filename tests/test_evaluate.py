"""Evaluation loop and constant-velocity baseline on synthetic samples with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from hltp.data.batch import TrajBatch
from hltp.data.synthetic import MemorySampleSet, synthetic_batch
from hltp.evaluation.evaluate import build_report, evaluate, format_table, input_transform
from hltp.models.constant_velocity import ConstantVelocity
from hltp.models.output import Prediction


def test_constant_velocity_rmse_equals_numpy_extrapolation():
    data = synthetic_batch(50, seed=1)
    metrics = evaluate(ConstantVelocity(), MemorySampleSet(data), batch_size=7).compute()
    h, f = data.hist.double().numpy(), data.fut.double().numpy()
    step = h[:, -1] - h[:, -2]  # (n, 2) per 0.2 s
    pred = h[:, -1, None] + np.arange(1, 26)[None, :, None] * step[:, None]
    expected = np.sqrt(((pred - f) ** 2).sum(-1).mean(0))[[4, 9, 14, 19, 24]]
    np.testing.assert_allclose(metrics["rmse_m"], expected, rtol=1e-6)
    assert metrics["samples"] == 50


def test_constant_velocity_is_exact_on_constant_velocity_motion():
    data = synthetic_batch(4, seed=2)
    v = torch.tensor([0.3, 20.0])  # m/s
    data.hist = torch.arange(-15, 1, dtype=torch.float32)[None, :, None] * 0.2 * v + torch.zeros(4, 1, 1)
    data.fut = torch.arange(1, 26, dtype=torch.float32)[None, :, None] * 0.2 * v + torch.zeros(4, 1, 1)
    out = evaluate(ConstantVelocity(), MemorySampleSet(data)).compute()
    assert max(out["rmse_m"]) < 1e-5


def test_evaluation_does_not_depend_on_batch_size():
    data = MemorySampleSet(synthetic_batch(23, seed=4))
    a = evaluate(ConstantVelocity(), data, batch_size=1).compute()
    b = evaluate(ConstantVelocity(), data, batch_size=100).compute()
    np.testing.assert_allclose(a["rmse_m"], b["rmse_m"], rtol=1e-12)
    assert a["min_ade_m"] == pytest.approx(b["min_ade_m"], rel=1e-12)


class HistoryLengthProbe(nn.Module):
    """Predicts zeros and records the history lengths it is given."""

    def __init__(self):
        super().__init__()
        self.seen: list[int] = []

    def forward(self, batch: TrajBatch) -> Prediction:
        self.seen.append(batch.hist_steps)
        traj = torch.zeros(len(batch), 1, batch.fut_steps, 5)
        traj[..., 2:4] = 1.0
        return Prediction(traj, None, None)


def test_half_history_feeds_the_last_eight_steps_and_scores_full_future():
    data = synthetic_batch(10, seed=5)
    probe = HistoryLengthProbe()
    out = evaluate(probe, MemorySampleSet(data), batch_size=4,
                   transform=input_transform(None, half_history=True)).compute()
    assert probe.seen == [8, 8, 8]
    # A zero prediction's RMSE is the root mean squared norm of the future itself.
    expected = data.fut.double().pow(2).sum(-1).mean(0).sqrt()[[4, 9, 14, 19, 24]]
    np.testing.assert_allclose(out["rmse_m"], expected.numpy(), rtol=1e-9)


def test_report_and_table_name_the_scored_mode():
    data = MemorySampleSet(synthetic_batch(6, seed=6))
    report = build_report(evaluate(ConstantVelocity(), data), model="cv", data_hash="abc",
                          split="test", params=0, multimodal=False)
    assert report["model"] == "cv" and report["data"] == "abc" and report["nll"] is None
    assert len(report["rmse_m"]) == 5
    table = format_table([report])
    assert "single predicted mode" in table
    assert f"{report['rmse_m'][4]:.3f}" in table


def test_missing_history_feeds_interpolated_points_to_the_model():
    # 0.4 s missing: steps T_h-3 and T_h-2 are re-filled on the line from T_h-4 to the present,
    # so constant velocity extrapolates the mean velocity of the last 0.6 s.
    data = synthetic_batch(30, seed=8)
    out = evaluate(ConstantVelocity(), MemorySampleSet(data), batch_size=8,
                   transform=input_transform(0.4, half_history=False)).compute()
    h, f = data.hist.double().numpy(), data.fut.double().numpy()
    step = (h[:, -1] - h[:, -4]) / 3.0
    pred = h[:, -1, None] + np.arange(1, 26)[None, :, None] * step[:, None]
    expected = np.sqrt(((pred - f) ** 2).sum(-1).mean(0))[[4, 9, 14, 19, 24]]
    np.testing.assert_allclose(out["rmse_m"], expected, rtol=1e-5)


def test_table_and_json_show_how_the_history_was_fed():
    data = MemorySampleSet(synthetic_batch(6, seed=6))
    metrics = evaluate(ConstantVelocity(), data)
    reports = [build_report(metrics, model="cv", data_hash="abc", split="test", params=0, multimodal=False,
                            missing_s=m, half_history=h) for m, h in ((None, False), (1.2, False), (None, True))]
    assert [r["history"] for r in reports] == ["full", "1.2 s missing", "last 1.5 s"]
    assert reports[1]["missing_s"] == 1.2 and reports[2]["half_history"] is True
    rows = format_table(reports).splitlines()
    assert rows[1].split()[:2] == ["model", "history"]
    assert "1.2 s missing" in rows[3] and "last 1.5 s" in rows[4] and rows[2].split()[1] == "full"
