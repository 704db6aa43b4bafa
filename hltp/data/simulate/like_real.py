"""Write a simulation as a real CSV dataset was written, to prepare it the same way.

A real CSV excerpt without speed, acceleration or lane columns (the US-101 one) gets its
speeds from positions and its lanes from ``--lane-width``; a simulation read through
NGSIM's ``v_Vel``/``v_Acc``/``Lane_ID`` would give a model smoother inputs than it meets
in the real data. :func:`prepare_like` writes the simulated rows as a CSV with the real
dataset's own column names and units (:func:`write_like`), to be prepared with the real
dataset's reading options (:func:`csv_options`), so pretraining and fine-tuning see
inputs made the same way. A real dataset of another format, or a CSV with more than id,
time/frame, x and y, keeps NGSIM's reading (:func:`csv_options` is None).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hltp.config import from_dict
from hltp.data.cache import read_manifest
from hltp.data.readers.csv import parse_columns
from hltp.data.readers.options import ReadOptions
from hltp.data.schema import FRAME_PERIOD_S, FT
from hltp.data.simulate.traffic import SimulationResult
from hltp.io import atomic_open

POSITION_ONLY = {"id", "time", "frame", "x", "y"}


def csv_options(real: str | Path) -> ReadOptions | None:
    """The reading options of a CSV-prepared dataset with positions only; None otherwise."""
    manifest = read_manifest(Path(real))
    config = (manifest or {}).get("config", {})
    if config.get("input_format") != "csv":
        return None
    options = from_dict(ReadOptions, config["read"])
    return options if set(parse_columns(options.columns)) <= POSITION_ONLY else None


def write_like(result: SimulationResult, path: Path, options: ReadOptions) -> None:
    """The measured rows (noise added) as a CSV with ``options``' columns and units."""
    cols = parse_columns(options.columns)
    scale = FT if options.units == "ft" else 1.0
    order = np.lexsort((result.frame, result.vid))
    frame = result.frame[order]
    seconds = frame * FRAME_PERIOD_S + result.config.start_time_ms / 1000
    values = {"id": result.vid[order], "frame": frame + result.config.first_frame,
              "time": seconds * (1000 if options.time_unit == "ms" else 1),
              "x": (result.x[order] + result.noise[order, 0]) / scale,
              "y": (result.y[order] + result.noise[order, 1]) / scale}
    formats = {"id": "%d", "frame": "%d", "time": "%.3f", "x": "%.4f", "y": "%.4f"}
    keys = list(cols)
    table = np.column_stack([values[k] for k in keys])
    with atomic_open(path, "w") as f:
        f.write(",".join(cols[k] for k in keys) + "\n")
        np.savetxt(f, table, fmt=[formats[k] for k in keys], delimiter=",")
