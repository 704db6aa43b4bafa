"""Every bad-input class: a one-line UserError naming file/line/column, or a counted rejection."""

import numpy as np
import pytest
from data_fixtures import (
    COL,
    ngsim_scene,
    published_set,
    write_highd,
    write_mat_v5,
    write_mat_v73,
    write_ngsim_raw,
)

from hltp.data.readers.options import ReadOptions
from hltp.data.readers.formats import read_inputs
from hltp.errors import UserError


def _raw(tmp_path, rows=None, name="t.txt"):
    return write_ngsim_raw(tmp_path / name, ngsim_scene(2, 10) if rows is None else rows)


def _one_line(err):
    msg = str(err.value)
    assert "\n" not in msg
    return msg


def test_empty_file_and_empty_folder(tmp_path):
    (tmp_path / "e.txt").write_text("")
    with pytest.raises(UserError, match=r"e\.txt: empty file") as err:
        read_inputs("ngsim", [tmp_path / "e.txt"])
    _one_line(err)
    (tmp_path / "h.csv").write_text("car,t,x,y\n")
    with pytest.raises(UserError, match=r"h\.csv: no data rows"):
        read_inputs("csv", [tmp_path / "h.csv"], ReadOptions(columns="id=car,time=t,x=x,y=y"))
    (tmp_path / "sub").mkdir()
    with pytest.raises(UserError, match="folder holds no csv files"):
        read_inputs("csv", [tmp_path / "sub"], ReadOptions(columns="id=a,time=t,x=x,y=y"))
    with pytest.raises(UserError, match="no such file or folder"):
        read_inputs("ngsim", [tmp_path / "missing.txt"])


def test_unknown_format_and_unknown_content(tmp_path):
    path = _raw(tmp_path)
    with pytest.raises(UserError, match="unknown format 'argoverse'"):
        read_inputs("argoverse", [path])
    (tmp_path / "x.txt").write_text("hello world\n1 2 3\n")
    with pytest.raises(UserError, match=r"x\.txt: line 1: unknown format"):
        read_inputs("ngsim", [tmp_path / "x.txt"])


def test_truncated_last_line(tmp_path):
    path = _raw(tmp_path)
    text = path.read_text()
    path.write_text(text[: text.rstrip().rfind("\n") + 1] + "2 109 10 1118846991100 18.0 204")
    with pytest.raises(UserError, match=r"t\.txt: line 20: truncated file: the last line has 6 "
                                        r"of 18 columns \(column Global_X is missing\)") as err:
        read_inputs("ngsim", [path])
    _one_line(err)


@pytest.mark.parametrize("writer", [write_mat_v5, write_mat_v73], ids=["v5", "v7.3"])
def test_truncated_mat_file(tmp_path, writer):
    path = writer(tmp_path / "TrainSet.mat", published_set())
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(UserError, match=r"TrainSet\.mat: (not a readable|unreadable) MATLAB"):
        read_inputs("mat", [path])


@pytest.mark.parametrize("content", [b"hello\n", b"MATLAB 5.0 MAT-file" + b"\0" * 10],
                         ids=["text", "short-header"])
@pytest.mark.parametrize("fmt", ["mat", "ngsim"])
def test_a_file_that_is_not_matlab_at_all(tmp_path, content, fmt):
    # scipy raises MatReadError ("appears to be truncated") for these, not ValueError.
    path = tmp_path / "TestSet.mat"
    path.write_bytes(content)
    with pytest.raises(UserError, match=r"TestSet\.mat: not a readable MATLAB file") as err:
        read_inputs(fmt, [path])
    _one_line(err)


@pytest.mark.parametrize("rate", [0.0, -25.0, float("nan"), "abc", ""])
def test_highd_frame_rate_must_be_a_positive_number(tmp_path, rate):
    write_highd(tmp_path, "04")
    meta = tmp_path / "04_recordingMeta.csv"
    header, row = meta.read_text().splitlines()
    cells = row.split(",")
    cells[header.split(",").index("frameRate")] = str(rate)
    meta.write_text(f"{header}\n{','.join(cells)}\n")
    with pytest.raises(UserError, match=r"04_recordingMeta\.csv: line 2: column frameRate: .* "
                                        r"is not a frame rate > 0") as err:
        read_inputs("highd", [tmp_path])
    _one_line(err)


