"""Units and windows on real data: the shared US-101 excerpt through ``hltp prepare``.

The shared data README gives the constant-velocity RMSE on these 276 vehicles
(0.750 / 1.887 / 3.398 / 5.283 / 7.501 m at 1-5 s over 124,472 samples with a
full 3 s history and 5 s future); reproducing it end to end checks the sample
rule, the 5 Hz windows, the units and the pooled RMSE at once.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from hltp.cli import main as hltp_main
from hltp.data.dataset import open_prepared

README_CV_RMSE_M = (0.750, 1.887, 3.398, 5.283, 7.501)
README_SAMPLES = 124_472
COLUMNS = "id=Vehicle_ID,time=Global_Time,x=local_x(m),y=local_y(m)"


@pytest.fixture(scope="module")
def us101(shared_data, tmp_path_factory):
    vehicles = shared_data / "ngsim-us101-excerpt" / "vehicles"
    if not vehicles.is_dir():
        pytest.skip(f"{vehicles} not found")
    out = tmp_path_factory.mktemp("us101") / "prepared"
    assert hltp_main(["prepare", "--format", "csv", "--input", str(vehicles), "--columns", COLUMNS,
                      "--units", "m", "--time-unit", "ms", "--splits", "0,0,100",
                      "--out", str(out), "--no-progress"]) == 0
    return vehicles, out


def test_us101_sample_count_and_one_window_against_the_raw_file(us101):
    vehicles, out = us101
    data = open_prepared(out)
    test = data.split("test")
    assert len(test) == README_SAMPLES and data.manifest["splits"]["test"]["vehicles"] == 276
    assert data.manifest["splits"]["train"]["samples"] == data.manifest["splits"]["val"]["samples"] == 0
    # One sample, checked against the raw CSV rows of its vehicle (metres, 0.2 s steps).
    j = 4321
    keys = test.sample_keys(np.array([j]))
    vid, frame = int(keys["vehicle"][0]), int(keys["frame"][0])
    raw = pd.read_csv(vehicles / f"{vid}.csv")
    raw = raw.set_index(raw["Global_Time"] // 100)            # the reader's 10 Hz frame: time / 0.1 s
    b = test.batch(np.array([j]))
    here = raw.loc[frame, ["local_x(m)", "local_y(m)"]].to_numpy(float)
    hist = raw.loc[[frame - 30 + 2 * k for k in range(16)], ["local_x(m)", "local_y(m)"]].to_numpy(float)
    fut = raw.loc[[frame + 2 * k for k in range(1, 26)], ["local_x(m)", "local_y(m)"]].to_numpy(float)
    np.testing.assert_allclose(b.hist[0].numpy(), hist - here, atol=1e-4)
    np.testing.assert_allclose(b.fut[0].numpy(), fut - here, atol=1e-4)


@pytest.mark.slow
def test_us101_constant_velocity_rmse_matches_readme(us101, tmp_path):
    _, out = us101
    report = tmp_path / "cv.json"
    assert hltp_main(["eval", "--baseline", "cv", "--data", str(out), "--split", "test",
                      "--json", str(report), "--no-progress"]) == 0
    result = json.loads(report.read_text())
    assert result["samples"] == README_SAMPLES
    # Constant velocity is deterministic: the README's figures to their 3 decimals.
    assert tuple(round(r, 3) for r in result["rmse_m"]) == README_CV_RMSE_M, result["rmse_m"]
    assert result["rmse_avg_m"] == pytest.approx(np.mean(result["rmse_m"]), rel=1e-6)
