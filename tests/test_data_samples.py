"""Sample rule, maneuver labels, neighbour grid and splits on hand-built scenes."""

from __future__ import annotations

import numpy as np
import pytest

from hltp.data.grid import neighbour_grid
from hltp.data.maneuvers import ManeuverConfig, lateral_labels, longitudinal_labels
from hltp.data.prepare import PrepareConfig, write_prepared
from hltp.data.samples import SampleConfig, lookup_rows, sample_rows, segment_bounds
from hltp.data.schema import FT, Tracks
from hltp.data.splits import SplitConfig, assign_splits, parse_splits
from hltp.errors import UserError


def make_tracks(vehicles: list[dict]) -> Tracks:
    """Tracks from ``{"id", "frames", "x", "y", "lane"[, "v", "a", "rec"]}`` dicts."""
    cols: dict[str, list] = {k: [] for k in ("recording", "vehicle", "frame", "x", "y", "v", "a",
                                             "lane", "length", "width", "v_class")}
    for veh in vehicles:
        frames = np.asarray(veh["frames"], np.int64)
        n = len(frames)
        y = np.broadcast_to(np.asarray(veh["y"], float), (n,))
        v = veh.get("v")
        if v is None:
            v = np.gradient(y, 0.1) if n > 1 else np.zeros(n)
        cols["recording"].append(np.full(n, veh.get("rec", 0)))
        cols["vehicle"].append(np.full(n, veh["id"]))
        cols["frame"].append(frames)
        cols["x"].append(np.broadcast_to(np.asarray(veh["x"], float), (n,)))
        cols["y"].append(y)
        cols["v"].append(np.broadcast_to(np.asarray(v, float), (n,)))
        cols["a"].append(np.broadcast_to(np.asarray(veh.get("a", np.nan), float), (n,)))
        cols["lane"].append(np.broadcast_to(np.asarray(veh["lane"]), (n,)))
        for k in ("length", "width"):
            cols[k].append(np.full(n, np.nan))
        cols["v_class"].append(np.full(n, -1))
    n_rec = max(v.get("rec", 0) for v in vehicles) + 1
    return Tracks(**{k: np.concatenate(v) for k, v in cols.items()},
                  recordings=[f"rec{i}" for i in range(n_rec)]).sort()


def _rows_by_frame(t: Tracks, vehicle: int) -> dict[int, int]:
    return {int(t.frame[r]): r for r in np.flatnonzero(t.vehicle == vehicle)}


def test_sample_rows_need_3s_history_and_5s_future():
    t = make_tracks([{"id": 1, "frames": np.arange(10, 110), "x": 0.0, "y": np.arange(100.0), "lane": 1},
                     {"id": 2, "frames": np.arange(0, 79), "x": 0.0, "y": 0.0, "lane": 1}])
    start, end = segment_bounds(t.recording, t.vehicle, t.frame)
    rows, avail = sample_rows(start, end, SampleConfig())
    assert t.frame[rows].tolist() == list(range(40, 60))      # 30 back from 10, 50 before 109
    assert (t.vehicle[rows] == 1).all() and (avail == 25).all()
    rows_p, avail_p = sample_rows(start, end, SampleConfig(require_full_future=False))
    # Partial futures: every frame >= 30 frames in with at least the t+0.2 s point.
    assert len(rows_p) == (107 - 40 + 1) + (76 - 30 + 1)
    by_frame = dict(zip(zip(t.vehicle[rows_p].tolist(), t.frame[rows_p].tolist()), avail_p.tolist()))
    assert (1, 108) not in by_frame and avail_p.min() == 1
    assert by_frame[(1, 107)] == 1 and by_frame[(1, 60)] == 24 and by_frame[(2, 30)] == 24


def test_a_gap_in_frames_starts_a_new_segment():
    frames = np.r_[np.arange(0, 90), np.arange(95, 200)]
    t = make_tracks([{"id": 7, "frames": frames, "x": 0.0, "y": frames * 1.0, "lane": 2}])
    start, end = segment_bounds(t.recording, t.vehicle, t.frame)
    rows, _ = sample_rows(start, end, SampleConfig())
    got = t.frame[rows]
    assert got.min() == 30 and got.max() == 199 - 50
    assert not ((got > 89 - 50) & (got < 95 + 30)).any()      # no window spans the gap


