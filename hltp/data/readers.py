"""Format dispatch: files or folders of any supported format -> one :class:`ReadResult`.

Every format accepts files and folders (searched recursively for the
suffixes in :data:`FORMATS`). What becomes a recording (vehicle ids are
unique within one):

* ``ngsim``: the file (raw text, .mat) or (Location, 15-min period) (25-col CSV);
* ``highd``: each driving direction of each ``NN`` recording;
* ``mat``: each dataset id ``ds`` of each file (``TrainSet-ds1``, ...);
* ``csv``: the period when ``frame=`` and ``time=`` are mapped, else a folder
  of one-vehicle files together, else each file.

>>> ReadOptions().max_speed_mps
75.0
>>> sorted(FORMATS)
['csv', 'highd', 'mat', 'ngsim']
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from hltp.data.schema import PresetSamples, ReadReport, ReadResult, Tracks
from hltp.errors import UserError

# The fixed units of formats that define them (an explicit --units must agree).
NATIVE_UNITS = {"ngsim": "ft", "highd": "m"}
# Which files a folder contributes, per format.
FORMATS = {
    "ngsim": (".txt", ".csv", ".mat"),
    "highd": ("_tracks.csv",),
    "mat": (".mat",),
    "csv": (".csv", ".parquet", ".pq"),
}


def _opt(default, metavar: str | None, help: str):
    """A ``ReadOptions`` field whose ``hltp prepare`` flag shows ``metavar`` and ``help``."""
    return field(default=default, metadata={"metavar": metavar, "help": help})


@dataclass
class ReadOptions:
    """How to read the inputs (the ``hltp prepare`` reading flags; help text in the metadata)."""

    columns: str = _opt("", "KEY=COLUMN,...", (
        "csv: which file column holds each quantity; required id, x (lateral), y "
        "(longitudinal) and time or frame; optional v, a, lane, length, width, class; "
        "e.g. id=Vehicle_ID,time=Global_Time,x=local_x(m),y=local_y(m)"))
    units: str | None = _opt(None, "{m,ft}", (
        "units of positions, sizes, speeds and accelerations: csv default m, mat default ft; "
        "ngsim is always ft, highd always m"))
    time_unit: str = _opt("s", "{s,ms}", (
        "csv: unit of the time column, seconds (default) or milliseconds (NGSIM Global_Time)"))
    lane_width: float | None = _opt(None, "METRES", (
        "csv without a lane column: infer lane = floor(x / W) + 1 from the lateral "
        "position x in metres (also with --units ft), e.g. 3.7; without it lanes are "
        "unknown and samples have no grid neighbours"))
    resample: bool = _opt(False, None, (
        "csv: interpolate times off the 10 Hz grid onto it instead of stopping with an error "
        "(off by default)"))
    max_lane: int | None = _opt(None, "LANE", (
        "clip lane ids above this to it, e.g. 6 for US-101 as CS-LSTM does (lanes 6-8 are "
        "the auxiliary lane and ramps); default keeps all lanes"))
    max_speed_mps: float = _opt(75.0, "M/S", (
        "reject rows whose speed or position jump exceeds this, in m/s (default 75 = 270 km/h)"))
    max_gap_s: float = _opt(60.0, "SECONDS", (
        "csv: a vehicle id seen again after more than this many seconds is an error (ids "
        "restarting in one recording; map frame= or split the files); default 60"))
    progress: bool = _opt(False, None, "a progress bar over the files")

    def __post_init__(self) -> None:
        if self.units not in (None, "m", "ft"):
            raise UserError(f"--units must be m or ft, got {self.units!r}")
        if self.time_unit not in ("s", "ms"):
            raise UserError(f"--time-unit must be s or ms, got {self.time_unit!r}")
        if self.max_lane is not None and self.max_lane < 1:
            raise UserError(f"--max-lane must be >= 1, got {self.max_lane}")
        if self.lane_width is not None and not self.lane_width > 0:
            raise UserError(f"--lane-width must be > 0, got {self.lane_width}")
        if not self.max_speed_mps > 0:
            raise UserError(f"--max-speed-mps must be > 0, got {self.max_speed_mps}")
        if not self.max_gap_s > 0:
            raise UserError(f"--max-gap-s must be > 0, got {self.max_gap_s}")


def expand_inputs(fmt: str, paths: Iterable[str | Path]) -> list[Path]:
    """Files named directly, plus the matching files inside each folder (sorted, recursive)."""
    suffixes = FORMATS[fmt]
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(f for f in p.rglob("*")
                           if f.is_file() and f.name.lower().endswith(suffixes))
            if not found:
                raise UserError(f"{p}: folder holds no {fmt} files ({', '.join(suffixes)})")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise UserError(f"{p}: no such file or folder")
    if not out:
        raise UserError(f"no input files given for format {fmt}")
    return list(dict.fromkeys(out))


def _progress(items: list[Path], options: ReadOptions, fmt: str):
    if not options.progress:
        return items
    from hltp.progress import progress

    return progress(items, desc=f"read {fmt}", unit="file")


def _merge_presets(parts: list[tuple[int, PresetSamples]]) -> PresetSamples | None:
    import numpy as np

    if not parts:
        return None
    n_lon = max(p.n_lon for _, p in parts)
    return PresetSamples(
        recording=np.concatenate([p.recording + off for off, p in parts]),
        vehicle=np.concatenate([p.vehicle for _, p in parts]),
        frame=np.concatenate([p.frame for _, p in parts]),
        lat=np.concatenate([p.lat for _, p in parts]),
        lon=np.concatenate([p.lon for _, p in parts]),
        grid=np.concatenate([p.grid for _, p in parts]),
        n_lon=n_lon,
    )


def read_inputs(fmt: str, paths: Iterable[str | Path], options: ReadOptions | None = None
                ) -> ReadResult:
    """Read every input of format ``fmt`` (``ngsim``, ``highd``, ``mat``, ``csv``)."""
    if fmt not in FORMATS:
        raise UserError(f"unknown format {fmt!r} (known: {', '.join(sorted(FORMATS))})")
    options = options or ReadOptions()
    native = NATIVE_UNITS.get(fmt)
    if native and options.units not in (None, native):
        raise UserError(f"--units {options.units}: {fmt} files are always in {native} "
                        f"(--units applies to csv and mat)")
    if options.columns and fmt != "csv":
        raise UserError(f"--columns applies to --format csv only, not {fmt}")
    files = expand_inputs(fmt, paths)
    report = ReadReport()
    if fmt == "csv":
        from hltp.data.csv import read_csv_tracks

        tracks = read_csv_tracks(files, report, options)
        return ReadResult(tracks, report)
    if fmt == "highd":
        from hltp.data.highd import read_highd

        return ReadResult(read_highd(files, report, options), report)
    parts: list[Tracks] = []
    presets: list[tuple[int, PresetSamples]] = []
    offset = 0
    for path in _progress(files, options, fmt):
        if fmt == "ngsim":
            from hltp.data.ngsim import read_ngsim

            part = read_ngsim(path, report, options)
        else:
            from hltp.data.mat import read_mat

            part, preset = read_mat(path, report, options)
            presets.append((offset, preset))
        parts.append(part)
        offset += len(part.recordings)
    return ReadResult(Tracks.concat(parts), report, _merge_presets(presets))
