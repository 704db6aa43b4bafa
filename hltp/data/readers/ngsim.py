"""NGSIM adapter: raw 18-column text, the 25-column CSV, and the 18-column .mat matrix.

Formats (columns named in :mod:`hltp.data.schema`), told apart automatically:

* the original ``trajectories-*.txt``: whitespace-separated, no header, the 18
  :data:`NGSIM_RAW_COLUMNS`; one file per 15-minute period, so the recording is
  the file's stem;
* the data.transportation.gov CSV: a header row with the 25
  :data:`NGSIM_CSV_COLUMNS` (names matched case-insensitively); it mixes
  locations and periods, so the recording is ``Location`` plus the period
  start ``Global_Time - 100 ms * Frame_ID`` (constant within a period);
* a MATLAB file whose matrix has the 18 raw columns in order (Coifman & Li's
  re-extracted I-80 data: variable ``data``, Local_X all 0 - kept as is).

Units at the edge: feet -> metres, ft/s -> m/s, ft/s^2 -> m/s^2 (:data:`FT`).
Frame_ID is already the 10 Hz frame. Vehicles are keyed by (recording,
Vehicle_ID) because ids restart in each period. A length, width or class of 0
means "not measured" (the .mat files leave unfilled columns 0) and becomes
unknown. Lanes keep NGSIM's numbering (1 = leftmost; on US-101 lanes 6-8 are
the auxiliary lane and ramps): ``ReadOptions.max_lane = 6`` reproduces
CS-LSTM's clipping of US-101 lanes >= 6 to 6.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hltp.data.schema import (
    FRAME_PERIOD_S,
    FT,
    MS,
    NGSIM_CSV_COLUMNS,
    NGSIM_FEET_COLUMNS,
    NGSIM_RAW_COLUMNS,
    NGSIM_TO_TRACKS,
    PERIOD_START_GAP_S,
    ReadReport,
    Tracks,
)
from hltp.data.readers.mat import load_variables
from hltp.data.readers.tables import check_numeric, read_text_table
from hltp.data.readers.validate import finish_tracks
from hltp.errors import UserError

ZERO_IS_UNKNOWN = ("length", "width", "v_class")
NGSIM_FRAME_MS = FRAME_PERIOD_S / MS  # Global_Time step of one Frame_ID (100 ms)
MAT_VARIABLE = "data"


def detect(path: Path) -> str:
    """``"raw"`` (18-col text), ``"csv"`` (25-col with header) or ``"mat"``."""
    if path.suffix.lower() == ".mat":
        return "mat"
    with open(path, "rb") as fh:
        head = fh.read(4096)
    first = next((ln for ln in head.splitlines() if ln.strip()), b"")
    if not first:
        raise UserError(f"{path}: empty file")
    if b"vehicle_id" in first.lower():
        return "csv"
    try:
        n = len([float(tok) for tok in first.split()])
    except ValueError:
        n = -1
    if n != len(NGSIM_RAW_COLUMNS):
        raise UserError(
            f"{path}: line 1: unknown format: neither an NGSIM CSV header (Vehicle_ID, ...) "
            f"nor {len(NGSIM_RAW_COLUMNS)} whitespace-separated numbers"
            + (f" (found {n} numbers)" if n > 0 else "")
        )
    return "raw"


def _convert(table: pd.DataFrame, lines: np.ndarray, file: str, rec: np.ndarray,
             names: list[str], report: ReadReport, options) -> Tracks:
    cols = {NGSIM_TO_TRACKS[k]: table[k].to_numpy(np.float64) for k in NGSIM_TO_TRACKS}
    for raw in NGSIM_FEET_COLUMNS:
        cols[NGSIM_TO_TRACKS[raw]] = cols[NGSIM_TO_TRACKS[raw]] * FT
    for name in ZERO_IS_UNKNOWN:
        cols[name] = np.where(cols[name] == 0, np.nan, cols[name])
    cols["recording"] = rec
    cols["line"] = lines
    return finish_tracks(cols, names, files=[file], report=report,
                         max_speed_mps=options.max_speed_mps, max_lane=options.max_lane)


def _read_raw(path: Path, report: ReadReport, options) -> Tracks:
    table = read_text_table(path, list(NGSIM_RAW_COLUMNS), header=False)
    lines = np.arange(1, len(table) + 1)
    check_numeric(table, path, lines, list(NGSIM_TO_TRACKS))
    report.rows_read[str(path)] = len(table)
    rec = np.zeros(len(table), np.int32)
    return _convert(table, lines, str(path), rec, [path.stem], report, options)


def _match_header(columns: list[str], path: Path) -> dict[str, str]:
    """Map the file's header (any case) to NGSIM_CSV_COLUMNS names."""
    lower = {c.strip().lower(): c for c in columns}
    missing = [c for c in NGSIM_CSV_COLUMNS if c.lower() not in lower]
    used = {k.lower() for k in NGSIM_TO_TRACKS} | {"global_time", "location"}
    needed = [c for c in missing if c.lower() in used]
    if needed:
        raise UserError(
            f"{path}: line 1: missing column(s) {', '.join(needed)} of the NGSIM CSV "
            f"(found: {', '.join(columns)})"
        )
    return {lower[c.lower()]: c for c in NGSIM_CSV_COLUMNS if c.lower() in lower}


