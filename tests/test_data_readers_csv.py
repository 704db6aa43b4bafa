"""Generic CSV/Parquet reader: column mapping, units, time grid, lanes, recordings."""

import numpy as np
import pandas as pd
import pytest

from hltp.data.readers.csv import parse_columns
from hltp.data.readers.options import ReadOptions
from hltp.data.readers.formats import read_inputs
from hltp.data.schema import FT
from hltp.errors import UserError

EXCERPT_COLUMNS = "id=Vehicle_ID,time=Global_Time,x=local_x(m),y=local_y(m)"


@pytest.fixture(scope="module")
def excerpt(shared_data):
    """The US-101 excerpt folder read once with the documented mapping."""
    opts = ReadOptions(columns=EXCERPT_COLUMNS, units="m", time_unit="ms")
    return read_inputs("csv", [shared_data / "ngsim-us101-excerpt" / "vehicles"], opts)


def _write(path, n_vehicles=2, n=30, dt_s=0.1, t0=5.0, **extra):
    rows = []
    for k in range(1, n_vehicles + 1):
        t = t0 + dt_s * np.arange(n)
        rows.append(pd.DataFrame({"car": k, "t": t, "lat": 3.5 * k - 1.0,
                                  "lon": 10.0 * k + 20.0 * (t - t0), **extra}))
    df = pd.concat(rows, ignore_index=True)
    if path.suffix == ".parquet":
        df.to_parquet(path)
    else:
        df.to_csv(path, index=False)
    return df


def test_parse_columns_rejects_bad_specs():
    assert parse_columns("id=a,frame=f,x=b,y=c") == {"id": "a", "frame": "f", "x": "b", "y": "c"}
    for bad in ("id=a,x=b,y=c", "id=a,time=t,x=b", "id=a,time=t,x=b,y=c,speed=v", "id,time=t"):
        with pytest.raises(UserError, match="--columns"):
            parse_columns(bad)


def test_seconds_metres_lane_width(tmp_path):
    _write(tmp_path / "a.csv")
    opts = ReadOptions(columns="id=car,time=t,x=lat,y=lon", lane_width=3.5)
    t = read_inputs("csv", [tmp_path / "a.csv"], opts).tracks
    assert len(t) == 60 and t.recordings == ["a"]
    assert t.frame[:2].tolist() == [50, 51]  # 5.0 s / 0.1 s
    assert t.lane[t.vehicle == 1][0] == 1 and t.lane[t.vehicle == 2][0] == 2  # floor(x/3.5)+1
    np.testing.assert_allclose(t.v, 20.0)  # speed from positions
    assert np.isnan(t.a).all() and (t.v_class == -1).all()


def test_lane_width_left_of_the_road_edge_is_an_unknown_lane(tmp_path):
    # floor(x / W) + 1 is 0 or below for x < 0: off the road as the rule defines it.
    path = tmp_path / "u.csv"
    path.write_text("id,t,x,y\n" + "".join(f"{v},{k / 10},{x},{k}\n" for v, x in
                                           ((1, -0.5), (2, -9.0), (3, 5.0)) for k in range(3)))
    res = read_inputs("csv", [path], ReadOptions(columns="id=id,time=t,x=x,y=y", lane_width=3.5))
    t = res.tracks
    assert [int(t.lane[t.vehicle == v][0]) for v in (1, 2, 3)] == [-1, -1, 2]
    assert any("6 rows left of the road edge" in n for n in res.report.notes)


def test_feet_milliseconds_parquet(tmp_path):
    df = _write(tmp_path / "a.parquet", t0=1000.0)
    df.to_parquet(tmp_path / "a.parquet")
    opts = ReadOptions(columns="id=car,time=t,x=lat,y=lon", units="ft", time_unit="ms")
    with pytest.raises(UserError, match="off the 10 Hz grid"):  # 1000.1 ms is not on 100 ms
        read_inputs("csv", [tmp_path / "a.parquet"], opts)
    df["t"] = df["t"] * 1000  # now ms: 1000 s ... in steps of 100 ms
    df.to_parquet(tmp_path / "a.parquet")
    t = read_inputs("csv", [tmp_path / "a.parquet"], opts).tracks
    assert t.frame[0] == 10000
    np.testing.assert_allclose(t.y[t.vehicle == 1][:2], [10 * FT, 12 * FT])
    np.testing.assert_allclose(t.v, 20 * FT)


