"""Calibration statistics on hand-countable tracks, parity with the README's CV figures on the
real excerpt, the search's determinism, and ``hltp simulate --like`` / ``--preset`` end to end."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hltp.cli import main
from hltp.data.simulate import calibrate as cal
from hltp.data.simulate.config import SimulationConfig
from hltp.data.simulate.presets import PRESETS, preset_config
from hltp.data.simulate.statistics import (TrackArrays, cv_rmse, lane_changes, prepared_tracks,
                                           time_headways, traffic_statistics)
from hltp.data.samples import SampleConfig, sample_rows
from hltp.errors import UserError

EXCERPT = Path(__file__).resolve().parents[2] / "shared" / "data" / "ngsim-us101-excerpt" / "vehicles"
if not EXCERPT.is_dir():
    EXCERPT = Path("/work/shared/data/ngsim-us101-excerpt/vehicles")


def one_vehicle(x, y, vehicle=1) -> TrackArrays:
    n = len(y)
    return TrackArrays(vehicle=np.full(n, vehicle), frame=np.arange(n), x=np.asarray(x, float),
                       y=np.asarray(y, float), lane_width=3.7)


def test_lane_changes_count_settled_lanes_only():
    # lane 1 centre 1.85 m, lane 2 centre 5.55 m; 3.6-3.8 m is noise on the lane line.
    x = [1.85] * 5 + [3.6, 3.8, 3.6, 3.8] + [5.55] * 5 + [3.0, 1.85]
    assert lane_changes(one_vehicle(x, np.arange(len(x)))) == (1, 1)
    assert lane_changes(one_vehicle([1.85, 3.6, 3.8, 3.6, 1.85], np.arange(5))) == (0, 0)


def test_time_headway_by_hand():
    # Two vehicles in lane 1 in frames 0-1: the leader 20 m ahead of a 10 m/s follower.
    t = TrackArrays(vehicle=np.array([1, 1, 2, 2]), frame=np.array([0, 1, 0, 1]),
                    x=np.full(4, 1.0), y=np.array([20.0, 21.0, 0.0, 1.0]), lane_width=3.7)
    np.testing.assert_allclose(sorted(time_headways(t, np.full(4, 10.0))), [2.0, 2.0])


def test_cv_rmse_of_constant_acceleration_by_hand():
    # y = a t^2 / 2 at 10 Hz, a = 1 m/s^2: CV's velocity from t - 0.2 s and t lags by a * 0.1 s,
    # so at horizon h the error is a h^2 / 2 + 0.1 a h: 0.6 m at 1 s, 3.0 m at 2 s.
    t_s = np.arange(0, 12, 0.1)
    track = one_vehicle(np.full(len(t_s), 1.85), 0.5 * t_s**2)
    rows, _ = sample_rows(*track.bounds(), SampleConfig())
    np.testing.assert_allclose(cv_rmse(track, rows, SampleConfig()),
                               [0.5 * h * h + 0.1 * h for h in (1, 2, 3, 4, 5)], rtol=1e-9)


@pytest.mark.skipif(not EXCERPT.is_dir(), reason="needs ../shared/data (the real US-101 excerpt)")
def test_real_excerpt_statistics_match_the_readme(tmp_path):
    assert main(["prepare", "--format", "csv", "--input", str(EXCERPT), "--columns",
                 "id=Vehicle_ID,time=Global_Time,x=local_x(m),y=local_y(m)", "--units", "m",
                 "--time-unit", "ms", "--lane-width", "3.7", "--out", str(tmp_path / "us101"),
                 "--no-progress"]) == 0
    stats = traffic_statistics(prepared_tracks(tmp_path / "us101"))
    # The shared data's README: CV from the last two 5 Hz history points, 124,472 samples.
    assert stats["samples"] == 124_472
    np.testing.assert_allclose(stats["cv_rmse"], [0.750, 1.887, 3.398, 5.283, 7.501], atol=6e-4)
    np.testing.assert_allclose(stats["speed_q"][2], 12.14, atol=0.01)


def test_compare_and_loss_by_hand():
    real = {"speed_q": [10.0, 20.0], "lc_left_share": 0.5}
    sim = {"speed_q": [10.5, 20.0], "lc_left_share": 0.7}
    rows = cal.compare(sim, real)
    assert [(r["statistic"], r["ok"]) for r in rows] == [("speed_q", True), ("lc_left_share", False)]
    # speed: mean((0.05/0.1)^2, 0) = 0.125; left share: (0.2/0.1)^2 = 4
    assert cal.calibration_loss(rows) == pytest.approx(4.125)
    assert "| speed (m/s), quantile 5 % | 10.000 | 10.500 | 5.0% | 10% | yes |" in cal.comparison_markdown(rows)


def test_fitted_table_round_trips_through_toml():
    values = {p.name: p.read(SimulationConfig()) for p in cal.PARAMETERS}
    text = cal.table_toml(cal.fitted_table(values))
    cfg = SimulationConfig()
    from hltp.config import resolve
    assert resolve(SimulationConfig(), table=tomllib.loads(text)) == cfg  # the defaults fit to themselves


def test_a_presets_own_values_give_the_preset_exactly():
    # So '--preset us101 --like DIR --set calibration.rounds=0' measures the preset itself,
    # not one with the trucks' speeds re-derived from the defaults' proportions.
    base = preset_config("us101")
    values = {p.name: p.read(base) for p in cal.PARAMETERS}
    from hltp.config import resolve
    assert resolve(base, table=cal.fitted_table(values, base)) == base
    values["desired_speed_kmh"] *= 0.5
    trucks = resolve(base, table=cal.fitted_table(values, base)).drivers.truck_speed_kmh
    assert trucks[0] == pytest.approx(base.drivers.truck_speed_kmh[0] * 0.5, abs=1e-3)


def test_preset_us101_is_a_valid_config():
    cfg = preset_config("us101", minutes=1.0, seed=3)
    assert cfg.minutes == 1.0 and cfg.seed == 3 and set(PRESETS) == {"us101"}
    with pytest.raises(UserError, match="unknown simulation preset 'i80'"):
        preset_config("i80")


def test_simulate_like_fits_and_writes_a_config_it_accepts(tmp_path, capsys):
    real_sim = tmp_path / "real"
    assert main(["simulate", "--out", str(real_sim), "--minutes", "0.6", "--seed", "2", "--lanes", "2",
                 "--set", "warmup_s=5", "--set", "drivers.car_speed_kmh=70,8", "--no-progress"]) == 0
    assert main(["prepare", "--format", "ngsim", "--input", str(real_sim), "--out", str(tmp_path / "data"),
                 "--no-progress"]) == 0
    like = ["simulate", "--like", str(tmp_path / "data"), "--minutes", "0.3", "--lanes", "2",
            "--set", "warmup_s=5", "--set", "calibration.minutes=0.2", "--set", "calibration.rounds=1",
            "--set", "calibration.coarse=0.8", "--no-progress"]
    assert main([*like, "--out", str(tmp_path / "fit")]) == 0
    fit = json.loads((tmp_path / "fit" / "calibration.json").read_text())
    start = fit["search"][0]
    assert fit["loss"] <= start["loss"] and len(fit["search"]) <= 1 + len(cal.PARAMETERS)
    assert start["values"]["desired_speed_kmh"] == pytest.approx(
        min(160, fit["statistics"][1]["real"][-1] * 3.6 * 1.1), rel=1e-9)  # the guess from the 95 % speed
    md = (tmp_path / "fit" / "calibration.md").read_text()
    assert "| CV RMSE (m) at 5 s |" in md and "(not fitted)" in md
    assert "## Search\n\nThe search's best evaluation: 1 × 0.2 simulated min pooled (seed 11), loss" in md
    assert fit["search_statistics"][0]["statistic"] == "cv_rmse"
    assert (tmp_path / "fit" / "calibration.png").stat().st_size > 0
    # Deterministic: the same search again gives the same fit.
    assert main([*like, "--out", str(tmp_path / "again")]) == 0
    assert json.loads((tmp_path / "again" / "calibration.json").read_text())["fitted"] == fit["fitted"]
    # calibrated.toml is a --config of hltp simulate.
    assert main(["simulate", "--config", str(tmp_path / "fit" / "calibrated.toml"), "--minutes", "0.1",
                 "--set", "warmup_s=1", "--out", str(tmp_path / "reuse"), "--no-progress"]) == 0
    reused = json.loads(next((tmp_path / "reuse").glob("*.summary.json")).read_text())["config"]
    assert reused["inflow_veh_h_lane"] == fit["fitted"]["inflow_veh_h_lane"]
    assert reused["drivers"]["car_speed_kmh"] == fit["fitted"]["drivers"]["car_speed_kmh"]


def test_simulate_like_of_no_dataset_is_one_line(tmp_path, capsys):
    assert main(["simulate", "--like", str(tmp_path / "nothing"), "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 2
    assert "not a prepared dataset" in capsys.readouterr().err


def test_a_simulation_prepared_like_a_real_csv_has_the_same_statistics(tmp_path):
    from hltp.data.prepare import PrepareConfig, prepare
    from hltp.data.readers.options import ReadOptions
    from hltp.data.simulate.like_real import csv_options, write_like
    from hltp.data.simulate.traffic import simulate

    options = ReadOptions(columns="id=Vehicle_ID,time=Global_Time,x=local_x(m),y=local_y(m)", units="m",
                          time_unit="ms", lane_width=3.7)
    result = simulate(SimulationConfig(minutes=0.4, lanes=2, seed=5, warmup_s=10))
    write_like(result, tmp_path / "sim.csv", options)
    assert (tmp_path / "sim.csv").read_text().splitlines()[0] == "Vehicle_ID,Global_Time,local_x(m),local_y(m)"
    prepare("csv", [tmp_path / "sim.csv"], tmp_path / "data", PrepareConfig(read=options), progress=False)
    assert csv_options(tmp_path / "data") == options
    direct = traffic_statistics(cal.result_tracks(result))
    prepared = traffic_statistics(prepared_tracks(tmp_path / "data"))
    assert prepared["samples"] == direct["samples"] > 0
    np.testing.assert_allclose(prepared["cv_rmse"], direct["cv_rmse"], rtol=1e-3)
    np.testing.assert_allclose(prepared["speed_q"], direct["speed_q"], rtol=1e-3)


def test_pooled_tracks_keep_vehicles_of_different_seeds_apart():
    from hltp.data.simulate.config import SimulationConfig
    from hltp.data.simulate.traffic import simulate

    runs = [simulate(SimulationConfig(minutes=0.2, seed=s, lanes=2, warmup_s=5)) for s in (1, 2)]
    one, pooled = [cal.result_tracks(r) for r in runs], cal.pooled_tracks(runs)
    assert len(pooled.vehicle) == sum(len(t.vehicle) for t in one)
    assert len(np.unique(pooled.vehicle)) == sum(len(np.unique(t.vehicle)) for t in one)
    stats = traffic_statistics(pooled)
    assert stats["samples"] == sum(traffic_statistics(t)["samples"] for t in one)
    # Pooled quantiles lie between the two recordings' own: no vehicle of one recording
    # follows a vehicle of the other (a shared frame number once made them leaders).
    for key, at in (("speed_q", 2), ("headway_q", 1)):
        own = sorted(traffic_statistics(t)[key][at] for t in one)
        assert own[0] <= stats[key][at] <= own[1], key


def test_fit_over_pooled_seeds_in_a_pool_equals_in_turn_and_fits_only_the_named_parameters():
    from hltp.runtime.threads import parallel_map

    base = SimulationConfig(minutes=0.2, lanes=2, warmup_s=5, seed=4)
    from hltp.data.simulate.traffic import simulate
    real = traffic_statistics(cal.result_tracks(simulate(base)))
    cc = cal.CalibrationConfig(minutes=0.2, seeds=2, rounds=1, coarse=(0.8,),
                               parameters=("inflow_veh_h_lane", "demand_swing"))
    assert [p.name for p in cal.searched(cc)] == ["inflow_veh_h_lane", "demand_swing"]
    assert cal.evaluations(cc) == 3
    in_turn = cal.fit(real, base, cc)
    with parallel_map(2) as map_fn:
        pooled = cal.fit(real, base, cc, map_fn=map_fn)
    assert pooled["loss"] == in_turn["loss"] and pooled["values"] == in_turn["values"]
    assert len(in_turn["trail"]) == 3
    moved = {k for t in in_turn["trail"] for k, v in t["values"].items() if v != in_turn["trail"][0]["values"][k]}
    assert moved == {"inflow_veh_h_lane", "demand_swing"}
    with pytest.raises(UserError, match="calibration.parameters: unknown speed"):
        cal.searched(cal.CalibrationConfig(parameters=("speed",)))
