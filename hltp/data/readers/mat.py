"""Published preprocessed .mat sets (CS-LSTM 47 columns, STDAN/HLTP 50 columns), v5 and v7.3.

Layouts (named in :mod:`hltp.data.schema`):

* ``traj``, one row per sample: :data:`MAT_CSLSTM_COLUMNS` (CS-LSTM's
  ``preprocess_data.m``, nachiket92/conv-social-pooling) or
  :data:`MAT_STDAN_COLUMNS` (STDAN's ``preprocess_data_.m``, xbchen82/stdan);
  told apart by the column count;
* ``tracks``, a cell array ``{ds, veh}`` of (rows, frames) matrices whose rows
  are :data:`MAT_CSLSTM_TRACK_ROWS` (3) or :data:`MAT_STDAN_TRACK_ROWS` (9).

MATLAB v5 files are read with ``scipy.io.loadmat``; v7.3 files are HDF5
(``h5py``), where MATLAB stores every matrix transposed, marks each with a
``MATLAB_class`` attribute, and stores a cell array as a matrix of object
references into ``#refs#`` (an empty cell is a ``MATLAB_empty`` dataset).

Returned: :class:`Tracks` from ``tracks`` (feet -> metres unless
``ReadOptions.units = "m"``; speed from the ``v`` row, else from positions;
lane from the ``lane`` row, else joined from ``traj`` rows, else unknown) and
:class:`PresetSamples` from ``traj`` with 0-based labels. Recordings are
named ``<file stem>-ds<k>``, so the train/val/test files of one set stay apart.
Frames are taken as 10 Hz (true of both published NGSIM pipelines).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hltp.data.schema import (
    FT,
    MAT_CSLSTM_COLUMNS,
    MAT_CSLSTM_TRACK_ROWS,
    MAT_GRID_NAMES,
    MAT_STDAN_COLUMNS,
    MAT_STDAN_TRACK_ROWS,
    PresetSamples,
    ReadReport,
    Tracks,
)
from hltp.data.readers.validate import finish_tracks
from hltp.errors import UserError

LAYOUTS = {len(MAT_CSLSTM_COLUMNS): (MAT_CSLSTM_COLUMNS, 2),
           len(MAT_STDAN_COLUMNS): (MAT_STDAN_COLUMNS, 3)}
TRACK_LAYOUTS = {len(MAT_CSLSTM_TRACK_ROWS): MAT_CSLSTM_TRACK_ROWS,
                 len(MAT_STDAN_TRACK_ROWS): MAT_STDAN_TRACK_ROWS}
LENGTH_ROWS = ("x", "y", "v", "a")  # rows in feet (or ft/s, ft/s^2)


def _h5_value(f, obj):
    """A v7.3 dataset as MATLAB sees it: numbers transposed back, cells as object arrays."""
    cls = obj.attrs.get("MATLAB_class", b"")
    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
    if obj.attrs.get("MATLAB_empty", 0):
        return np.zeros((0, 0))
    data = obj[()]
    if cls == "cell":
        refs = data.T  # (rows, cols) as in MATLAB
        out = np.empty(refs.shape, dtype=object)
        for idx, ref in np.ndenumerate(refs):
            out[idx] = _h5_value(f, f[ref])
        return out
    if cls == "char":
        return "".join(chr(c) for c in np.asarray(data).T.ravel())
    return np.asarray(data).T


def load_variables(path: Path) -> dict[str, object]:
    """All top-level variables of a MATLAB v5 or v7.3 file."""
    import h5py
    import scipy.io

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise UserError(f"{path}: empty file")
    if h5py.is_hdf5(path):
        try:
            with h5py.File(path, "r") as f:
                return {k: _h5_value(f, f[k]) for k in f.keys() if not k.startswith("#")}
        except (OSError, KeyError) as e:
            raise UserError(f"{path}: unreadable MATLAB v7.3 (HDF5) file: {e}") from None
    try:
        out = scipy.io.loadmat(path)
    except Exception as e:  # a damaged file raises MatReadError, IndexError, ValueError, ...
        raise UserError(f"{path}: not a readable MATLAB file: {e}") from None
    return {k: v for k, v in out.items() if not k.startswith("__")}


def _numbers(value: object, path: Path, what: str) -> np.ndarray:
    """``value`` as a float64 array, or a user error naming the variable."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        kind = getattr(np.asarray(value), "dtype", type(value))
        raise UserError(f"{path}: variable {what} is not numeric (holds {kind})") from None