def test_off_grid_times_resampled_on_request(tmp_path):
    _write(tmp_path / "a.csv", n=26, dt_s=0.04, t0=0.0)  # 25 Hz
    opts = ReadOptions(columns="id=car,time=t,x=lat,y=lon", resample=True)
    res = read_inputs("csv", [tmp_path / "a.csv"], opts)
    t = res.tracks
    assert t.frame[t.vehicle == 1].tolist() == list(range(11))  # 0 .. 1.0 s
    np.testing.assert_allclose(t.y[t.vehicle == 1], 10 + 2.0 * np.arange(11), atol=1e-9)
    assert any("resampled" in n for n in res.report.notes)


def test_resampling_counts_rows_without_time_and_keeps_gaps_open(tmp_path):
    df = _write(tmp_path / "a.csv", n_vehicles=1, n=51, dt_s=0.04, t0=0.0)  # 0 .. 2 s at 25 Hz
    df = df[(df["t"] < 0.5) | (df["t"] > 1.5)].copy()  # a 1 s hole
    df.loc[0, "t"] = np.nan
    df.to_csv(tmp_path / "a.csv", index=False)
    opts = ReadOptions(columns="id=car,time=t,x=lat,y=lon", resample=True)
    res = read_inputs("csv", [tmp_path / "a.csv"], opts)
    assert res.report.rejected[str(tmp_path / "a.csv")] == {"non-finite time": 1}
    frames = res.tracks.frame.tolist()
    assert frames == [1, 2, 3, 4, 16, 17, 18, 19, 20]  # 0.04 .. 0.48 s, then 1.52 .. 2.0 s


def test_frame_and_time_split_periods(tmp_path):
    """With frame= mapped, period start = time - frame * 0.1 s tells recordings apart."""
    a = _write(tmp_path / "a.csv", t0=0.0)
    a["f"] = np.round(a["t"] / 0.1).astype(int)
    b = a.copy()
    b["t"] += 900.0  # same ids and frames, the next 15-minute period
    pd.concat([a, b]).to_csv(tmp_path / "ab.csv", index=False)
    opts = ReadOptions(columns="id=car,time=t,frame=f,x=lat,y=lon")
    t = read_inputs("csv", [tmp_path / "ab.csv"], opts).tracks
    assert len(t.recordings) == 2 and np.bincount(t.recording).tolist() == [60, 60]
    opts = ReadOptions(columns="id=car,time=t,x=lat,y=lon")
    with pytest.raises(UserError, match="reappears after more than 60 s"):
        read_inputs("csv", [tmp_path / "ab.csv"], opts)


def test_text_ids_numbered_and_fractional_frames_rejected(tmp_path):
    df = _write(tmp_path / "a.csv", n=5)
    df["car"] = df["car"].map({1: "truck-b", 2: "car-a"})
    df.loc[2, "car"] = None
    df.to_csv(tmp_path / "a.csv", index=False)
    res = read_inputs("csv", [tmp_path / "a.csv"], ReadOptions(columns="id=car,time=t,x=lat,y=lon"))
    t = res.tracks
    assert np.bincount(t.vehicle).tolist() == [0, 5, 4]  # car-a -> 1, truck-b -> 2 (one id empty)
    np.testing.assert_allclose(t.y[t.vehicle == 1][0], 20.0)  # car-a was vehicle 2: lon 20 m
    assert res.report.rejected[str(tmp_path / "a.csv")] == {"non-finite vehicle": 1}
    assert any("numbered 1..2" in n for n in res.report.notes)
    df = _write(tmp_path / "b.csv", n=5)
    df["f"] = np.arange(10) + 0.5
    df.to_csv(tmp_path / "b.csv", index=False)
    with pytest.raises(UserError, match=r"b\.csv: line 2: frame 0\.5 is not a whole number"):
        read_inputs("csv", [tmp_path / "b.csv"], ReadOptions(columns="id=car,frame=f,x=lat,y=lon"))


def test_missing_mapped_column_names_file_and_columns(tmp_path):
    _write(tmp_path / "a.csv")
    opts = ReadOptions(columns="id=car,time=time,x=lat,y=lon")
    with pytest.raises(UserError, match=r"a\.csv: line 1: column\(s\) time \(for time=\) not f"):
        read_inputs("csv", [tmp_path / "a.csv"], opts)


