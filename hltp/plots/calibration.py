"""The calibration figure of ``hltp simulate --like``: simulated against real, statistic by statistic."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hltp.plots.figures import _pyplot, save_figure

# statistic -> (panel title, x tick labels)
PANELS = {
    "speed_q": ("speed quantile (m/s)", ["5%", "25%", "50%", "75%", "95%"]),
    "cv_rmse": ("constant-velocity RMSE (m)", ["1 s", "2 s", "3 s", "4 s", "5 s"]),
    "headway_q": ("time headway quantile (s)", ["25%", "50%", "75%"]),
    "scalars": ("rates and shares", None),
}
SCALARS = {"lc_per_veh_km": "lane changes / veh-km", "lc_left_share": "left share",
           "brake_share": "brake share", "acc_spread": "acc. 90% range / 10 (m/s²)"}


def plot_calibration(rows: list[dict[str, Any]], out: str | Path, *, title: str) -> Path:
    """Bars of each statistic of :func:`hltp.data.simulate.calibrate.compare`'s ``rows``."""
    plt = _pyplot()
    by_name = {r["statistic"]: r for r in rows}
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.6))
    for ax, (name, (label, ticks)) in zip(axes, PANELS.items()):
        if name == "scalars":
            names = [k for k in SCALARS if k in by_name]
            scale = [0.1 if k == "acc_spread" else 1.0 for k in names]
            sim = [by_name[k]["sim"][0] * f for k, f in zip(names, scale)]
            real = [by_name[k]["real"][0] * f for k, f in zip(names, scale)]
            ticks = [SCALARS[k] for k in names]
        elif name in by_name:
            sim, real = by_name[name]["sim"], by_name[name]["real"]
        else:
            ax.set_visible(False)
            continue
        x = np.arange(len(sim))
        ax.bar(x - 0.2, real, 0.4, label="real", color="0.35")
        ax.bar(x + 0.2, sim, 0.4, label="simulated", color="tab:orange")
        ax.set_xticks(x, ticks, rotation=30 if name == "scalars" else 0, ha="right" if name == "scalars" else "center",
                      fontsize=8)
        ax.set_title(label, fontsize=9)
    axes[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, out, also=("svg",))
