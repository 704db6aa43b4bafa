"""``hltp predict``: one row per sample and mode, equal to the model's own outputs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from hltp import cli
from hltp.training.checkpoint import save_checkpoint
from hltp.config import to_dict
from hltp.data.dataset import open_prepared
from hltp.models.decoder import DecoderConfig
from hltp.models.registry import build_model
from hltp.models.student import StudentConfig


@pytest.fixture(scope="module")
def run_and_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("predict")
    assert cli.main(["simulate", "--out", str(root / "sim"), "--minutes", "1", "--lanes", "3",
                     "--seed", "4", "--no-progress"]) == 0
    assert cli.main(["prepare", "--format", "ngsim", "--input", str(root / "sim"), "--out",
                     str(root / "prep"), "--no-progress"]) == 0
    torch.manual_seed(0)
    cfg = StudentConfig(hidden=16, encoding=16, decoder=DecoderConfig(hidden=16))
    model = build_model("student", cfg).eval()
    (root / "run").mkdir()
    save_checkpoint(root / "run" / "checkpoint.pt", {"kind": "student", "config": {"model": to_dict(cfg)},
                                                     "model": model.state_dict(), "epoch": 0})
    return root, model


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_rows_hold_ids_probabilities_and_the_model_trajectories(run_and_data, suffix, capsys):
    root, model = run_and_data
    out = root / f"pred{suffix}"
    assert cli.main(["predict", str(root / "run"), "--data", str(root / "prep"), "--out", str(out),
                     "--max-samples", "40", "--no-progress"]) == 0
    assert "40 samples x 6 modes = 240 rows" in capsys.readouterr().out
    table = pd.read_csv(out) if suffix == ".csv" else pd.read_parquet(out)
    assert len(table) == 240 and table["mode"].tolist()[:6] == list(range(6))
    assert list(table.columns[:7]) == ["split", "sample", "recording", "vehicle", "frame", "time_s", "mode"]
    assert (table["recording"] == "trajectories-sim-seed4").all()
    np.testing.assert_allclose(table["time_s"], table["frame"] / 10)
    assert table.groupby("sample")["mode_prob"].sum().to_numpy() == pytest.approx(1, abs=1e-5)
    assert table.groupby("sample")["most_likely"].sum().eq(1).all()
    first = table[table["sample"] == table["sample"].iloc[0]]
    assert first[["lat", "lon"]].values.tolist()[:4] == [["keep", "normal"], ["left", "normal"],
                                                          ["right", "normal"], ["keep", "brake"]]

    samples = open_prepared(root / "prep").split("test")
    idx = np.sort(table["sample"].unique())
    keys = samples.sample_keys(idx)
    np.testing.assert_array_equal(table["vehicle"].to_numpy()[::6], keys["vehicle"])
    with torch.no_grad():
        pred = model(samples.batch(idx))
    best = table[table["most_likely"]].sort_values("sample")
    mu_x = best[[f"mu_x_{k}" for k in range(1, 26)]].to_numpy()
    mu_y = best[[f"mu_y_{k}" for k in range(1, 26)]].to_numpy()
    np.testing.assert_allclose(np.stack([mu_x, mu_y], -1), pred.most_likely().numpy(), atol=1e-5)
    np.testing.assert_allclose(best["lat_prob_left"], pred.lat_prob[:, 1].numpy(), atol=1e-6)
    rho = table[[f"rho_{k}" for k in range(1, 26)]].to_numpy()
    assert (np.abs(rho) < 1).all()


def test_an_unknown_suffix_is_refused_before_any_work(run_and_data, capsys):
    root, _ = run_and_data
    assert cli.main(["predict", str(root / "run"), "--data", str(root / "prep"),
                     "--out", str(root / "p.xlsx")]) == 2
    assert "expected a .parquet or .csv file" in capsys.readouterr().err
    assert not (root / "p.xlsx").exists()
