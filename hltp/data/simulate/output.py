"""Turn a :class:`~hltp.data.simulate.traffic.SimulationResult` into an NGSIM raw file and a summary.

The file is NGSIM's original ``trajectories-*.txt``: whitespace-separated, no
header, the 18 columns of :data:`hltp.data.schema.NGSIM_RAW_COLUMNS`, feet,
ft/s, ft/s^2, 10 Hz frames, rows sorted by (Vehicle_ID, Frame_ID). Conventions:

* ``Local_X`` / ``Local_Y``: lateral centre and front bumper, with the
  simulated measurement noise added (the only noisy columns);
  ``Global_X`` / ``Global_Y`` are the same point shifted to a fixed origin
  (the simulated road is straight, so no rotation);
* ``v_Vel`` is the speed at the frame's instant: the central difference of
  the true positions ``(y[k+1] - y[k-1]) / 0.2 s`` up to ``dt/4`` times the
  change in acceleration; ``v_Acc`` is the mean of the accelerations over the
  two adjacent frame intervals, exactly ``(v[k+1] - v[k-1]) / 0.2 s`` and
  ``(y[k+1] - 2 y[k] + y[k-1]) / 0.01 s^2``;
* ``Lane_ID`` from the true lateral position (1 = leftmost; the acceleration
  lane has the highest id); ``Preceding`` / ``Following`` the nearest vehicles
  ahead / behind in the same Lane_ID at that frame (0 = none);
  ``Space_Headway`` front-to-front distance to the preceding vehicle and
  ``Time_Headway`` = Space_Headway / v_Vel, both 0 without a preceding vehicle
  and Time_Headway 9999.99 for a standing vehicle, as in NGSIM.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from hltp.config import to_dict
from hltp.data.cache import check_output_folder, make_folder
from hltp.data.samples import SampleConfig
from hltp.data.scene import KMH, VisualPoolingConfig
from hltp.data.schema import FRAME_PERIOD_S, FT, NGSIM_RAW_COLUMNS
from hltp.data.simulate.traffic import SimulationConfig, SimulationResult, simulate, total_steps
from hltp.io import atomic_open, atomic_write_json
from hltp.runtime.progress import progress as progress_bar

GLOBAL_ORIGIN_FT = (6_451_000.0, 1_873_000.0)  # Global_X, Global_Y of Local (0, 0)
STANDING_TIME_HEADWAY = 9999.99
# The summary counts rows per visual-pooling speed band and full sample windows
# with the pipeline's own defaults, so the two can never drift apart.
SPEED_BANDS_KMH = VisualPoolingConfig().speed_thresholds_kmh  # 0/30/60/90 km/h
HISTORY_FRAMES = SampleConfig().hist_frames                   # 30: 3 s at 10 Hz before the present
FUTURE_FRAMES = SampleConfig().fut_frames                     # 50: 5 s at 10 Hz after it

# printf format per column, in NGSIM_RAW_COLUMNS order.
_FORMATS = {
    "Vehicle_ID": "%d", "Frame_ID": "%d", "Total_Frames": "%d", "Global_Time": "%d",
    "Local_X": "%.3f", "Local_Y": "%.3f", "Global_X": "%.3f", "Global_Y": "%.3f",
    "v_Length": "%.1f", "v_Width": "%.1f", "v_Class": "%d", "v_Vel": "%.2f", "v_Acc": "%.2f",
    "Lane_ID": "%d", "Preceding": "%d", "Following": "%d",
    "Space_Headway": "%.2f", "Time_Headway": "%.2f",
}
_ROW_FORMAT = " ".join(_FORMATS[c] for c in NGSIM_RAW_COLUMNS) + "\n"
_CHUNK_ROWS = 20_000


def _neighbours(frame, lane, y) -> tuple[np.ndarray, np.ndarray]:
    """Row index of the vehicle ahead and behind in the same frame and lane (-1 = none)."""
    order = np.lexsort((y, lane, frame))
    same = (frame[order][1:] == frame[order][:-1]) & (lane[order][1:] == lane[order][:-1])
    ahead = np.full(len(y), -1)
    behind = np.full(len(y), -1)
    ahead[order[:-1][same]] = order[1:][same]
    behind[order[1:][same]] = order[:-1][same]
    return ahead, behind


def ngsim_columns(result: SimulationResult) -> dict[str, np.ndarray]:
    """The 18 NGSIM raw columns (feet, ft/s), rows sorted by (Vehicle_ID, Frame_ID)."""
    cfg = result.config
    order = np.lexsort((result.frame, result.vid))
    vid, frame = result.vid[order], result.frame[order]
    y, v, a, lane = result.y[order], result.v[order], result.a[order], result.lane[order]
    x = result.x[order]
    noise = result.noise[order]
    first = np.append(True, vid[1:] != vid[:-1])
    a_prev = np.where(first, a, np.roll(a, 1))
    ahead, behind = _neighbours(frame, lane, y)
    has_ahead = ahead >= 0
    space = np.where(has_ahead, y[ahead] - y, 0.0) / FT
    v_ft = v / FT
    with np.errstate(divide="ignore", invalid="ignore"):
        time_headway = np.where(v_ft > 0, space / v_ft, STANDING_TIME_HEADWAY)
    time_headway = np.where(has_ahead, time_headway, 0.0)
    ids, counts = np.unique(vid, return_counts=True)
    local_x = (x + noise[:, 0]) / FT
    local_y = (y + noise[:, 1]) / FT
    return {
        "Vehicle_ID": vid,
        "Frame_ID": frame + cfg.first_frame,
        "Total_Frames": np.repeat(counts, counts),
        "Global_Time": cfg.start_time_ms + frame * int(round(FRAME_PERIOD_S * 1000)),
        "Local_X": local_x,
        "Local_Y": local_y,
        "Global_X": local_x + GLOBAL_ORIGIN_FT[0],
        "Global_Y": local_y + GLOBAL_ORIGIN_FT[1],
        "v_Length": result.length[vid] / FT,
        "v_Width": result.width[vid] / FT,
        "v_Class": result.v_class[vid],
        "v_Vel": v_ft,
        "v_Acc": 0.5 * (a + a_prev) / FT,
        "Lane_ID": lane,
        "Preceding": np.where(has_ahead, vid[ahead], 0),
        "Following": np.where(behind >= 0, vid[behind], 0),
        "Space_Headway": space,
        "Time_Headway": time_headway,
    }


def write_ngsim(columns: dict[str, np.ndarray], path: str | Path,
                progress: Callable[[int], None] | None = None) -> None:
    """Write NGSIM raw text atomically (fixed decimals, so the bytes depend only on the values).

    ``progress(n)`` is called with the number of rows written after each chunk.
    """
    table = np.column_stack([np.asarray(columns[c], dtype=np.float64) for c in NGSIM_RAW_COLUMNS])
    integer = [i for i, c in enumerate(NGSIM_RAW_COLUMNS) if _FORMATS[c] == "%d"]
    with atomic_open(path, "w") as f:
        for start in range(0, len(table), _CHUNK_ROWS):
            block = table[start:start + _CHUNK_ROWS].astype(object)  # (rows, 18)
            block[:, integer] = block[:, integer].astype(np.int64)
            f.write((_ROW_FORMAT * len(block)) % tuple(block.ravel()))
            if progress is not None:
                progress(len(block))


def summarize(result: SimulationResult, columns: dict[str, np.ndarray]) -> dict:
    """Counts that describe a simulated recording (written beside it as JSON)."""
    kmh = result.v / KMH
    edges = list(SPEED_BANDS_KMH) + [np.inf]
    hist, _ = np.histogram(kmh, edges)
    names = [f"{int(lo)}-{int(hi)}" for lo, hi in zip(SPEED_BANDS_KMH[:-1], SPEED_BANDS_KMH[1:])]
    names.append(f">{int(SPEED_BANDS_KMH[-1])}")
    _, frames_per_vehicle = np.unique(result.vid, return_counts=True)
    windows = np.maximum(frames_per_vehicle - HISTORY_FRAMES - FUTURE_FRAMES, 0)
    return {
        "file": result.config.file_name(),
        "vehicles": int(len(frames_per_vehicle)),
        "rows": int(len(result.vid)),
        "frames": int(result.frame.max() + 1) if len(result.frame) else 0,
        "minutes": result.config.minutes,
        "lanes": result.config.lanes,
        "lane_changes": dict(result.lane_changes),
        "rows_per_lane": {str(int(k)): int(n) for k, n in
                          zip(*np.unique(columns["Lane_ID"], return_counts=True))},
        "speed_band_rows_kmh": dict(zip(names, map(int, hist))),
        "full_window_frames": int(windows.sum()),  # frames with 3 s history and 5 s future
        "config": to_dict(result.config),
    }


def write_simulation(result: SimulationResult, out_dir: str | Path,
                     progress: Callable[[int], None] | None = None) -> tuple[Path, Path, dict]:
    """Write ``trajectories-<name>.txt`` and its ``.summary.json``; return both paths and the summary."""
    out_dir = Path(out_dir)
    path = out_dir / result.config.file_name()
    columns = ngsim_columns(result)
    write_ngsim(columns, path, progress)
    summary = summarize(result, columns)
    summary_path = path.with_suffix(".summary.json")
    atomic_write_json(summary_path, summary)
    return path, summary_path, summary


def simulate_to_folder(cfg: SimulationConfig, out_dir: str | Path,
                       progress: bool = False) -> tuple[Path, Path, dict]:
    """Simulate ``cfg`` (with a progress bar if ``progress``) and write it into ``out_dir``."""
    check_output_folder(Path(out_dir))
    make_folder(Path(out_dir))
    if not progress:
        return write_simulation(simulate(cfg), out_dir)
    with progress_bar(total=total_steps(cfg), desc="simulate", unit="step") as bar:
        result = simulate(cfg, bar.update)
    with progress_bar(total=len(result.vid), desc="write", unit="row", unit_scale=True) as bar:
        return write_simulation(result, out_dir, bar.update)
