"""highD adapter: ``NN_tracks.csv`` + ``NN_tracksMeta.csv`` + ``NN_recordingMeta.csv``.

highD (columns in :mod:`hltp.data.schema`) films a road section from above:
25 Hz, metres, image axes (x along the road, y pointing down the image), the
bounding box's top-left corner as the position, two driving directions
(``drivingDirection`` 1: upper half, moving toward -x; 2: lower half, toward +x).

Our choices, applied at the edge:

* position = box centre (``x + width / 2``, ``y + height / 2``);
* each direction is its own recording (``highd-NN-dir1`` / ``-dir2``), so
  opposite traffic is never a neighbour;
* direction 2: our y = image x, our x = image y minus the first lower lane
  marking. Direction 1 is rotated by 180 degrees (mirrored in both axes, so
  left stays left): our y = -image x, our x = last upper marking minus image y.
  In both, traffic moves toward +y, and x grows from the median edge (the
  drivers' left) to the right, like NGSIM's Local_X;
* lanes 1 = leftmost (next to the median), from ``laneId`` and the lane
  markings (upper lanes have ids 2..n_u, lower lanes n_u + 2..n_u + n_l for
  n_u upper and n_l lower markings);
* speed = |(xVelocity, yVelocity)|; acceleration = the longitudinal
  component (xAcceleration, sign-flipped for direction 1);
* length = tracksMeta ``width`` (extent along the road), width = ``height``;
  class Car/Truck -> NGSIM codes 2/3;
* 25 Hz -> 10 Hz by linear interpolation onto t = k * 0.1 s, t = frame /
  frameRate (every other 10 Hz point falls exactly on a 25 Hz frame).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hltp.data.resample import resample_to_grid, vehicle_groups
from hltp.data.schema import (
    FRAME_PERIOD_S,
    HIGHD_CLASSES,
    HIGHD_DIRECTION_LEFTWARD,
    HIGHD_DIRECTION_RIGHTWARD,
    HIGHD_RECORDING_META_COLUMNS,
    HIGHD_TRACKS_COLUMNS,
    HIGHD_TRACKS_META_COLUMNS,
    ReadReport,
    Tracks,
)
from hltp.data.readers.tables import check_numeric, read_text_table
from hltp.data.readers.validate import finish_tracks
from hltp.errors import UserError
from hltp.runtime.progress import progress

TRACKS_USED = ("frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity",
               "xAcceleration", "laneId")
META_USED = ("id", "width", "height", "class", "drivingDirection")
RECORDING_USED = ("frameRate", "upperLaneMarkings", "lowerLaneMarkings")
MAX_FRAME = 2.0**31  # ~2.7 years at 25 Hz; beyond it a frame number is a corrupt cell
SUFFIXES = {"tracks": "_tracks.csv", "meta": "_tracksMeta.csv", "recording": "_recordingMeta.csv"}


def _table(path: Path, used: tuple[str, ...], published: tuple[str, ...]) -> pd.DataFrame:
    if not path.is_file():
        raise UserError(f"{path}: no such file (highD needs the tracks, tracksMeta and "
                        f"recordingMeta files of each recording side by side)")
    table = read_text_table(path, None, header=True, sep=",")
    missing = [c for c in used if c not in table.columns]
    if missing:
        unexpected = [c for c in table.columns if c not in published]
        hint = f"; unexpected: {', '.join(map(str, unexpected))}" if unexpected else ""
        raise UserError(f"{path}: line 1: missing column(s) {', '.join(missing)}{hint}")
    return table


def _markings(value: object, path: Path, column: str) -> np.ndarray:
    try:
        marks = np.array([float(v) for v in str(value).split(";") if v.strip()])
    except ValueError:
        raise UserError(f"{path}: line 2: column {column}: {value!r} is not ';'-separated "
                        f"numbers") from None
    if len(marks) < 2:
        raise UserError(f"{path}: line 2: column {column}: needs at least 2 lane markings")
    return marks


def _frame_rate(value: object, path: Path) -> float:
    """recordingMeta's ``frameRate`` (Hz), checked: every time stamp is ``frame / rate``."""
    try:
        rate = float(value)
    except (TypeError, ValueError):
        rate = float("nan")
    if not (np.isfinite(rate) and rate > 0):
        raise UserError(f"{path}: line 2: column frameRate: {value!r} is not a frame rate > 0 (Hz)")
    return rate


