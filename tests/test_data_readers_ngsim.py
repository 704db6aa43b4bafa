"""NGSIM reader: raw 18-column text, 25-column CSV and 18-column .mat; fixtures and real data."""

import numpy as np
from data_fixtures import COL, ngsim_scene, write_mat_v5, write_ngsim_csv, write_ngsim_raw

from hltp.data.readers.ngsim import detect
from hltp.data.readers.options import ReadOptions
from hltp.data.readers.formats import read_inputs
from hltp.data.schema import FT, NGSIM_PERIOD_S


def test_raw_txt_converts_feet_to_metres(tmp_path):
    path = write_ngsim_raw(tmp_path / "trajectories-0750am-0805am.txt", ngsim_scene(3, 50))
    assert detect(path) == "raw"
    res = read_inputs("ngsim", [path])
    t = res.tracks
    assert len(t) == 150 and res.report.total_read == 150 and res.report.total_rejected == 0
    assert t.recordings == ["trajectories-0750am-0805am"]
    v2 = t.vehicle == 2
    assert t.frame[v2][:3].tolist() == [100, 101, 102]
    np.testing.assert_allclose(t.x[v2][0], 18 * FT)  # Local_X 12 * 2 - 6 ft
    np.testing.assert_allclose(t.y[v2][:2], [200 * FT, (200 + 4.0) * FT])  # 40 ft/s * 0.1 s
    np.testing.assert_allclose(t.v[v2][0], 40 * FT)
    assert t.lane[v2][0] == 2 and t.v_class[v2][0] == 2
    np.testing.assert_allclose([t.length[0], t.width[0]], [15 * FT, 6 * FT])


def test_raw_with_leading_spaces_and_crlf(tmp_path):
    """The layout of the original files: right-aligned columns; Windows line ends."""
    line = ("   1   12   884 1113433136100   16.884   48.213  6042842.116  2133117.662   14.3"
            "    6.4   2   12.50    0.00   2    0    0    0.00    0.00")
    path = tmp_path / "trajectories-0400-0415.txt"
    path.write_bytes((line + "\r\n" + line.replace("   12 ", "   13 ", 1) + "\r\n").encode())
    t = read_inputs("ngsim", [path]).tracks
    assert t.frame.tolist() == [12, 13]
    np.testing.assert_allclose([t.x[0], t.y[0], t.v[0]], [16.884 * FT, 48.213 * FT, 12.5 * FT])
    np.testing.assert_allclose([t.length[0], t.width[0]], [14.3 * FT, 6.4 * FT])


def test_csv_25_columns_detected_and_equal_to_raw(tmp_path):
    rows = ngsim_scene(3, 20)
    raw = read_inputs("ngsim", [write_ngsim_raw(tmp_path / "a.txt", rows)]).tracks
    path = write_ngsim_csv(tmp_path / "b.csv", rows, location="us-101")
    assert detect(path) == "csv"
    csv = read_inputs("ngsim", [path]).tracks
    assert csv.recordings == ["us-101-20050615T144940"]  # Global_Time - 100 ms * Frame_ID
    for name in ("vehicle", "frame", "x", "y", "v", "lane", "length"):
        np.testing.assert_array_equal(getattr(csv, name), getattr(raw, name))


def test_csv_periods_and_locations_are_recordings(tmp_path):
    """Ids restart per 15-min period: the same Vehicle_ID in two periods is two vehicles."""
    a, b = ngsim_scene(2, 10), ngsim_scene(2, 10)
    b[:, COL["Global_Time"]] += NGSIM_PERIOD_S * 1000
    path = write_ngsim_csv(tmp_path / "all.csv", np.concatenate([a, b]))
    t = read_inputs("ngsim", [path]).tracks
    assert len(t.recordings) == 2 and len(t) == 40
    assert np.bincount(t.recording).tolist() == [20, 20]


def test_max_lane_clips_like_cslstm(tmp_path):
    rows = ngsim_scene(8, 5)  # lanes 1..8
    path = write_ngsim_raw(tmp_path / "t.txt", rows)
    kept = read_inputs("ngsim", [path]).tracks
    clipped = read_inputs("ngsim", [path], ReadOptions(max_lane=6)).tracks
    assert kept.lane.max() == 8
    assert np.unique(clipped.lane).tolist() == [1, 2, 3, 4, 5, 6]
    assert (clipped.lane[kept.vehicle >= 6] == 6).all()


def test_mat_18_column_matrix_and_folder_input(tmp_path):
    rows = ngsim_scene(2, 10)
    write_mat_v5(tmp_path / "scene.mat", {"data": rows})
    write_ngsim_raw(tmp_path / "scene2.txt", rows)
    res = read_inputs("ngsim", [tmp_path])
    assert res.tracks.recordings == ["scene", "scene2"]
    assert len(res.tracks) == 40
    assert np.bincount(res.tracks.recording).tolist() == [20, 20]


def test_real_coifman_li_i80_mat(shared_data):
    res = read_inputs("ngsim", [shared_data / "ngsim-i80-coifman-li" / "CoifmanAndLi2017.mat"])
    t = res.tracks
    assert len(t) == 215244 and res.report.total_rejected == 0
    assert t.recordings == ["CoifmanAndLi2017"]
    first = np.flatnonzero(t.vehicle == 1)[0]
    assert t.frame[first] == 743 and t.lane[first] == 2
    np.testing.assert_allclose(t.y[first], 1244.45 * FT)
    np.testing.assert_allclose(t.v[first], 18.5129366 * FT, rtol=1e-7)
    assert (t.x == 0).all()  # Local_X is 0 in this file: kept, not invented
    assert np.isnan(t.length).all() and (t.v_class == -1).all()  # 0 = not measured
    assert sorted(np.unique(t.lane).tolist()) == [1, 2, 3, 4, 5, 6, 9]