def test_lane_change_left_at_known_frame():
    # Lane 3 until frame 99, lane 2 from frame 100: CS-LSTM calls frames 60..139 "left".
    frames = np.arange(0, 250)
    t = make_tracks([{"id": 1, "frames": frames, "x": 0.0, "y": frames * 2.0,
                      "lane": np.where(frames < 100, 3, 2)}])
    start, end = segment_bounds(t.recording, t.vehicle, t.frame)
    rows = np.arange(len(t))
    lat = lateral_labels(t.lane, rows, start, end, ManeuverConfig())
    assert np.flatnonzero(lat == 1).tolist() == list(range(60, 140))
    assert (lat[(frames < 60) | (frames >= 140)] == 0).all()
    right = lateral_labels(6 - t.lane, rows, start, end, ManeuverConfig())   # mirrored: right
    assert np.flatnonzero(right == 2).tolist() == list(range(60, 140))


def test_unknown_lane_gives_keep():
    frames = np.arange(0, 120)
    t = make_tracks([{"id": 1, "frames": frames, "x": 0.0, "y": 0.0, "lane": np.where(frames < 60, -1, 2)}])
    start, end = segment_bounds(t.recording, t.vehicle, t.frame)
    assert (lateral_labels(t.lane, np.arange(120), start, end, ManeuverConfig()) == 0).all()


def test_braking_vehicle():
    # 20 m/s until frame 100, then 10 m/s. Closed form of CS-LSTM's ratio:
    # r in (50, 100]: v_fut/v_hist = (150 - r) / 100; r in (100, 130): 30 / (160 - r).
    # Brake (< 0.8) exactly for r = 71..122.
    frames = np.arange(0, 300)
    y = np.where(frames <= 100, 2.0 * frames, 200.0 + (frames - 100) * 1.0)
    t = make_tracks([{"id": 3, "frames": frames, "x": 0.0, "y": y, "lane": 1}])
    start, end = segment_bounds(t.recording, t.vehicle, t.frame)
    lon = longitudinal_labels(t.y, np.arange(30, 250), start, end, ManeuverConfig())
    assert (np.flatnonzero(lon == 1) + 30).tolist() == list(range(71, 123))
    assert set(lon.tolist()) == {0, 1}


def test_accelerating_vehicle_three_class():
    # 10 m/s then 20 m/s from frame 100: ratio (50 + r) / 50 for r in (50, 100] -> > 1.25 from r = 63.
    frames = np.arange(0, 300)
    y = np.where(frames <= 100, 1.0 * frames, 100.0 + (frames - 100) * 2.0)
    t = make_tracks([{"id": 3, "frames": frames, "x": 0.0, "y": y, "lane": 1}])
    start, end = segment_bounds(t.recording, t.vehicle, t.frame)
    rows = np.arange(30, 100)
    two = longitudinal_labels(t.y, rows, start, end, ManeuverConfig())
    three = longitudinal_labels(t.y, rows, start, end, ManeuverConfig(three_class_lon=True))
    assert (two == 0).all()
    assert (np.flatnonzero(three == 2) + 30).tolist() == list(range(63, 100))


def test_stopped_history_follows_matlab_division():
    frames = np.arange(0, 120)
    y = np.where(frames < 60, 0.0, (frames - 60) * 1.0)       # stopped, then moving
    t = make_tracks([{"id": 1, "frames": frames, "x": 0.0, "y": y, "lane": 1}])
    start, end = segment_bounds(t.recording, t.vehicle, t.frame)
    row = np.array([59])                                     # v_hist = 0, v_fut > 0: +inf
    assert longitudinal_labels(t.y, row, start, end, ManeuverConfig()).tolist() == [0]
    assert longitudinal_labels(t.y, row, start, end, ManeuverConfig(three_class_lon=True)).tolist() == [2]


def _grid_scene(offsets_ft: list[tuple[int, float]], target_lane: int = 2) -> tuple[Tracks, int]:
    """Target (id 1) at y = 100 m in ``target_lane``; vehicle k+2 at (lane delta, dy ft)."""
    vehicles = [{"id": 1, "frames": [5], "x": 0.0, "y": 100.0, "lane": target_lane}]
    for k, (dlane, dy) in enumerate(offsets_ft):
        vehicles.append({"id": k + 2, "frames": [5], "x": 0.0, "y": 100.0 + dy * FT,
                         "lane": target_lane + dlane})
    t = make_tracks(vehicles)
    return t, int(np.flatnonzero(t.vehicle == 1)[0])


def test_grid_cells_at_known_offsets():
    # (lane delta, dy in ft) -> cell lane*13 + round((dy + 90) / 15)
    cases = {(-1, -89.0): 0, (-1, 0.0): 6, (0, 14.0): 20, (0, -30.0): 17, (1, 60.0): 36,
             (1, 89.9): 38, (0, -8.0): 18, (1, -7.0): 32}
    t, target = _grid_scene(list(cases))
    grid = neighbour_grid(t.recording, t.frame, t.lane, t.y, np.array([target]))[0]
    got = {int(t.vehicle[grid[c]]): c for c in np.flatnonzero(grid >= 0)}
    want = {k + 2: cell for k, cell in enumerate(cases.values())}
    assert got == want
    assert grid[19] == -1                                    # the target's own cell