def _period_ids(location: np.ndarray, start_ms: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """One recording per (Location, period start), periods clustered within a minute."""
    loc_codes, loc_names = pd.factorize(location, sort=True)
    order = np.lexsort((start_ms, loc_codes))
    s_loc, s_start = loc_codes[order], start_ms[order]
    new = np.ones(len(order), bool)
    new[1:] = (np.diff(s_loc) != 0) | (np.diff(s_start) > PERIOD_START_GAP_S / MS)
    cluster = np.cumsum(new) - 1
    rec = np.empty(len(order), np.int32)
    rec[order] = cluster
    first = order[new]
    stamps = pd.to_datetime(start_ms[first], unit="ms").strftime("%Y%m%dT%H%M%S")
    names = [f"{loc_names[loc_codes[i]]}-{s}" for i, s in zip(first, stamps)]
    return rec, names


def _read_csv(path: Path, report: ReadReport, options) -> Tracks:
    table = read_text_table(path, None, header=True, sep=",")
    table = table.rename(columns=_match_header(list(table.columns), path))
    table = table.rename(columns={"v_length": "v_Length"})
    lines = np.arange(2, len(table) + 2)
    check_numeric(table, path, lines, [c for c in NGSIM_TO_TRACKS if c in table] + ["Global_Time"])
    report.rows_read[str(path)] = len(table)
    frame_id = table["Frame_ID"].to_numpy(np.float64)
    start = table["Global_Time"].to_numpy(np.float64) - NGSIM_FRAME_MS * frame_id
    location = table["Location"].astype(str).to_numpy()
    bad = ~np.isfinite(start)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise UserError(f"{path}: line {lines[i]}: column Global_Time or Frame_ID is missing")
    rec, names = _period_ids(location, start)
    return _convert(table, lines, str(path), rec, names, report, options)


def _read_mat(path: Path, report: ReadReport, options) -> Tracks:
    variables = load_variables(path)
    if MAT_VARIABLE not in variables:
        hint = "; a published traj/tracks set is --format mat" if "traj" in variables else ""
        raise UserError(
            f"{path}: no variable {MAT_VARIABLE!r} with the 18 NGSIM raw columns "
            f"(variables: {', '.join(sorted(variables))}){hint}"
        )
    data = np.asarray(variables[MAT_VARIABLE], dtype=np.float64)
    if data.ndim != 2 or data.shape[1] != len(NGSIM_RAW_COLUMNS):
        raise UserError(
            f"{path}: variable {MAT_VARIABLE!r} is {data.shape}, expected (rows, "
            f"{len(NGSIM_RAW_COLUMNS)}) in NGSIM raw column order"
        )
    table = pd.DataFrame(data, columns=list(NGSIM_RAW_COLUMNS))
    report.rows_read[str(path)] = len(table)
    lines = np.arange(1, len(table) + 1)  # matrix row numbers
    rec = np.zeros(len(table), np.int32)
    return _convert(table, lines, str(path), rec, [path.stem], report, options)


def read_ngsim(path: Path, report: ReadReport, options) -> Tracks:
    """Read one NGSIM file (any of the three layouts) into validated :class:`Tracks`."""
    kind = detect(path)
    reader = {"raw": _read_raw, "csv": _read_csv, "mat": _read_mat}[kind]
    return reader(path, report, options)
