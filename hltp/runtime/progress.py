"""The one progress-bar factory of every long command.

On a terminal a bar redraws in place (tqdm). Written to a file or a CI log a
redrawing bar is hundreds of ``\\r`` frames on one line, so there the factory
prints one plain line every :data:`LOG_INTERVAL_S` seconds and one when the bar
closes. ``enabled=False`` (a command's ``--no-progress``) or the environment
variable ``TQDM_DISABLE`` (set and not ``0``/``false``) turns bars off.

>>> import io
>>> out = io.StringIO()
>>> with progress(total=3, desc="demo", unit="step", stream=out) as bar:
...     bar.update(3)
>>> out.getvalue().startswith("demo: 3/3 step (100%)")
True
"""

from __future__ import annotations

import os
import sys
import time
from typing import IO, Any, Iterable

LOG_INTERVAL_S = 10.0


def disabled_by_env() -> bool:
    """Whether ``TQDM_DISABLE`` asks for no bars."""
    value = os.environ.get("TQDM_DISABLE", "")
    return value.strip().lower() not in ("", "0", "false", "no")


class _NoBar:
    """Accepts a bar's calls and does nothing; iterates ``iterable`` unchanged."""

    def __init__(self, iterable: Iterable | None = None) -> None:
        self.iterable = iterable

    def __iter__(self):
        return iter(self.iterable)

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, **values: Any) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LineBar(_NoBar):
    """A bar for files and logs: one line every ``interval`` seconds and one at the end."""

    def __init__(self, iterable: Iterable | None = None, *, total: int | None = None, desc: str = "",
                 unit: str = "it", initial: int = 0, stream: IO[str] | None = None,
                 interval: float = LOG_INTERVAL_S, **_ignored: Any) -> None:
        super().__init__(iterable)
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)
        self.total, self.desc, self.unit, self.n = total, desc, unit, initial
        self.stream, self.interval = stream or sys.stderr, interval
        self.start = self.last = time.monotonic()
        self.postfix = ""
        self.closed = False

    def __iter__(self):
        for item in self.iterable:
            yield item
            self.update(1)

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if now - self.last >= self.interval:
            self.last = now
            self._line(now)

    def set_postfix(self, **values: Any) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def _line(self, now: float) -> None:
        done = f"{self.n}/{self.total}" if self.total else f"{self.n}"
        pct = f" ({100 * self.n / self.total:.0f}%)" if self.total else ""
        elapsed = now - self.start
        rate = f", {self.n / elapsed:.3g} {self.unit}/s" if elapsed > 0 else ""
        tail = f", {self.postfix}" if self.postfix else ""
        self.stream.write(f"{self.desc}: {done} {self.unit}{pct} [{elapsed:.0f} s{rate}{tail}]\n")
        self.stream.flush()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._line(time.monotonic())


def progress(iterable: Iterable | None = None, *, total: int | None = None, desc: str = "",
             unit: str = "it", enabled: bool = True, initial: int = 0, unit_scale: bool = False,
             leave: bool = False, stream: IO[str] | None = None):
    """A bar over ``iterable`` or up to ``total``: tqdm on a terminal, :class:`LineBar`
    elsewhere, a no-op when ``enabled`` is false or ``TQDM_DISABLE`` is set."""
    if not enabled or disabled_by_env():
        return _NoBar(iterable)
    stream = stream or sys.stderr
    if not (hasattr(stream, "isatty") and stream.isatty()):
        return LineBar(iterable, total=total, desc=desc, unit=unit, initial=initial, stream=stream)
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, initial=initial, unit_scale=unit_scale,
                leave=leave, file=stream)


def write(line: str) -> None:
    """Print ``line`` on stdout without breaking a bar that is drawing on the terminal."""
    if sys.stderr.isatty():
        from tqdm import tqdm

        tqdm.write(line)
    else:
        print(line, flush=True)
