"""Reading delimited text tables fast (pandas' C parser), with file/line/column errors.

Every text reader goes through :func:`read_text_table` so that empty files,
truncated last lines, ragged rows and non-numeric cells give one-line
:class:`UserError` messages that name the file, the line and the column.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from hltp.errors import UserError

TAIL_BYTES = 1 << 16
RAGGED = re.compile(r"Expected (?P<want>\d+) fields in line (?P<line>\d+), saw (?P<got>\d+)")


def _last_line(path: Path) -> tuple[bytes, bool]:
    """The file's last non-empty line and whether the file ends with a newline."""
    with open(path, "rb") as fh:
        fh.seek(0, 2)
        size = fh.tell()
        fh.seek(max(0, size - TAIL_BYTES))
        tail = fh.read()
    lines = [ln for ln in tail.splitlines() if ln.strip()]
    return (lines[-1] if lines else b""), tail.endswith((b"\n", b"\r"))


def _fields(line: bytes, sep: str | None) -> int:
    return len(line.split()) if sep is None else len(line.split(sep.encode()))


def read_text_table(path: Path, names: Sequence[str] | None, *, header: bool,
                    sep: str | None = None) -> pd.DataFrame:
    """Read a table; ``sep=None`` means runs of whitespace (NGSIM raw text).

    ``names`` (headerless files) fixes the expected number of columns; with a
    header the header row does. A last line with fewer fields than expected is
    reported as a truncated file (all columns are parsed, so that a row with
    too many fields is reported too).
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise UserError(f"{path}: empty file")
    kw = {"sep": r"\s+"} if sep is None else {"sep": sep}
    try:
        if header:
            table = pd.read_csv(path, engine="c", low_memory=False, **kw)
        else:
            table = pd.read_csv(path, engine="c", header=None, names=list(names),
                                low_memory=False, **kw)
    except pd.errors.EmptyDataError:
        raise UserError(f"{path}: empty file") from None
    except pd.errors.ParserError as e:
        m = RAGGED.search(str(e))
        if m:
            raise UserError(f"{path}: line {m['line']}: expected {m['want']} columns, "
                            f"found {m['got']}") from None
        raise UserError(f"{path}: {str(e).strip().splitlines()[-1]}") from None
    except UnicodeDecodeError as e:
        raise UserError(f"{path}: not a text table ({e.reason} at byte {e.start})") from None
    if len(table) == 0:
        raise UserError(f"{path}: no data rows")
    all_names = list(table.columns) if header else list(names)
    last, _ = _last_line(path)
    found = _fields(last, sep)
    if found < len(all_names):
        line = len(table) + (1 if header else 0)
        raise UserError(
            f"{path}: line {line}: truncated file: the last line has {found} of "
            f"{len(all_names)} columns (column {all_names[found]} is missing)"
        )
    return table


def check_numeric(table: pd.DataFrame, path: Path, lines: np.ndarray,
                  columns: Sequence[str]) -> None:
    """Raise on the first cell of ``columns`` that is not a number (empty cells are NaN)."""
    for col in columns:
        s = table[col]
        if s.dtype.kind in "biuf":
            continue
        num = pd.to_numeric(s, errors="coerce")
        bad = num.isna().to_numpy() & s.notna().to_numpy()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise UserError(f"{path}: line {lines[i]}: column {col}: {s.iloc[i]!r} is not a number")
        table[col] = num
