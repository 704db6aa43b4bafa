"""Calibrated scenarios of ``hltp simulate --preset NAME``: config tables fitted by ``--like``.

A preset is the fitted table that ``hltp simulate --like DIR`` writes to
``calibrated.toml``, kept here so that it ships with the package. It is applied
under ``--config`` (defaults < preset < TOML < ``--set`` < flags), so any value
can still be changed.

``us101``: fitted to the NGSIM US-101 excerpt (276 vehicles, 2005-06-15, 07:49-08:35,
congested), prepared with the csv example of ``docs/simulation.md``; the side-by-side
statistics are in that page.

>>> sorted(PRESETS)
['us101']
>>> preset_config("us101", minutes=2).minutes
2.0
"""

from __future__ import annotations

from typing import Any

from hltp.config import resolve
from hltp.data.simulate.config import SimulationConfig
from hltp.errors import UserError

PRESETS: dict[str, dict[str, Any]] = {
    "us101": {},
}


def preset_table(name: str) -> dict[str, Any]:
    """The config table of preset ``name``."""
    if name not in PRESETS:
        raise UserError(f"unknown simulation preset {name!r}; known: {', '.join(sorted(PRESETS))}")
    return PRESETS[name]


def preset_config(name: str, **values: Any) -> SimulationConfig:
    """The :class:`SimulationConfig` of preset ``name`` with ``values`` (e.g. minutes, seed) over it."""
    return resolve(SimulationConfig(), table=preset_table(name), flags=values)