def _check_frames(frame: np.ndarray, lines: np.ndarray, path: str) -> None:
    """highD frames are whole numbers from 0 (NaN rows are rejected, not checked here)."""
    bad = np.isfinite(frame) & ((frame != np.round(frame)) | (frame < 0) | (frame > MAX_FRAME))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise UserError(f"{path}: line {lines[i]}: column frame: {frame[i]:g} is not a frame "
                        f"number (a whole number 0 .. {MAX_FRAME:g})")


def recording_prefixes(files: list[Path]) -> list[Path]:
    """``.../NN`` for every highD file given (any of the three), in order, once each."""
    out = []
    for f in files:
        for suffix in SUFFIXES.values():
            if f.name.endswith(suffix):
                out.append(f.with_name(f.name[: -len(suffix)]))
                break
        else:
            raise UserError(f"{f}: not a highD file (expected NN_tracks.csv, "
                            f"NN_tracksMeta.csv or NN_recordingMeta.csv)")
    return list(dict.fromkeys(out))


def _vehicle_meta(meta: pd.DataFrame, ids: np.ndarray, lines: np.ndarray, files: dict[str, Path]
                  ) -> tuple[pd.DataFrame, np.ndarray]:
    """Each track row's tracksMeta row, and whether its vehicle drives leftward (-x)."""
    meta = meta.set_index("id")
    unknown = ~np.isin(ids, meta.index.to_numpy())
    if unknown.any():
        i = int(np.flatnonzero(unknown)[0])
        raise UserError(f"{files['tracks']}: line {lines[i]}: column id: vehicle {ids[i]} is not in "
                        f"{files['meta'].name}")
    m = meta.loc[ids]
    direction = m["drivingDirection"].to_numpy()
    bad_dir = ~np.isin(direction, (HIGHD_DIRECTION_LEFTWARD, HIGHD_DIRECTION_RIGHTWARD))
    if bad_dir.any():
        i = int(np.flatnonzero(bad_dir)[0])
        raise UserError(f"{files['meta']}: vehicle {ids[i]}: drivingDirection "
                        f"{direction[i]!r} is not 1 or 2")
    return m, direction == HIGHD_DIRECTION_LEFTWARD