def _traj_table(traj: object, path: Path) -> tuple[pd.DataFrame, int]:
    traj = _numbers(traj, path, "'traj'")
    if traj.ndim != 2 or traj.shape[1] not in LAYOUTS:
        raise UserError(
            f"{path}: variable 'traj' is {traj.shape}; expected (rows, 47) (CS-LSTM) "
            f"or (rows, 50) (STDAN/HLTP)"
        )
    names, n_lon = LAYOUTS[traj.shape[1]]
    table = pd.DataFrame(traj, columns=list(names))
    for col, n_classes in (("lat", 3), ("lon", n_lon)):
        bad = ~table[col].isin(np.arange(1, n_classes + 1)).to_numpy()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise UserError(f"{path}: traj row {i + 1}: column {names.index(col) + 1} ({col}): "
                            f"{table[col].iloc[i]:g} is not a class 1..{n_classes}")
    return table, n_lon


def _tracks_table(cells: object, path: Path) -> pd.DataFrame:
    """Stack the {ds, veh} cells into one long table (one row per frame)."""
    cells = np.asarray(cells, dtype=object)
    if cells.ndim != 2:
        raise UserError(f"{path}: variable 'tracks' is not a 2-D cell array {{ds, veh}}")
    parts = []
    rows_names = None
    for (ds, veh), cell in np.ndenumerate(cells):
        m = _numbers(cell, path, f"'tracks' cell {{{ds + 1},{veh + 1}}}")
        if m.size == 0:
            continue
        if m.ndim != 2 or m.shape[0] not in TRACK_LAYOUTS:
            raise UserError(
                f"{path}: tracks{{{ds + 1},{veh + 1}}} is {m.shape}; expected 3 rows "
                f"(frame, x, y) or 9 rows (STDAN)"
            )
        names = TRACK_LAYOUTS[m.shape[0]]
        if rows_names is not None and names != rows_names:
            raise UserError(f"{path}: tracks{{{ds + 1},{veh + 1}}} has {m.shape[0]} rows, "
                            f"others {len(rows_names)}")
        rows_names = names
        part = pd.DataFrame(m.T, columns=list(names))
        part["ds"], part["veh"] = ds + 1, veh + 1
        parts.append(part)
    if not parts:
        raise UserError(f"{path}: variable 'tracks' holds no trajectories")
    return pd.concat(parts, ignore_index=True)


def read_mat(path: Path, report: ReadReport, options) -> tuple[Tracks, PresetSamples]:
    """Read one published TrainSet/ValSet/TestSet .mat (traj + tracks)."""
    variables = load_variables(path)
    missing = [k for k in ("traj", "tracks") if k not in variables]
    if missing:
        hint = "; an 18-column NGSIM matrix is --format ngsim" if "data" in variables else ""
        raise UserError(f"{path}: missing variable(s) {', '.join(missing)} "
                        f"(variables: {', '.join(sorted(variables))}){hint}")
    traj, n_lon = _traj_table(variables["traj"], path)
    long = _tracks_table(variables["tracks"], path)
    scale = FT if (options.units or "ft") == "ft" else 1.0
    report.rows_read[str(path)] = len(long)

    ds_ids = np.unique(np.concatenate([traj["ds"].to_numpy(), long["ds"].to_numpy()])).astype(int)
    names = [f"{path.stem}-ds{k}" for k in ds_ids]
    rec_of = {k: i for i, k in enumerate(ds_ids)}

    if "lane" not in long:
        lanes = traj[["ds", "veh", "frame", "lane"]].drop_duplicates(["ds", "veh", "frame"])
        long = long.merge(lanes, on=["ds", "veh", "frame"], how="left")
    cols = {
        "recording": long["ds"].map(rec_of).to_numpy(np.int32),
        "vehicle": long["veh"].to_numpy(), "frame": long["frame"].to_numpy(),
        "line": np.arange(1, len(long) + 1),  # row of the stacked tracks
    }
    for name in LENGTH_ROWS:
        if name in long:
            cols[name] = long[name].to_numpy(np.float64) * scale
    for name in ("lane", "v_class"):
        if name in long:
            cols[name] = long[name].to_numpy(np.float64)
    tracks = finish_tracks(cols, names, files=[str(path)], report=report,
                           max_speed_mps=options.max_speed_mps, max_lane=options.max_lane)

    key = ["ds", "veh", "frame"]
    have = pd.DataFrame({"ds": ds_ids[tracks.recording], "veh": tracks.vehicle,
                         "frame": tracks.frame, "_ok": True})
    traj = traj.merge(have, on=key, how="left", sort=False)
    ok = traj["_ok"].eq(True).to_numpy()
    report.reject(str(path), "sample without a track row", int((~ok).sum()))
    traj = traj[ok]
    preset = PresetSamples(
        recording=traj["ds"].map(rec_of).to_numpy(np.int32),
        vehicle=traj["veh"].to_numpy(np.int64),
        frame=traj["frame"].to_numpy(np.int64),
        lat=traj["lat"].to_numpy(np.int64) - 1,
        lon=traj["lon"].to_numpy(np.int64) - 1,
        grid=traj[list(MAT_GRID_NAMES)].to_numpy(np.int64),
        n_lon=n_lon,
    )
    return tracks, preset
