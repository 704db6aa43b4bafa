"""Format dispatch: files or folders of any supported format -> one :class:`ReadResult`.

Every format accepts files and folders (searched recursively for the
suffixes in :data:`FORMATS`). What becomes a recording (vehicle ids are
unique within one):

* ``ngsim``: the file (raw text, .mat) or (Location, 15-min period) (25-col CSV);
* ``highd``: each driving direction of each ``NN`` recording;
* ``mat``: each dataset id ``ds`` of each file (``TrainSet-ds1``, ...);
* ``csv``: the period when ``frame=`` and ``time=`` are mapped, else a folder
  of one-vehicle files together, else each file.

>>> sorted(FORMATS)
['csv', 'highd', 'mat', 'ngsim']
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

from hltp.data.readers.csv import read_csv_tracks
from hltp.data.readers.highd import read_highd
from hltp.data.readers.mat import read_mat
from hltp.data.readers.ngsim import read_ngsim
from hltp.data.readers.options import ReadOptions
from hltp.data.schema import PresetSamples, ReadReport, ReadResult, Tracks
from hltp.errors import UserError
from hltp.runtime.progress import progress

# The fixed units of formats that define them (an explicit --units must agree).
NATIVE_UNITS = {"ngsim": "ft", "highd": "m"}
# Which files a folder contributes, per format.
FORMATS = {
    "ngsim": (".txt", ".csv", ".mat"),
    "highd": ("_tracks.csv",),
    "mat": (".mat",),
    "csv": (".csv", ".parquet", ".pq"),
}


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
    return progress(items, desc=f"read {fmt}", unit="file")


def _merge_presets(parts: list[tuple[int, PresetSamples]]) -> PresetSamples | None:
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
        tracks = read_csv_tracks(files, report, options)
        return ReadResult(tracks, report)
    if fmt == "highd":
        return ReadResult(read_highd(files, report, options), report)
    parts: list[Tracks] = []
    presets: list[tuple[int, PresetSamples]] = []
    offset = 0
    for path in _progress(files, options, fmt):
        if fmt == "ngsim":
            part = read_ngsim(path, report, options)
        else:
            part, preset = read_mat(path, report, options)
            presets.append((offset, preset))
        parts.append(part)
        offset += len(part.recordings)
    return ReadResult(Tracks.concat(parts), report, _merge_presets(presets))