def test_grid_range_is_strict_and_lanes_beyond_are_ignored():
    t, target = _grid_scene([(0, 90.0), (0, -90.0), (-1, 91.0), (2, 0.0), (-2, 10.0)])
    grid = neighbour_grid(t.recording, t.frame, t.lane, t.y, np.array([target]))[0]
    assert (grid == -1).all()


def test_grid_cell_collision_highest_vehicle_id_wins():
    t, target = _grid_scene([(0, 31.0), (0, 29.0), (0, 33.0)])   # all round to row 8
    grid = neighbour_grid(t.recording, t.frame, t.lane, t.y, np.array([target]))[0]
    assert np.flatnonzero(grid >= 0).tolist() == [21] and t.vehicle[grid[21]] == 4


def test_grid_ignores_other_frames_recordings_and_unknown_lanes():
    t = make_tracks([
        {"id": 1, "frames": [5], "x": 0.0, "y": 100.0, "lane": 2},
        {"id": 2, "frames": [6], "x": 0.0, "y": 100.0 + 15 * FT, "lane": 2},        # other frame
        {"id": 3, "frames": [5], "x": 0.0, "y": 100.0 + 15 * FT, "lane": 2, "rec": 1},  # other rec
        {"id": 4, "frames": [5], "x": 0.0, "y": 100.0 + 30 * FT, "lane": -1},       # unknown lane
    ])
    target = int(np.flatnonzero(t.vehicle == 1)[0])
    assert (neighbour_grid(t.recording, t.frame, t.lane, t.y, np.array([target])) == -1).all()


def test_unknown_lane_is_never_the_left_lane_of_lane_zero():
    # Lane 0 is a known lane; its left neighbour lane would be -1, the "unknown" code.
    t = make_tracks([
        {"id": 1, "frames": [5], "x": 0.0, "y": 100.0, "lane": 0},
        {"id": 2, "frames": [5], "x": 0.0, "y": 100.0 + 15 * FT, "lane": -1},       # unknown lane
        {"id": 3, "frames": [5], "x": 0.0, "y": 100.0 + 30 * FT, "lane": 1},        # right lane
    ])
    target = int(np.flatnonzero(t.vehicle == 1)[0])
    grid = neighbour_grid(t.recording, t.frame, t.lane, t.y, np.array([target]))[0]
    assert {int(c): int(t.vehicle[grid[c]]) for c in np.flatnonzero(grid >= 0)} == {2 * 13 + 8: 3}


def test_grid_many_samples_dense_lane_matches_loop():
    rng = np.random.default_rng(3)
    n = 400
    t = make_tracks([{"id": i + 1, "frames": [int(rng.integers(0, 4))], "x": 0.0,
                      "y": float(rng.uniform(0, 150)), "lane": int(rng.integers(1, 5))} for i in range(n)])
    grid = neighbour_grid(t.recording, t.frame, t.lane, t.y, np.arange(n))
    for s in range(n):
        want = np.full(39, -1)
        for o in range(n):
            dy, dl = t.y[o] - t.y[s], int(t.lane[o]) - int(t.lane[s])
            if o != s and t.frame[o] == t.frame[s] and abs(dl) <= 1 and abs(dy) < 90 * FT:
                cell = (dl + 1) * 13 + int(np.floor((dy + 90 * FT) / (15 * FT) + 0.5))
                want[cell] = max(want[cell], o)
        np.testing.assert_array_equal(grid[s], want)


def train_split(t: Tracks, cfg: PrepareConfig, folder) -> tuple[np.ndarray, np.ndarray]:
    """``(target rows, (S, 39) neighbour rows)`` of the train split as ``hltp prepare`` writes them."""
    folder.mkdir()
    write_prepared(t, None, cfg, folder)
    return np.load(folder / "train" / "target.npy"), np.load(folder / "train" / "nbrs.npy")


