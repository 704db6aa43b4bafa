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
    # Searched by hltp.data.simulate.calibrate on two pooled 10-minute recordings (seeds 11-12)
    # over nine parameters, from a start picked by hand from probes (loss 2.74), then refined
    # by hand on two 30-minute recordings (seeds 7 and 1): the tracking drift replaces the
    # position noise, and the demand swing and desired speeds move so that jams form in every
    # demand cycle, not in some seeds only. The record is results/simulation/us101/.
    "us101": {
        "inflow_veh_h_lane": 1050.0,
        "demand_swing": 0.37,
        "bottleneck_speed_kmh": 45.0,
        "decision_interval_s": 1.6632,
        "keep_right_bias": 0.09944,
        "noise_ft": 0.0,
        "track_drift_ft": 2.45,
        "track_drift_tau_s": 1.35,
        "acc_noise_mps2": 0.6,
        "acc_noise_tau_s": 1.0,
        "drivers": {
            "car_speed_kmh": [72.0, 14.0],
            "truck_speed_kmh": [57.0, 5.0],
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