@pytest.mark.parametrize("variable", ["traj", "tracks"])
def test_published_set_with_text_instead_of_numbers(tmp_path, variable):
    pub = published_set()
    if variable == "traj":
        pub["traj"] = "not numbers"
    else:
        pub["tracks"][0, 0] = "not numbers"
    path = write_mat_v5(tmp_path / "ValSet.mat", pub)
    with pytest.raises(UserError, match=rf"ValSet\.mat: variable '{variable}'.* not numeric") as err:
        read_inputs("mat", [path])
    _one_line(err)


def test_ragged_row_and_non_numeric_cell(tmp_path):
    path = _raw(tmp_path)
    lines = path.read_text().splitlines()
    lines[4] += " 7"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"t\.txt: line 5: expected 18 columns, found 19"):
        read_inputs("ngsim", [path])
    lines = _raw(tmp_path).read_text().splitlines()
    fields = lines[6].split()
    fields[COL["Local_Y"]] = "12x.5"
    lines[6] = " ".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"t\.txt: line 7: column Local_Y: '12x\.5' is not a num"):
        read_inputs("ngsim", [path])


def test_missing_or_renamed_columns_ngsim_csv(tmp_path):
    path = tmp_path / "n.csv"
    path.write_text("Vehicle_ID,Frame_ID,Global_Time,LocalX,Local_Y,v_Vel,v_Acc,Lane_ID,Location\n"
                    "1,2,3,4,5,6,7,8,us-101\n")
    with pytest.raises(UserError, match=r"n\.csv: line 1: missing column\(s\) Local_X, v_length, "
                                        r"v_Width, v_Class of the NGSIM CSV \(found: Vehicle_ID"):
        read_inputs("ngsim", [path])


def test_nan_and_inf_rows_are_counted_rejections(tmp_path):
    rows = ngsim_scene(2, 10)
    rows[3, COL["Local_Y"]] = np.nan
    rows[4, COL["Local_X"]] = np.inf
    rows[12, COL["v_Vel"]] = np.nan
    res = read_inputs("ngsim", [_raw(tmp_path, rows)])
    f = str(tmp_path / "t.txt")
    assert res.report.rejected[f] == {"non-finite y": 1, "non-finite x": 1, "non-finite v": 1}
    assert len(res.tracks) == 17 and res.report.total_read == 20


@pytest.mark.parametrize("column, value, message", [
    ("Lane_ID", 1e6, r"line 5: lane 1e\+06 is out of range"),        # would wrap in int16
    ("Vehicle_ID", 1e19, r"line 5: vehicle 1e\+19 is out of range"),  # would wrap in int64
])
def test_integer_columns_out_of_range_or_fractional(tmp_path, column, value, message):
    rows = ngsim_scene(2, 10)
    rows[4, COL[column]] = value
    with pytest.raises(UserError, match=r"t\.txt: " + message) as err:
        read_inputs("ngsim", [_raw(tmp_path, rows)])
    _one_line(err)


def test_fractional_lane_is_an_error_not_truncated(tmp_path):
    path = tmp_path / "u.csv"
    path.write_text("id,t,x,y,lane\n1,0.0,1.0,2.0,2\n1,0.1,1.0,3.0,2.5\n")
    with pytest.raises(UserError, match=r"u\.csv: line 3: lane 2.5 is not a whole number") as err:
        read_inputs("csv", [path], ReadOptions(columns="id=id,time=t,x=x,y=y,lane=lane"))
    _one_line(err)


def test_highd_row_without_a_frame_is_a_counted_rejection_not_a_lost_vehicle(tmp_path):
    write_highd(tmp_path, "05")
    tracks = tmp_path / "05_tracks.csv"
    lines = tracks.read_text().splitlines()
    col = lines[0].split(",").index("frame")
    cells = lines[3].split(",")                  # vehicle 1, its third frame
    cells[col] = ""
    lines[3] = ",".join(cells)
    tracks.write_text("\n".join(lines) + "\n")
    res = read_inputs("highd", [tmp_path])
    assert res.report.rejected[str(tracks)] == {"non-finite frame": 1}
    assert sorted(set(res.tracks.vehicle.tolist())) == [1, 2, 3]   # vehicle 1 is still there
    cells[col] = "1e30"
    lines[3] = ",".join(cells)
    tracks.write_text("\n".join(lines) + "\n")
    with pytest.raises(UserError, match=r"05_tracks\.csv: line 4: column frame: 1e\+30 is not a "
                                        r"frame number") as err:
        read_inputs("highd", [tmp_path])
    _one_line(err)