def test_neighbour_without_full_history_or_in_other_split_is_empty(tmp_path):
    frames = np.arange(0, 150)
    vehicles = [
        {"id": 1, "frames": frames, "x": 0.0, "y": frames * 2.0, "lane": 2},
        {"id": 2, "frames": frames, "x": 0.0, "y": frames * 2.0 + 20 * FT, "lane": 2},
        {"id": 3, "frames": np.arange(20, 150), "x": 0.0, "y": np.arange(20, 150) * 2.0 - 20 * FT, "lane": 2},
        {"id": 10, "frames": frames, "x": 0.0, "y": frames * 2.0 + 45 * FT, "lane": 3},
    ]
    t = make_tracks(vehicles)
    cfg = PrepareConfig(splits=SplitConfig(percent=(70, 10, 20)))  # ids 1..7 train, 10 test
    target, nbrs = train_split(t, cfg, tmp_path / "same")
    first = np.flatnonzero((t.vehicle[target] == 1) & (t.frame[target] == 30))[0]
    cells = {c: int(t.vehicle[nbrs[first, c]]) for c in np.flatnonzero(nbrs[first] >= 0)}
    # id 2 ahead (row 7), id 3 (starts at frame 20: no 3 s history at 30) empty, id 10 other split.
    assert cells == {13 + 7: 2}
    later = np.flatnonzero((t.vehicle[target] == 1) & (t.frame[target] == 50))[0]
    assert {int(t.vehicle[nbrs[later, c]]) for c in np.flatnonzero(nbrs[later] >= 0)} == {2, 3}
    mixed_target, mixed = train_split(t, PrepareConfig(splits=SplitConfig(neighbours_same_split=False)),
                                      tmp_path / "mixed")
    np.testing.assert_array_equal(mixed_target, target)
    assert int(t.vehicle[mixed[first, 26 + 9]]) == 10


def test_splits_by_vehicle_are_disjoint_and_follow_ids():
    rng = np.random.default_rng(0)
    rec = rng.integers(0, 3, 5000).astype(np.int32)
    veh = rng.integers(1, 300, 5000)
    for cfg in (SplitConfig(), SplitConfig(order="random", seed=4), SplitConfig(percent=(50, 0, 50))):
        split = assign_splits(rec, veh, cfg)
        for r in range(3):
            sel = rec == r
            pairs = set(zip(veh[sel].tolist(), split[sel].tolist()))
            assert len(pairs) == len(set(veh[sel].tolist()))       # one split per vehicle
    split = assign_splits(rec, veh, SplitConfig(rule="max-id"))  # CS-LSTM: percent of the highest id
    for r in range(3):
        m = int(veh[rec == r].max())
        cut1, cut2 = np.floor(0.7 * m + 0.5), np.floor(0.8 * m + 0.5)
        sel = rec == r
        want = np.where(veh[sel] <= cut1, 0, np.where(veh[sel] <= cut2, 1, 2))
        np.testing.assert_array_equal(split[sel], want)
    split = assign_splits(rec, veh, SplitConfig())  # default: share of the vehicles, in id order
    for r in range(3):
        sel = rec == r
        ids = np.unique(veh[sel])
        rank = np.searchsorted(ids, veh[sel])
        n1, n2 = np.floor(0.7 * len(ids) + 0.5), np.floor(0.8 * len(ids) + 0.5)
        np.testing.assert_array_equal(split[sel], np.where(rank < n1, 0, np.where(rank < n2, 1, 2)))
    assert (assign_splits(rec, veh, SplitConfig(percent=(0, 0, 100))) == 2).all()
    assert (assign_splits(rec, veh, SplitConfig(percent=(100, 0, 0))) == 0).all()
    a = assign_splits(rec, veh, SplitConfig(order="random", seed=4))
    np.testing.assert_array_equal(a, assign_splits(rec, veh, SplitConfig(order="random", seed=4)))
    assert not np.array_equal(a, assign_splits(rec, veh, SplitConfig(order="random", seed=5)))


@pytest.mark.parametrize("text", ["70,10", "70,20,20", "a,b,c", "-10,10,100"])
def test_bad_splits_are_user_errors(text):
    with pytest.raises(UserError):
        parse_splits(text)


def test_lookup_rows():
    t = make_tracks([{"id": 5, "frames": np.arange(3, 8), "x": 0.0, "y": 0.0, "lane": 1},
                     {"id": 9, "frames": np.arange(0, 4), "x": 0.0, "y": 0.0, "lane": 1, "rec": 1}])
    rows = lookup_rows(t.recording, t.vehicle, t.frame, np.array([0, 0, 1, 1, 0]),
                       np.array([5, 5, 9, 5, 77]), np.array([3, 7, 2, 3, 3]))
    assert rows.tolist() == [0, 4, 7, -1, -1]
    # Ids 2**40 apart and frames 2**30 apart do not fit one int64 key: a user error.
    with pytest.raises(UserError, match=r"range too large .* vehicle ids 0\.\.1099511627776"):
        lookup_rows(np.zeros(2, np.int32), np.array([0, 2**40]), np.array([0, 2**30]),
                    np.zeros(1, np.int32), np.zeros(1, np.int64), np.zeros(1, np.int64))
