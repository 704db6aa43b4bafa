"""highD and published .mat readers on fixtures written in the official layouts."""

import numpy as np
import pytest
from data_fixtures import published_set, write_highd, write_mat_v5, write_mat_v73

from hltp.data.readers.options import ReadOptions
from hltp.data.readers.formats import read_inputs
from hltp.data.schema import FT
from hltp.errors import UserError


def test_highd_centres_directions_lanes_and_10hz(tmp_path):
    write_highd(tmp_path / "hd", "07", n_frames=50)
    res = read_inputs("highd", [tmp_path / "hd"])
    t = res.tracks
    assert t.recordings == ["highd-07-dir1", "highd-07-dir2"]
    assert res.report.total_read == 150 and len(t) == 60  # 2 s of 25 Hz -> 20 frames each
    rows = {v: t.vehicle == v for v in (1, 2, 3)}
    # vehicle 1, direction 2: centre y = 14 + 1 - 13 (first lower marking) = 2 m from the median
    assert t.recording[rows[1]][0] == 1
    assert t.frame[rows[1]].tolist() == list(range(1, 21))  # t = k * 0.1 s
    np.testing.assert_allclose(t.x[rows[1]], 2.0)
    np.testing.assert_allclose(t.y[rows[1]][:3], [10 + 2 + 3.0, 10 + 2 + 6.0, 10 + 2 + 9.0])
    np.testing.assert_allclose(t.v[rows[1]], 30.0)
    assert t.lane[rows[1]][0] == 1 and t.lane[rows[2]][0] == 2  # laneIds 5, 6
    # vehicle 3, direction 1: rotated by 180 degrees, moving toward +y, laneId 3 = lane 1
    assert t.recording[rows[3]][0] == 0
    np.testing.assert_allclose(t.x[rows[3]], 9 - 7.0)  # last upper marking - centre
    assert (np.diff(t.y[rows[3]]) > 0).all()
    np.testing.assert_allclose(np.diff(t.y[rows[3]]), 2.5)
    np.testing.assert_allclose(t.a[rows[3]], 0.5)  # longitudinal, in its own direction
    assert t.lane[rows[3]][0] == 1
    assert t.v_class[rows[2]][0] == 3 and t.v_class[rows[1]][0] == 2  # Truck, Car
    np.testing.assert_allclose([t.length[0], t.width[0]], [4.0, 2.0])


def test_highd_missing_column_and_meta_file(tmp_path):
    path = write_highd(tmp_path, "01")
    text = path.read_text().replace("laneId", "lane", 1)
    path.write_text(text)
    with pytest.raises(UserError, match=r"01_tracks\.csv: line 1: missing column\(s\) laneId"):
        read_inputs("highd", [path])
    write_highd(tmp_path, "01")
    (tmp_path / "01_tracksMeta.csv").unlink()
    with pytest.raises(UserError, match="01_tracksMeta.csv: no such file"):
        read_inputs("highd", [path])


@pytest.mark.parametrize("writer", [write_mat_v5, write_mat_v73], ids=["v5", "v7.3"])
@pytest.mark.parametrize("stdan", [False, True], ids=["cslstm47", "stdan50"])
def test_published_mat_sets(tmp_path, writer, stdan):
    path = writer(tmp_path / "TrainSet.mat", published_set(stdan))
    res = read_inputs("mat", [path])
    t, p = res.tracks, res.preset
    assert t.recordings == ["TrainSet-ds2"] and len(t) == 80
    assert np.unique(t.vehicle).tolist() == [1, 3]
    v1, v3 = t.vehicle == 1, t.vehicle == 3
    assert t.frame[v1].tolist() == list(range(10, 50))
    np.testing.assert_allclose(t.x[v1], 6 * FT)
    np.testing.assert_allclose(t.y[v3][:2], [130 * FT, 135 * FT])
    np.testing.assert_allclose(t.v[v3], 50 * FT)  # 5 ft per 0.1 s, given or from positions
    assert len(p) == 5 and p.frame.tolist() == [40, 41, 42, 43, 44]
    assert (p.recording == 0).all() and (p.vehicle == 1).all()
    assert (p.lat == 1).all()  # 1-based 2 (left) -> 0-based 1
    assert (p.lon == (2 if stdan else 0)).all() and p.n_lon == (3 if stdan else 2)
    assert p.grid.shape == (5, 39) and (p.grid[:, 0] == 3).all() and (p.grid[:, 1:] == 0).all()
    lane40 = t.lane[v1 & (t.frame == 40)][0]
    assert lane40 == 1  # from the tracks' lane row (STDAN) or joined from traj (CS-LSTM)


def test_mat_wrong_shape_and_missing_variable(tmp_path):
    bad = published_set()
    bad["traj"] = bad["traj"][:, :40]
    with pytest.raises(UserError, match=r"'traj' is \(5, 40\); expected \(rows, 47\)"):
        read_inputs("mat", [write_mat_v5(tmp_path / "a.mat", bad)])
    with pytest.raises(UserError, match="missing variable\\(s\\) tracks"):
        read_inputs("mat", [write_mat_v73(tmp_path / "b.mat", {"traj": bad["traj"]})])


def test_mat_label_out_of_range(tmp_path):
    bad = published_set()
    bad["traj"][3, 6] = 4  # lat (MATLAB column 7) has classes 1..3
    with pytest.raises(UserError, match=r"traj row 4: column 7 \(lat\): 4 is not a class 1\.\.3"):
        read_inputs("mat", [write_mat_v5(tmp_path / "a.mat", bad)])


def test_highd_lane_outside_road_is_counted(tmp_path):
    path = write_highd(tmp_path, "02", n_frames=10)
    lines = path.read_text().splitlines()
    lines[1] = lines[1][: lines[1].rfind(",")] + ",9"  # vehicle 1, frame 1: laneId 9
    path.write_text("\n".join(lines) + "\n")
    res = read_inputs("highd", [path])
    assert res.report.rejected[str(path)] == {"laneId outside the recording's lanes": 1}
    assert res.report.total_read == 30


def test_mat_units_option_metres(tmp_path):
    path = write_mat_v5(tmp_path / "TestSet.mat", published_set())
    t = read_inputs("mat", [path], ReadOptions(units="m")).tracks
    np.testing.assert_allclose(t.x[t.vehicle == 1], 6.0)
