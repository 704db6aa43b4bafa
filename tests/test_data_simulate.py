"""``hltp simulate``: driver models on hand-made cases, and the recording it writes."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from hltp.cli import main
from hltp.data.simulate.drivers import idm_acceleration, idm_desired_gap, mobil_decision
from hltp.data.readers.options import ReadOptions
from hltp.data.readers.formats import read_inputs
from hltp.data.schema import FT, NGSIM_RAW_COLUMNS
from hltp.data.simulate.traffic import HighwaySimulator, SimulationConfig, lane_centre_m, simulate
from hltp.data.simulate.output import ngsim_columns, simulate_to_folder
from hltp.errors import UserError

IDM = dict(v0=30.0, T=1.5, a_max=1.0, b=2.0, s0=2.0)


# --- IDM (Treiber, Hennecke & Helbing 2000) -------------------------------------------

def test_idm_free_road_is_a_max_times_one_minus_speed_ratio_to_the_fourth():
    v = np.array([0.0, 10.0, 15.0, 30.0, 36.0])
    got = idm_acceleration(v, np.inf, 0.0, **IDM)
    np.testing.assert_allclose(got, 1.0 * (1 - (v / 30.0) ** 4))
    assert got[0] == 1.0 and got[3] == 0.0 and got[4] < 0


def test_idm_gap_term_on_a_hand_computed_case():
    # v = 20, leader 15 m/s slower-moving 30 m ahead: s* = 2 + 20*1.5 + 20*5/(2*sqrt(2))
    s_star = 2.0 + 30.0 + 100.0 / (2.0 * np.sqrt(2.0))
    assert idm_desired_gap(20.0, 5.0, T=1.5, a_max=1.0, b=2.0, s0=2.0) == pytest.approx(s_star)
    expected = 1.0 * (1 - (20 / 30) ** 4 - (s_star / 30.0) ** 2)
    assert idm_acceleration(20.0, 30.0, 5.0, **IDM) == pytest.approx(expected)
    assert expected == pytest.approx(-4.2383, abs=1e-4)


def test_idm_is_zero_at_the_equilibrium_gap_and_never_wants_less_than_s0():
    v = 20.0
    s_eq = (2.0 + v * 1.5) / np.sqrt(1 - (v / 30.0) ** 4)
    assert idm_acceleration(v, s_eq, 0.0, **IDM) == pytest.approx(0.0, abs=1e-12)
    assert idm_acceleration(v, s_eq * 1.1, 0.0, **IDM) > 0 > idm_acceleration(v, s_eq * 0.9, 0.0, **IDM)
    # A leader pulling away fast cannot shrink the desired gap below the jam gap s0.
    assert idm_desired_gap(20.0, -50.0, T=1.5, a_max=1.0, b=2.0, s0=2.0) == 2.0


# --- MOBIL (Kesting, Treiber & Helbing 2007) ---------------------------------------------

def test_mobil_incentive_weighs_the_followers_by_politeness():
    # own gain 1.0; new follower loses 0.6; old follower gains 0.2 -> 1.0 + p * (-0.4)
    args = (-0.5, 0.5, 0.3, -0.3, -0.1, 0.1)
    for p, expected in [(0.0, 1.0), (0.5, 0.8), (2.0, 0.2)]:
        ok, margin = mobil_decision(*args, politeness=p, threshold=0.1, b_safe=4.0)
        assert margin == pytest.approx(expected - 0.1)
        assert bool(ok)
    ok, margin = mobil_decision(*args, politeness=3.0, threshold=0.1, b_safe=4.0)
    assert not ok and margin == pytest.approx(1.0 - 1.2 - 0.1)


def test_mobil_safety_criterion_and_bias():
    # Big own gain, but the new follower would brake harder than b_safe: refused.
    ok, _ = mobil_decision(-2.0, 1.0, 0.0, -4.5, 0.0, 0.0, politeness=0.0, threshold=0.1, b_safe=4.0)
    assert not ok
    ok, _ = mobil_decision(-2.0, 1.0, 0.0, -3.9, 0.0, 0.0, politeness=0.0, threshold=0.1, b_safe=4.0)
    assert ok
    # No gain: a positive bias keeps the driver, a negative one (a mandatory merge) moves it.
    args = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert not mobil_decision(*args, politeness=0.2, threshold=0.1, b_safe=4.0, bias=0.3)[0]
    assert mobil_decision(*args, politeness=0.2, threshold=0.1, b_safe=4.0, bias=-0.3)[0]
    # Vectorised over drivers.
    ok, _ = mobil_decision(np.array([-1.0, -1.0]), 0.5, 0.0, np.array([-1.0, -6.0]), 0.0, 0.0,
                           politeness=0.0, threshold=0.1, b_safe=4.0)
    assert ok.tolist() == [True, False]


# --- hand-made scenes in the simulator -------------------------------------------------

def _quiet(**kw) -> SimulationConfig:
    """No inflow, no ramp, no noise: only the vehicles a test places."""
    base = dict(minutes=0.5, lanes=2, ramp=False, inflow_veh_h_lane=0.0, warmup_s=0.0,
                noise_ft=0.0, wander_ft=0.0, decision_interval_s=0.1)
    return SimulationConfig(**{**base, **kw})


def test_fast_driver_passes_a_slow_truck_with_a_3_to_5_s_lateral_move():
    sim = HighwaySimulator(_quiet())
    fast, slow = sim.place([100.0, 140.0], [25.0, 15.0], [2, 2], v0=[30.0, 15.0], politeness=0.0)
    r = sim.run()
    x = r.x[r.vid == fast]
    lane = r.lane[r.vid == fast]
    assert lane[0] == 2 and lane[-1] == 1 and r.lane_changes == {"left": 1, "right": 0}
    moving = np.flatnonzero(np.abs(np.diff(x)) > 1e-9)
    duration = (moving[-1] - moving[0] + 1) * 0.1
    assert 3.0 <= duration <= 5.0
    assert np.all(np.diff(x) <= 1e-12)  # monotone leftward: a lateral maneuver, not a teleport
    # Lane_ID switches when the centre crosses the lane boundary (half way).
    switch = np.flatnonzero(np.diff(lane))[0] + 1
    assert x[switch] <= lane_centre_m(1.5) < x[switch - 1]
    assert np.all(r.lane[r.vid == slow] == 2)


@pytest.mark.parametrize("blocked", [False, True])
def test_lane_change_starts_at_once_unless_a_vehicle_is_alongside(blocked):
    # A car closing on a slower truck (IDM says brake at ~2.5 m/s^2) sees a free left
    # lane: MOBIL's incentive is ~3 m/s^2, so it starts moving left at its first check.
    # With a car alongside in the left lane, both gaps are negative: it must stay.
    sim = HighwaySimulator(_quiet(minutes=1 / 60))
    y, v, lane, v0 = [100.0, 160.0], [25.0, 20.0], [2, 2], [30.0, 20.0]
    if blocked:
        y, v, lane, v0 = y + [100.5], v + [25.0], lane + [1], v0 + [25.0]
    car = sim.place(y, v, lane, v0=v0, length=4.5, politeness=0.0)[0]
    r = sim.run()
    x = r.x[r.vid == car]
    assert len(x) == 10
    if blocked:
        np.testing.assert_allclose(x, lane_centre_m(2))
    else:
        assert x[0] == lane_centre_m(2) and x[-1] < lane_centre_m(2) - 0.05


# --- a short recording ----------------------------------------------------------------

SHORT = dict(minutes=2.0, seed=3)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    path, summary_path, summary = simulate_to_folder(SimulationConfig(**SHORT), out)
    tracks = read_inputs("ngsim", [path], ReadOptions()).tracks
    return path, summary, tracks


def test_output_is_ngsim_raw_that_the_ngsim_reader_accepts(recording):
    path, summary, tracks = recording
    table = np.loadtxt(path)
    assert table.shape == (summary["rows"], len(NGSIM_RAW_COLUMNS)) == (len(tracks), 18)
    col = {c: table[:, i] for i, c in enumerate(NGSIM_RAW_COLUMNS)}
    assert len(np.unique(col["Vehicle_ID"])) == summary["vehicles"]
    np.testing.assert_allclose(tracks.y, col["Local_Y"] * FT)
    np.testing.assert_allclose(tracks.v, col["v_Vel"] * FT)
    # Lane centres at (lane - 0.5) * 12 ft: lanes follow Local_X away from lane changes.
    settled = np.abs(col["Local_X"] - (col["Lane_ID"] - 0.5) * 12.0) < 2.0
    assert settled.mean() > 0.9
    np.testing.assert_array_equal(np.diff(col["Global_Time"])[np.diff(col["Frame_ID"]) == 1], 100)
    ramp = SimulationConfig().lanes + 1
    assert set(np.unique(col["Lane_ID"]).astype(int)) == set(range(1, ramp + 1))
    # Preceding is the vehicle ahead in the same lane at the same frame.
    key = {(v, f): i for i, (v, f) in enumerate(zip(col["Vehicle_ID"], col["Frame_ID"]))}
    rows = np.flatnonzero(col["Preceding"] > 0)[::97]
    for i in rows:
        j = key[(col["Preceding"][i], col["Frame_ID"][i])]
        assert col["Lane_ID"][j] == col["Lane_ID"][i] and col["Local_Y"][j] > col["Local_Y"][i]
        assert col["Space_Headway"][i] == pytest.approx(
            col["Local_Y"][j] - col["Local_Y"][i], abs=2.0)  # true vs noisy positions


def test_no_overlapping_vehicles_in_a_lane(recording):
    _, _, t = recording
    order = np.lexsort((t.y, t.lane, t.frame))
    frame, lane, y, length = t.frame[order], t.lane[order], t.y[order], t.length[order]
    same = (frame[1:] == frame[:-1]) & (lane[1:] == lane[:-1])
    gaps = (y[1:] - length[1:] - y[:-1])[same]
    assert same.sum() > 10_000
    assert gaps.min() > 0.5  # metres, bumper to bumper, despite ~0.1 m noise


def test_speed_bands_maneuvers_and_counts(recording):
    _, summary, t = recording
    bands = np.histogram(t.v * 3.6, [0, 30, 60, 90, np.inf])[0] / len(t)
    assert np.all(bands > 0.03), bands
    written = np.array(list(summary["speed_band_rows_kmh"].values())) / len(t)
    np.testing.assert_allclose(written, bands, atol=1e-3)  # the file rounds v to 0.01 ft/s
    # Lane changes both ways, seen in the written Lane_ID sequences.
    same_vehicle = t.vehicle[1:] == t.vehicle[:-1]
    step = np.diff(t.lane.astype(int))[same_vehicle]
    assert (step == -1).sum() > 20 and (step == 1).sum() > 20
    # The summary counts completed moves; Lane_ID switches half way through one.
    for name, sign in (("left", -1), ("right", 1)):
        assert abs(summary["lane_changes"][name] - (step == sign).sum()) <= 10 + 0.1 * (step == sign).sum()
    # Congestion at the merge, free flow downstream of it.
    cfg = SimulationConfig(**SHORT)
    merge = (t.lane == cfg.lanes) & (t.y > cfg.ramp_start_m) & (t.y < cfg.ramp_end_m)
    downstream = (t.lane <= cfg.lanes) & (t.y > cfg.ramp_end_m + 100)
    assert np.median(t.v[merge]) * 3.6 < 30 and np.median(t.v[downstream]) * 3.6 > 60
    # Braking and accelerating episodes.
    assert (t.a < -1.5).sum() > 500 and (t.a > 1.0).sum() > 500
    # Samples: frames with 30 frames of history and 50 of future of the same vehicle.
    _, counts = np.unique(t.vehicle, return_counts=True)
    assert summary["full_window_frames"] == np.maximum(counts - 80, 0).sum() > 60_000


def test_prepare_finds_every_maneuver_class_in_a_short_recording(recording, tmp_path):
    # Engineer B2's sample pipeline is the judge of what counts as a sample.
    path, summary, _ = recording
    out = tmp_path / "prepared"
    assert main(["prepare", "--format", "ngsim", "--input", str(path), "--out", str(out),
                 "--three-class-lon", "--no-progress"]) == 0
    splits = json.loads((out / "manifest.json").read_text())["splits"]
    assert sum(s["samples"] for s in splits.values()) == summary["full_window_frames"]
    lat = {k: sum(s["lat"][k] for s in splits.values()) for k in ("keep", "left", "right")}
    lon = {k: sum(s["lon"][k] for s in splits.values()) for k in ("normal", "brake", "accelerate")}
    assert min(lat.values()) > 2000 and min(lon.values()) > 2000, (lat, lon)


def test_velocity_and_acceleration_columns_match_the_positions(tmp_path):
    cfg = SimulationConfig(minutes=0.5, seed=1, noise_ft=0.0)
    col = ngsim_columns(simulate(cfg))
    interior = np.flatnonzero((col["Vehicle_ID"][2:] == col["Vehicle_ID"][:-2]))
    y, v, a = col["Local_Y"], col["v_Vel"], col["v_Acc"]
    # v_Vel is the speed at the frame: the positions' central difference, up to dt/4 times
    # the change of acceleration between the two intervals (ballistic update).
    central_v = (y[interior + 2] - y[interior]) / 0.2
    assert np.percentile(np.abs(central_v - v[interior + 1]), 99) < 0.03  # ft/s, of ~70
    assert np.abs(central_v - v[interior + 1]).max() < 0.025 * 2 * 9.0 / FT
    # v_Acc is exactly the central difference of v_Vel.
    central_a = (v[interior + 2] - v[interior]) / 0.2
    np.testing.assert_allclose(central_a, a[interior + 1], atol=1e-6)


def test_lateral_motion_keeps_a_realistic_heading_even_in_jams():
    r = simulate(SimulationConfig(minutes=1.0, seed=1, wander_ft=0.0))
    order = np.lexsort((r.frame, r.vid))
    vid, x, y = r.vid[order], r.x[order], r.y[order]
    same = vid[1:] == vid[:-1]
    dx, dy = np.abs(np.diff(x))[same], np.diff(y)[same]
    sideways = dx > 1e-3  # m per frame: inside a lane change
    assert sideways.sum() > 1000
    heading = np.degrees(np.arctan2(dx[sideways], dy[sideways]))
    assert np.percentile(heading, 99) < 16.0 and heading.max() < 35.0


def test_position_noise_is_a_few_tenths_of_a_foot_and_temporally_correlated():
    base = dict(minutes=0.5, seed=2)
    noisy, clean = (ngsim_columns(simulate(SimulationConfig(**base, noise_ft=n))) for n in (0.3, 0.0))
    np.testing.assert_array_equal(noisy["v_Vel"], clean["v_Vel"])  # same traffic, noise only
    e = noisy["Local_X"] - clean["Local_X"]
    assert 0.25 < e.std() < 0.35
    same = noisy["Vehicle_ID"][1:] == noisy["Vehicle_ID"][:-1]
    lag1 = np.corrcoef(e[1:][same], e[:-1][same])[0, 1]
    assert lag1 == pytest.approx(np.exp(-0.1 / 0.5), abs=0.05)


def test_same_seed_same_bytes_other_seed_other_traffic(tmp_path):
    paths = [simulate_to_folder(SimulationConfig(minutes=0.3, seed=s, name=f"r{i}"), tmp_path)[0]
             for i, s in enumerate([5, 5, 6])]
    a, b, c = (p.read_bytes() for p in paths)
    assert a == b and a != c


@pytest.mark.parametrize("kw", [dict(lanes=1), dict(ramp=False), dict(lanes=8),
                                dict(inflow_veh_h_lane=0.0, ramp_inflow_veh_h=0.0)])
def test_other_layouts_run_and_write_consistent_files(tmp_path, kw):
    path, _, summary = simulate_to_folder(SimulationConfig(minutes=0.2, **kw), tmp_path)
    lines = path.read_text().splitlines()
    assert len(lines) == summary["rows"] and all(len(x.split()) == 18 for x in lines)
    lanes = {int(x.split()[NGSIM_RAW_COLUMNS.index("Lane_ID")]) for x in lines}
    assert lanes <= set(range(1, kw.get("lanes", 5) + 1 + kw.get("ramp", True)))
    if kw.get("inflow_veh_h_lane", 1) == 0:
        assert summary["rows"] == 0
    else:
        assert summary["vehicles"] > 10


# --- the command ------------------------------------------------------------------------

def test_cli_writes_file_and_summary_and_applies_config(tmp_path, capsys):
    toml = tmp_path / "sim.toml"
    toml.write_text("lanes = 3\nnoise_ft = 0.2\n[drivers]\ntruck_fraction = 0.5\n")
    rc = main(["simulate", "--out", str(tmp_path / "out"), "--minutes", "0.2", "--seed", "4",
               "--config", str(toml), "--set", "ramp_inflow_veh_h=900", "--no-progress"])
    assert rc == 0
    printed = capsys.readouterr().out
    txt = tmp_path / "out" / "trajectories-sim-seed4.txt"
    assert f"wrote {txt}" in printed
    summary = json.loads(txt.with_suffix(".summary.json").read_text())
    assert summary["config"]["lanes"] == 3 and summary["config"]["ramp_inflow_veh_h"] == 900
    assert summary["config"]["drivers"]["truck_fraction"] == 0.5
    assert summary["rows"] == len(txt.read_text().splitlines())
    lanes = np.loadtxt(txt)[:, NGSIM_RAW_COLUMNS.index("Lane_ID")]
    assert lanes.max() == 4  # three lanes plus the ramp


@pytest.mark.parametrize("flag", [["--lanes", "0"], ["--minutes", "-1"],
                                  ["--set", "ramp_end_m=10"], ["--set", "no_such_key=1"]])
def test_cli_rejects_bad_settings_with_one_line(tmp_path, capsys, flag):
    assert main(["simulate", "--out", str(tmp_path), "--no-progress", *flag]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("hltp: error:") and "\n" not in err
    assert not list(Path(tmp_path).iterdir())


def test_config_errors_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="lane_change_s"):
        SimulationConfig(lane_change_s=(5.0, 3.0))
    with pytest.raises(UserError, match="name"):
        SimulationConfig(name="../escape")
    with pytest.raises(UserError, match="ramp_entry_speed_kmh must be > 0"):
        SimulationConfig(ramp_entry_speed_kmh=-10.0)   # used to write negative v_Vel rows
    with pytest.raises(UserError, match="first_frame and start_time_ms must be >= 0"):
        SimulationConfig(first_frame=-100)
    file = tmp_path / "a_file"
    file.write_text("x")
    with pytest.raises(UserError, match="not a folder"):
        simulate_to_folder(SimulationConfig(minutes=0.1), file)


@pytest.mark.parametrize("setting, message", [
    ("drivers.car_time_gap_s=2,1", r"drivers\.car_time_gap_s must be \(low, high\) with 0 < low <= high"),
    ("drivers.jam_gap_m=-5,-4", r"drivers\.jam_gap_m must be \(low, high\) with 0 < low"),
    ("drivers.comfortable_decel=0,0", r"drivers\.comfortable_decel"),
    ("drivers.car_max_acc=-1,0", r"drivers\.car_max_acc"),
    ("drivers.politeness=-1,0.5", r"drivers\.politeness must be \(low, high\) with 0 <= low"),
    ("drivers.car_speed_kmh=-50,1", r"drivers\.car_speed_kmh must be \(mean, std\)"),
])
def test_driver_population_errors_are_one_line_user_errors(tmp_path, capsys, setting, message):
    # These used to raise numpy's ValueError / IndexError, or simulate nonsense (b = 0: NaN).
    assert main(["simulate", "--out", str(tmp_path / "sim"), "--minutes", "0.1", "--no-progress",
                 "--set", setting]) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(message, err) and "\n" not in err and "Traceback" not in err


# --- the lane view (leaders, gaps, lane changers in two lanes) -------------------------

def _fleet(y, lane, lane_from, lc_time, lc_dur, length):
    from hltp.data.simulate.lanes import Fleet

    n = len(y)
    ones = np.ones(n)
    return Fleet(vid=np.arange(1, n + 1), y=np.asarray(y, float), v=np.full(n, 20.0),
                 lane=np.asarray(lane), lane_from=np.asarray(lane_from),
                 lc_time=np.asarray(lc_time, float), lc_dur=np.asarray(lc_dur, float),
                 cooldown=np.zeros(n), wander=np.zeros(n), acc_error=np.zeros(n), noise=np.zeros((n, 2)),
                 drift=np.zeros((n, 2)), v_cap=np.full(n, np.inf),
                 v0=30 * ones, T=1.5 * ones, a_max=ones, b=2 * ones, s0=2 * ones,
                 politeness=np.zeros(n), length=np.asarray(length, float))


def test_lane_view_leaders_gaps_and_a_lane_changer_seen_in_both_lanes():
    from hltp.data.simulate.lanes import lane_view

    # 0: lane 1 at 0 m; 1: lane 1 at 50 m; 2: moving 2 -> 1 at 20 m, 1 s into a 4 s change
    # (first half: also in lane 2); 3: lane 2 at 80 m. Lengths 4, 5, 6, 7 m; ramp end in lane 3.
    f = _fleet([0.0, 50.0, 20.0, 80.0], [1, 1, 1, 2], [0, 0, 2, 0], [0, 0, 1.0, 0],
               [0, 0, 4.0, 0], [4.0, 5.0, 6.0, 7.0])
    view = lane_view(f, obstacle_lane=3, obstacle_y=300.0)
    main = view.rank[:4]                       # the main entry of each vehicle
    assert view.lead[main].tolist() == [2, -1, 1, -1]
    np.testing.assert_allclose(view.gap[main], [20 - 6 - 0, np.inf, 50 - 5 - 20, np.inf])
    # The changer's shadow entry in lane 2 follows vehicle 3: gap 80 - 7 - 20.
    (shadow,) = np.flatnonzero((view.veh == 2) & (view.lane == 2))
    assert view.lead[shadow] == 3 and view.gap[shadow] == pytest.approx(53.0)
    # A vehicle's acceleration comes from IDM behind its leader; none behind nobody but the free road.
    expected = idm_acceleration(20.0, 14.0, 0.0, **{**IDM, "T": 1.5})
    assert view.acc[main[0]] == pytest.approx(expected)
    assert view.acc[main[1]] == pytest.approx(idm_acceleration(20.0, np.inf, 0.0, **IDM))
    # The obstacle (index n = 4) sits alone in lane 3 and is never anyone's leader.
    assert view.lane[view.veh == 4].tolist() == [3] and 4 not in view.lead
    assert np.all(np.diff(view.key) > 0)       # sorted by (lane, position)


def test_tracking_drift_is_smooth_longitudinal_and_leaves_the_traffic_alone():
    base = dict(minutes=1.0, seed=2, noise_ft=0.0)
    drift, clean = (ngsim_columns(simulate(SimulationConfig(**base, track_drift_ft=d, track_drift_tau_s=1.0)))
                    for d in (2.0, 0.0))
    np.testing.assert_array_equal(drift["v_Vel"], clean["v_Vel"])  # same traffic: its own random stream
    np.testing.assert_array_equal(drift["Local_X"], clean["Local_X"])  # along the road only
    e = drift["Local_Y"] - clean["Local_Y"]  # ft
    assert 1.7 < e.std() < 2.3
    same = (drift["Vehicle_ID"][2:] == drift["Vehicle_ID"][:-2])
    second = (e[2:] - 2 * e[1:-1] + e[:-2])[same]  # what the 10 Hz acceleration sees
    white = e.std() * np.sqrt(6)                   # the same for white noise of that std
    assert second.std() < 0.05 * white


def test_a_driver_past_the_end_of_the_acceleration_lane_does_not_crash_the_lane_change_check():
    # The end of the acceleration lane is a standing obstacle, vehicle index n of the lane
    # view; a ramp driver past it (its acceleration error overshot) once made that obstacle
    # its own 'old follower', an IndexError. Now it merges like any other ramp driver.
    cfg = _quiet(minutes=0.5, ramp=True, ramp_inflow_veh_h=0.0, acc_noise_mps2=0.5)
    sim = HighwaySimulator(cfg)
    car = sim.place([cfg.ramp_end_m + 5.0], [10.0], [cfg.lanes + 1], v0=15.0)[0]
    r = sim.run()
    assert r.lane[r.vid == car][-1] == cfg.lanes


def test_a_downstream_bottleneck_caps_the_desired_speed_only_inside_it():
    cfg = _quiet(minutes=1.0, lanes=1, road_length_m=800.0, bottleneck_speed_kmh=36.0, bottleneck_length_m=200.0)
    sim = HighwaySimulator(cfg)
    car = sim.place([300.0], [25.0], [1], v0=25.0)[0]
    r = sim.run()
    y, v = r.y[r.vid == car], r.v[r.vid == car]
    assert v[y < 500].max() == pytest.approx(25.0, abs=0.1)   # free road before it
    assert v[y > 700].max() < 10.5                            # slowed to about 10 m/s inside