def test_duplicates_identical_counted_conflicting_error(tmp_path):
    rows = ngsim_scene(2, 10)
    res = read_inputs("ngsim", [_raw(tmp_path, np.concatenate([rows, rows[:3]]))])
    assert res.report.rejected[str(tmp_path / "t.txt")] == {"duplicate row": 3}
    assert len(res.tracks) == 20
    dup = rows[5:6].copy()
    dup[0, COL["Local_Y"]] += 1.0
    with pytest.raises(UserError, match=r"t\.txt: line 21: vehicle 1 has frame 105 twice with "
                                        r"different values \(also .*t\.txt: line 6\)"):
        read_inputs("ngsim", [_raw(tmp_path, np.concatenate([rows, dup]))])


def test_non_monotonic_frames_sorted_and_noted(tmp_path):
    rows = ngsim_scene(1, 10)
    rows[[2, 3]] = rows[[3, 2]]
    res = read_inputs("ngsim", [_raw(tmp_path, rows)])
    assert res.tracks.frame.tolist() == list(range(100, 110))
    assert res.report.total_rejected == 0
    assert any("1 rows came before an earlier frame" in n for n in res.report.notes)


def test_impossible_speed_and_position_jump(tmp_path):
    rows = ngsim_scene(2, 10)
    rows[2, COL["v_Vel"]] = 400.0  # ft/s = 122 m/s
    rows[3, COL["v_Vel"]] = -1.0
    rows[15, COL["Local_Y"]] += 100.0  # a 100 ft outlier in 0.1 s
    res = read_inputs("ngsim", [_raw(tmp_path, rows)])
    assert res.report.rejected[str(tmp_path / "t.txt")] == {"impossible speed": 2,
                                                          "position jump": 1}
    assert len(res.tracks) == 17
    assert 105 not in res.tracks.frame[res.tracks.vehicle == 2]
    tight = read_inputs("ngsim", [_raw(tmp_path, ngsim_scene(2, 10))], ReadOptions(max_speed_mps=5))
    assert tight.report.total_rejected == 20 and len(tight.tracks) == 0


def test_bad_options():
    with pytest.raises(UserError, match="--units must be m or ft"):
        ReadOptions(units="km")
    with pytest.raises(UserError, match="--lane-width must be > 0"):
        ReadOptions(lane_width=0)
    with pytest.raises(UserError, match="--time-unit must be s or ms"):
        ReadOptions(time_unit="us")
    with pytest.raises(UserError, match="--max-lane must be >= 1"):
        ReadOptions(max_lane=0)


def test_options_that_do_not_apply_and_wrong_format_hints(tmp_path):
    path = _raw(tmp_path)
    with pytest.raises(UserError, match="ngsim files are always in ft"):
        read_inputs("ngsim", [path], ReadOptions(units="m"))
    with pytest.raises(UserError, match="--columns applies to --format csv only"):
        read_inputs("ngsim", [path], ReadOptions(columns="id=a,time=t,x=x,y=y"))
    mat = write_mat_v5(tmp_path / "n.mat", {"data": ngsim_scene(1, 3)})
    with pytest.raises(UserError, match="missing variable.*an 18-column NGSIM matrix is --format"):
        read_inputs("mat", [mat])
    pub = write_mat_v5(tmp_path / "TrainSet.mat", published_set())
    with pytest.raises(UserError, match="no variable 'data'.*a published traj/tracks set is"):
        read_inputs("ngsim", [pub])


def test_wrong_column_count_is_not_ngsim_raw(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17\n")
    with pytest.raises(UserError, match=r"t\.txt: line 1: unknown format: .* \(found 17 numbers\)"):
        read_inputs("ngsim", [path])
