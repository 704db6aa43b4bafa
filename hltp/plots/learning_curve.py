"""The learning-curve figure: RMSE at 5 s against the share of real training vehicles."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hltp.plots.figures import _mean_std, _pyplot, save_figure


def plot_learning_curve(series: dict[str, dict[float, list[float]]], cv: float, out: str | Path, *,
                        title: str) -> Path:
    """One line per recipe (mean ± std over seeds per fraction) and constant velocity's level."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, by_fraction in series.items():
        fractions = sorted(by_fraction)
        mean, std = _mean_std(np.asarray([by_fraction[f] for f in fractions]).T)  # (seeds, fractions)
        x = 100 * np.asarray(fractions)
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=name)
    ax.axhline(cv, color="0.4", linestyle="--", label="constant velocity")
    ax.set_xlabel("real training vehicles (%)")
    ax.set_ylabel("RMSE at 5 s (m)")
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=8)
    return save_figure(fig, out, also=("svg",))