def _road_columns(tracks: pd.DataFrame, m: pd.DataFrame, left: np.ndarray, upper: np.ndarray,
                  lower: np.ndarray, lines: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Track columns in the canonical road frame, and which rows lie outside the lanes.

    Box centres; x lateral from the direction's median-side marking, y along the
    driving direction (leftward traffic mirrored); lanes 1.. from the median.
    """
    sign = np.where(left, -1.0, 1.0)
    xc = tracks["x"].to_numpy(np.float64) + tracks["width"].to_numpy(np.float64) / 2
    yc = tracks["y"].to_numpy(np.float64) + tracks["height"].to_numpy(np.float64) / 2
    lane_id = tracks["laneId"].to_numpy(np.float64)
    n_up, n_low = len(upper), len(lower)
    lane = np.where(left, (n_up + 1) - lane_id, lane_id - (n_up + 1))
    n_lanes = np.where(left, n_up - 1, n_low - 1)
    outside = (lane < 1) | (lane > n_lanes)
    cols = {
        "recording": np.where(left, 0, 1).astype(np.int64),
        "vehicle": tracks["id"].to_numpy().astype(np.int64),
        "x": np.where(left, upper[-1] - yc, yc - lower[0]),
        "y": sign * xc,
        "v": np.hypot(tracks["xVelocity"].to_numpy(np.float64),
                      tracks["yVelocity"].to_numpy(np.float64)),
        "a": sign * tracks["xAcceleration"].to_numpy(np.float64),
        "lane": lane, "length": m["width"].to_numpy(np.float64),
        "width": m["height"].to_numpy(np.float64),
        "v_class": m["class"].map(HIGHD_CLASSES).fillna(-1).to_numpy(np.float64), "line": lines,
    }
    return cols, outside


def _to_10hz(cols: dict[str, np.ndarray], t: np.ndarray, rate: float, tracks_file: str,
             report: ReadReport) -> dict[str, np.ndarray]:
    """Rows at times ``t`` (s), sorted per vehicle, de-duplicated and resampled to 10 Hz."""
    order = np.lexsort((t, cols["vehicle"], cols["recording"]))
    cols = {k: v[order] for k, v in cols.items()}
    t = t[order]
    key = vehicle_groups(cols["recording"], cols["vehicle"])
    dup = np.zeros(len(t), bool)
    dup[1:] = (key[1:] == key[:-1]) & (t[1:] == t[:-1])
    report.reject(tracks_file, "duplicate row", int(dup.sum()))
    cols = {k: v[~dup] for k, v in cols.items()}
    frame, _, cols = resample_to_grid(
        key[~dup], t[~dup], cols, period=FRAME_PERIOD_S,
        nearest=("recording", "vehicle", "lane", "v_class", "line"),
        max_gap_s=2.0 / rate + 1e-9)
    cols["frame"] = frame
    if rate * FRAME_PERIOD_S != 1:
        report.notes.append(f"{tracks_file}: resampled {rate:g} Hz -> 10 Hz "
                            f"({int((~dup).sum())} -> {len(frame)} rows)")
    return cols


def _read_one(prefix: Path, report: ReadReport, options) -> Tracks:
    files = {k: prefix.with_name(prefix.name + s) for k, s in SUFFIXES.items()}
    tracks_file = str(files["tracks"])
    tracks = _table(files["tracks"], TRACKS_USED, HIGHD_TRACKS_COLUMNS)
    meta = _table(files["meta"], META_USED, HIGHD_TRACKS_META_COLUMNS)
    rec_meta = _table(files["recording"], RECORDING_USED, HIGHD_RECORDING_META_COLUMNS)
    lines = np.arange(2, len(tracks) + 2)
    check_numeric(tracks, files["tracks"], lines, TRACKS_USED)
    report.rows_read[tracks_file] = len(tracks)
    rate = _frame_rate(rec_meta["frameRate"].iloc[0], files["recording"])
    upper, lower = (_markings(rec_meta[c].iloc[0], files["recording"], c)
                    for c in ("upperLaneMarkings", "lowerLaneMarkings"))

    m, left = _vehicle_meta(meta, tracks["id"].to_numpy(), lines, files)
    cols, outside = _road_columns(tracks, m, left, upper, lower, lines)
    report.reject(tracks_file, "laneId outside the recording's lanes", int(outside.sum()))
    frame_in = tracks["frame"].to_numpy(np.float64)
    no_frame = ~np.isfinite(frame_in)
    report.reject(tracks_file, "non-finite frame", int((no_frame & ~outside).sum()))
    _check_frames(frame_in, lines, tracks_file)
    keep = ~outside & ~no_frame
    cols = _to_10hz({k: v[keep] for k, v in cols.items()}, frame_in[keep] / rate, rate, tracks_file, report)
    names = [f"highd-{prefix.name}-dir{HIGHD_DIRECTION_LEFTWARD}",
             f"highd-{prefix.name}-dir{HIGHD_DIRECTION_RIGHTWARD}"]
    return finish_tracks(cols, names, files=[tracks_file], report=report,
                         max_speed_mps=options.max_speed_mps, max_lane=options.max_lane)


def read_highd(files: list[Path], report: ReadReport, options) -> Tracks:
    """Read every highD recording named by ``files`` (any of its three files)."""
    prefixes = recording_prefixes(files)
    if options.progress:
        prefixes = progress(prefixes, desc="read highd", unit="recording")
    return Tracks.concat([_read_one(p, report, options) for p in prefixes])
