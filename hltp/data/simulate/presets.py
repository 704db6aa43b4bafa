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
    # Found by the search of hltp.data.simulate.calibrate (loss 5.07), in two legs: from the
    # defaults without the drivers' acceleration error, then from that fit with it at 0.8.
    "us101": {
        "inflow_veh_h_lane": 1050.0,
        "decision_interval_s": 1.4,
        "keep_right_bias": 0.09944,
        "noise_ft": 0.1125,
        "noise_tau_s": 0.80325,
        "acc_noise_mps2": 0.8,
        "acc_noise_tau_s": 1.0,
        "drivers": {
            "car_speed_kmh": [75.484, 12.738],
            "truck_speed_kmh": [59.309, 4.549],
            "car_time_gap_s": [1.069, 1.869],
            "car_max_acc": [1.3334, 2.6668],
            "comfortable_decel": [2.0001, 3.3335],
        },
    },
}


def preset_table(name: str) -> dict[str, Any]:
    """The config table of preset ``name``."""
    if name not in PRESETS:
        raise UserError(f"unknown simulation preset {name!r}; known: {', '.join(sorted(PRESETS))}")
    return PRESETS[name]


def preset_config(name: str, **values: Any) -> SimulationConfig:
    """The :class:`SimulationConfig` of preset ``name`` with ``values`` (e.g. minutes, seed) over it."""
    return resolve(SimulationConfig(), table=preset_table(name), flags=values)