def test_real_us101_excerpt_folder(excerpt):
    res = excerpt
    t = res.tracks
    assert len(res.report.rows_read) == 276
    assert res.report.total_read == 146552 and len(t) == 146552
    assert res.report.total_rejected == 0
    assert t.recordings == ["vehicles"] and len(np.unique(t.vehicle)) == 276
    v = t.vehicle == 1002
    assert t.frame[v][0] == 1118847225200 // 100
    assert (np.diff(t.frame[v]) == 1).all()
    np.testing.assert_allclose(t.x[v][:2], [15.387618, 15.38145])
    np.testing.assert_allclose(t.y[v][:2], [12.4035396, 13.6371396])
    np.testing.assert_allclose(t.v[v][1], np.hypot(15.38145 - 15.387618, 1.2336) / 0.1)
    assert (t.lane == -1).all()


def test_real_us101_sample_in_feet(shared_data):
    path = shared_data / "ngsim-us101-sample" / "ngsim_sample.csv"
    opts = ReadOptions(columns="id=Vehicle_ID,time=Global_Time,x=Local_X,y=Local_Y,v=Velocity",
                       units="ft", time_unit="ms")
    t = read_inputs("csv", [path], opts).tracks
    assert len(t) == 29800 and len(np.unique(t.vehicle)) == 200
    v = np.flatnonzero(t.vehicle == 2522)[0]
    np.testing.assert_allclose([t.x[v], t.y[v], t.v[v]], [50.846 * FT, 45.664 * FT, 40.0 * FT])


def test_real_us101_excerpt_constant_velocity_figures(excerpt):
    """Units and frames are right: CV from the read tracks gives the README's figures.

    Samples: every frame with 3 s of history and 5 s of future of the same
    vehicle; velocity from the positions at t and t - 0.2 s; squared
    Euclidean error pooled over samples per horizon (1..5 s).
    """
    t = excerpt.tracks
    i = np.arange(30, len(t) - 50)
    same = (t.vehicle[i - 30] == t.vehicle[i]) & (t.vehicle[i + 50] == t.vehicle[i])
    s = i[same & (t.frame[i + 50] - t.frame[i - 30] == 80)]
    assert len(s) == 124_472
    pos = np.stack([t.x, t.y], axis=1)                      # (N, 2) metres
    vel = (pos[s] - pos[s - 2]) / 0.2                       # (S, 2) m/s
    rmse = [np.sqrt(((pos[s + 10 * k] - pos[s] - vel * k) ** 2).sum(1).mean()) for k in range(1, 6)]
    np.testing.assert_allclose(rmse, [0.750, 1.887, 3.398, 5.283, 7.501], atol=6e-4)


def test_real_us101_excerpt_periods_from_frame_ids(shared_data):
    """Mapping frame= too: period start = Global_Time - 0.1 s * Frame_ID gives 3 recordings."""
    folder = shared_data / "ngsim-us101-excerpt" / "vehicles"
    opts = ReadOptions(columns=EXCERPT_COLUMNS + ",frame=Frame_ID", units="m", time_unit="ms")
    t = read_inputs("csv", [folder], opts).tracks
    assert len(t) == 146552 and len(t.recordings) == 3
    v = np.flatnonzero(t.vehicle == 1002)[0]
    assert t.frame[v] == 2463 and t.recordings[t.recording[v]] == "vehicles@1118846979s"


def test_milliseconds_read_as_seconds_get_the_time_unit_hint(tmp_path):
    df = _write(tmp_path / "a.csv")
    df["t"] = (df["t"] * 1000).round()  # a time column in ms, read without --time-unit ms
    df.to_csv(tmp_path / "a.csv", index=False)
    with pytest.raises(UserError, match=r"median 100 s apart.*pass --time-unit ms"):
        read_inputs("csv", [tmp_path / "a.csv"], ReadOptions(columns="id=car,time=t,x=lat,y=lon"))


def test_a_constant_coordinate_column_is_warned_about(tmp_path):
    df = _write(tmp_path / "a.csv")
    df["lat"] = 0.0  # as Local_X in the I-80 .mat
    df.to_csv(tmp_path / "a.csv", index=False)
    notes = read_inputs("csv", [tmp_path / "a.csv"], ReadOptions(columns="id=car,time=t,x=lat,y=lon")).report.notes
    (warning,) = [n for n in notes if n.startswith("warning: ")]
    assert "x (lateral" in warning and "is 0 m on every row" in warning
