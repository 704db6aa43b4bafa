"""The canonical schema: Tracks dtypes/shapes, concat/sort, ReadReport counting, resampling."""

import numpy as np
import pytest

from hltp.data.resample import resample_to_grid
from hltp.data.schema import ReadReport, Tracks
from hltp.data.readers.validate import speed_from_positions


def _tracks(vehicles, frames, rec=0, names=("r",)):
    n = len(vehicles)
    return Tracks(recording=np.full(n, rec), vehicle=vehicles, frame=frames, x=np.zeros(n),
                  y=np.arange(n, dtype=float), v=np.ones(n), a=np.full(n, np.nan),
                  lane=np.full(n, -1), length=np.full(n, np.nan), width=np.full(n, np.nan),
                  v_class=np.full(n, -1), recordings=list(names))


def test_tracks_dtypes_shape_check_sort_and_concat():
    t = _tracks([2, 1, 1], [5, 7, 6])
    assert t.recording.dtype == np.int32 and t.vehicle.dtype == np.int64
    assert t.lane.dtype == np.int16 and t.y.dtype == np.float64
    s = t.sort()
    assert s.vehicle.tolist() == [1, 1, 2] and s.frame.tolist() == [6, 7, 5]
    both = Tracks.concat([s, _tracks([1], [0], names=("q",))])
    assert both.recordings == ["r", "q"] and both.recording.tolist() == [0, 0, 0, 1]
    with pytest.raises(ValueError, match="Tracks.x has shape"):
        Tracks(**{**t.columns(), "x": np.zeros(2)})


def test_read_report_counts_per_file_and_merges():
    a, b = ReadReport(rows_read={"f1": 10}), ReadReport(rows_read={"f2": 5})
    a.reject("f1", "duplicate row", 2)
    a.reject("f1", "duplicate row", 1)
    a.reject("f1", "impossible speed", 0)  # zero counts leave no entry
    b.reject("f2", "position jump", 4)
    a.merge(b)
    assert a.rejected == {"f1": {"duplicate row": 3}, "f2": {"position jump": 4}}
    assert (a.total_read, a.total_rejected) == (15, 7)


def test_speed_from_positions_per_vehicle():
    cols = {"recording": np.zeros(5, int), "vehicle": np.array([1, 1, 1, 2, 3]),
            "frame": np.array([0, 1, 2, 0, 0]), "x": np.array([0.0, 0.3, 0.6, 0, 0]),
            "y": np.array([0.0, 0.4, 0.8, 0, 0])}
    v = speed_from_positions(cols)
    np.testing.assert_allclose(v[:3], 5.0)  # 0.5 m per 0.1 s
    assert np.isnan(v[3:]).all()  # one-row vehicles have no speed


def test_resample_25hz_to_10hz_two_vehicles():
    t = np.tile(np.arange(11) / 25.0, 2)        # 0 .. 0.4 s for two vehicles
    g = np.repeat([7, 9], 11)
    y = np.concatenate([10 * t[:11], 100 + 20 * t[:11]])
    lane = np.repeat([1, 2], 11)
    k, src, out = resample_to_grid(g, t, {"y": y, "lane": lane}, period=0.1)
    assert k.tolist() == [0, 1, 2, 3, 4] * 2
    np.testing.assert_allclose(out["y"], np.concatenate([np.arange(5.0), 100 + 2 * np.arange(5.0)]))
    assert g[src].tolist() == [7] * 5 + [9] * 5 and out["lane"].tolist() == [1] * 5 + [2] * 5


def test_resample_cuts_at_gaps_and_an_outlier_time_costs_one_point():
    # Vehicle 7 at 0 .. 0.2 s, then one sample 1e6 s later; max gap 0.05 s.
    t = np.array([0.0, 0.04, 0.08, 0.12, 0.16, 0.20, 1e6])
    g = np.full(7, 7)
    y = np.array([0.0, 0.4, 0.8, 1.2, 1.6, 2.0, 5.0])
    k, src, out = resample_to_grid(g, t, {"y": y}, period=0.1, max_gap_s=0.05)
    assert k.tolist() == [0, 1, 2, 10_000_000]                # not 1e7 points in the gap
    np.testing.assert_allclose(out["y"], [0.0, 1.0, 2.0, 5.0])
    assert src[[0, 2, 3]].tolist() == [0, 5, 6]                 # t = 0.1 s is a tie: either
    # A grid point on the last sample before a gap is kept, not dropped with the gap.
    k, _, out = resample_to_grid(np.zeros(3, int), np.array([0.0, 0.1, 0.5]),
                                 {"y": np.array([0.0, 1.0, 5.0])}, period=0.1, max_gap_s=0.15)
    assert k.tolist() == [0, 1, 5] and out["y"].tolist() == [0.0, 1.0, 5.0]
