"""PNG figures: training curves and predicted vs true trajectories with the mixture heat map.

Matplotlib runs on the non-interactive Agg backend (no display needed). In the
trajectory figure the driving direction (y, longitudinal) is horizontal and x
(lateral, positive to the right of the driving direction) points down, as seen
from above; the heat map is the Gaussian-mixture density of the prediction
summed over the future steps, on a log colour scale.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import torch

from hltp.io import atomic_open
from hltp.density import bivariate_log_prob
from hltp.models.output import Prediction


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, out: str | Path, *, also: tuple[str, ...] = ()) -> Path:
    """Write ``fig`` to ``out`` atomically (format from the suffix, PNG by default) and close it.

    ``also`` names more formats written beside it (``("svg",)``: ``out`` with that suffix).
    """
    plt = _pyplot()
    out = Path(out)
    try:
        fig.tight_layout()
        for path in (out, *(out.with_suffix(f".{fmt}") for fmt in also)):
            with atomic_open(path, "wb") as f:
                fig.savefig(f, format=path.suffix.lstrip(".") or "png", dpi=110)
    finally:
        plt.close(fig)
    return out


def read_metrics_csv(path: str | Path) -> list[dict[str, float]]:
    """Rows of a run's ``metrics.csv`` as floats (empty cells are NaN)."""
    with open(path, newline="") as f:
        return [{k: float(v) if v not in ("", "None") else math.nan for k, v in row.items()}
                for row in csv.DictReader(f)]


def plot_training_curves(runs: dict[str, str | Path], out: str | Path, *, title: str | None = None,
                         also: tuple[str, ...] = ()) -> Path:
    """Train/val loss and validation RMSE (avg, 5 s) per epoch of each run's metrics.csv."""
    plt = _pyplot()
    fig, (ax_loss, ax_rmse) = plt.subplots(1, 2, figsize=(10, 4))
    for name, path in runs.items():
        rows = read_metrics_csv(path)
        epochs = [r["epoch"] for r in rows]
        line, = ax_loss.plot(epochs, [r.get("train_loss", math.nan) for r in rows], "o-", label=f"{name} train")
        ax_loss.plot(epochs, [r.get("val_loss", math.nan) for r in rows], "s--", color=line.get_color(),
                     label=f"{name} val")
        ax_rmse.plot(epochs, [r.get("val_rmse_avg", math.nan) for r in rows], "o-", color=line.get_color(),
                     label=f"{name} avg")
        ax_rmse.plot(epochs, [r.get("val_rmse_5s", math.nan) for r in rows], "s:", color=line.get_color(),
                     label=f"{name} 5 s")
    ax_loss.set(xlabel="epoch", ylabel=f"loss ({_loss_scale(ax_loss)})", title="training objective")
    ax_rmse.set(xlabel="epoch", ylabel="RMSE (m)", title="validation RMSE (most likely mode)")
    for ax in (ax_loss, ax_rmse):
        _integer_epochs(ax)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    return save_figure(fig, out, also=also)


def mixture_density(pred: Prediction, i: int, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """(len(ys), len(xs)) mixture density of sample ``i``, summed over future steps.

    ``xs`` are lateral and ``ys`` longitudinal grid coordinates in metres; the
    density is :func:`hltp.density.bivariate_log_prob`'s, in float64.
    """
    traj = pred.traj[i].detach().double().cpu()  # (M, T_f, 5)
    w = pred.mode_prob[i].detach().double().cpu()  # (M,)
    gx, gy = np.meshgrid(xs, ys)  # (Y, X)
    grid = torch.from_numpy(np.stack([gx, gy], axis=-1)).double()  # (Y, X, 2)
    log_p = bivariate_log_prob(traj[:, :, None, None], grid)  # (M, T_f, Y, X)
    return (w[:, None, None, None] * log_p.exp()).sum((0, 1)).numpy()


def _loss_scale(ax) -> str:
    """Symlog when the plotted losses span more than a decade (early losses can be orders of
    magnitude above late ones, and an NLL may be negative), else linear, whose ticks stay
    readable on a narrow range; returns the scale's name for the axis label."""
    ys = np.abs(np.asarray([y for line in ax.get_lines() for y in line.get_ydata()], dtype=float))
    ys = ys[np.isfinite(ys)]
    if ys.size and ys.max() > 10 * max(ys.min(), 1.0):
        ax.set_yscale("symlog")
        return "symlog"
    return "linear"


def _integer_epochs(ax) -> None:
    """Whole-number epoch ticks: every epoch when few (one epoch too), else a whole-number locator."""
    from matplotlib.ticker import MaxNLocator

    xs = [x for line in ax.get_lines() for x in line.get_xdata()]
    if xs and max(xs) - min(xs) <= 15:
        ax.set_xticks(range(int(min(xs)), int(max(xs)) + 1))
    else:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def _mean_std(per_seed) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(per_seed, dtype=float)  # (seeds, columns)
    return a.mean(0), (a.std(0, ddof=1) if len(a) > 1 else np.zeros(a.shape[1]))


def plot_rmse_horizons(series: dict[str, list[list[float]]], out: str | Path, *, title: str,
                       horizons_s: tuple[float, ...] = (1, 2, 3, 4, 5)) -> Path:
    """RMSE against horizon, one line per model; ``series`` maps a name to per-seed rows
    of RMSE at each horizon (extra columns, e.g. the average, are ignored); bars: seed std."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    n = len(horizons_s)
    for name, per_seed in series.items():
        mean, std = _mean_std([row[:n] for row in per_seed])
        ax.errorbar(horizons_s, mean, yerr=std, marker="o", capsize=3, label=name)
    ax.set(xlabel="prediction horizon (s)", ylabel="RMSE (m)", xticks=list(horizons_s))
    ax.set_title(title, fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, out, also=("svg",))


def plot_missing_curve(series: dict[str, dict[float, list[float]]], out: str | Path, *, title: str) -> Path:
    """Average RMSE against seconds of missing history; ``series``: name -> {t_m: per-seed averages}."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for name, by_tm in series.items():
        tms = sorted(by_tm)
        mean, std = _mean_std(np.asarray([by_tm[t] for t in tms], dtype=float).T)
        ax.errorbar(tms, mean, yerr=std, marker="o", capsize=3, label=name)
    ax.set(xlabel="missing history t_m (s), linearly interpolated", ylabel="average RMSE 1-5 s (m)")
    ax.set_title(title, fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, out, also=("svg",))


# metrics.csv columns of the trajectory and maneuver losses: KDM students log the student's own
# terms as stu_*, teachers and students alone as traj/man.
TRAJ_COLUMNS = ("train_stu_traj", "train_traj")
MAN_COLUMNS = ("train_stu_man", "train_man")
KDM_WEIGHTS = ("train_w_t", "train_w_m", "train_w_s", "train_w_d")


def _column(rows: list[dict[str, float]], names: tuple[str, ...]) -> list[float] | None:
    for name in names:
        if rows and name in rows[0]:
            return [r[name] for r in rows]
    return None


def plot_kdm_curves(runs: dict[str, str | Path], out: str | Path, *, title: str) -> Path:
    """Per epoch: trajectory loss, maneuver loss (each run) and KDM's learned weights 1/(2σ²)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for name, path in runs.items():
        rows = read_metrics_csv(path)
        epochs = [int(r["epoch"]) for r in rows]
        for ax, cols in zip(axes[:2], (TRAJ_COLUMNS, MAN_COLUMNS)):
            values = _column(rows, cols)
            if values is not None:
                ax.plot(epochs, values, "o-", label=name)
        for col in KDM_WEIGHTS:
            if rows and col in rows[0]:
                axes[2].plot(epochs, [r[col] for r in rows], "o-", label=f"{name}: {col[6:]}")
    axes[0].set(ylabel=f"trajectory NLL ({_loss_scale(axes[0])})", title="trajectory loss")
    axes[1].set(ylabel="maneuver loss", title="maneuver loss")
    axes[2].set(ylabel="weight 1/(2σ²)", title="KDM's learned weights")
    if not axes[2].get_lines():
        axes[2].text(0.5, 0.5, "no KDM student among these runs", ha="center", va="center",
                     transform=axes[2].transAxes, fontsize=9, color="0.4")
    for ax in axes:
        ax.set_xlabel("epoch")
        _integer_epochs(ax)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, out, also=("svg",))


def plot_cost_accuracy(points: dict[str, tuple[float, list[float], int]], out: str | Path, *, title: str) -> Path:
    """Average RMSE (mean ± seed std) against energy per sample (log scale), one point per model;
    ``points``: name -> (energy in nJ, per-seed average RMSE, parameter count)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for name, (energy, avgs, params) in points.items():
        mean, std = _mean_std(np.asarray(avgs, dtype=float)[:, None])
        ax.errorbar([energy], mean, yerr=std, marker="o", capsize=3, label=f"{name} ({params / 1e3:.1f}K params)")
    ax.set_xscale("log")
    ax.set(xlabel="energy per sample, fp32 (nJ, log scale)", ylabel="average RMSE 1-5 s (m)")
    ax.set_title(title, fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, out, also=("svg",))


LANE_WIDTH_M = 3.66  # NGSIM's 12 ft lanes: the dashed lane markings drawn around the target's lane


def _y_range(batch, i: int, preds) -> tuple[float, float]:
    """Longitudinal extent of sample ``i``: its history, truth and every predicted mean, with margins."""
    ys = [batch.hist[i, :, 1], batch.fut[i, :, 1], *(p.traj[i, :, :, 1].flatten() for p in preds)]
    ys = torch.cat([y.detach().float().cpu() for y in ys])
    return float(ys.min()) - 5, float(ys.max()) + 10


def _road(ax, nbr_hist: np.ndarray, nbr_mask: np.ndarray, y_range: tuple[float, float]) -> None:
    """Lane markings (centred on the target's present position) and the neighbours' histories."""
    for k in (-2.5, -1.5, -0.5, 0.5, 1.5, 2.5):
        ax.axhline(k * LANE_WIDTH_M, color="0.55", lw=0.8, ls=(0, (6, 6)), zorder=0)
    for g in np.flatnonzero(nbr_mask):
        track = nbr_hist[g]  # (T_h, 2)
        inside = (track[:, 1] >= y_range[0]) & (track[:, 1] <= y_range[1])
        if inside.any():
            ax.plot(track[inside, 1], track[inside, 0], "-", color="0.6", lw=1)
            ax.plot(track[-1, 1], track[-1, 0], "s", color="0.45", ms=5)


def plot_modes(predictions: dict[str, Prediction], batch, out: str | Path, *, title: str,
               samples: list[int]) -> Path:
    """One panel per sample over the road: history, truth, and every mode of every model,
    its line's opacity and width its predicted probability (the most likely one labelled)."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(samples), 1, figsize=(11, 2.4 * len(samples) + 0.6), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, i in zip(axes[:, 0], samples):
        h, f = batch.hist[i].cpu().numpy(), batch.fut[i].cpu().numpy()
        y_range = _y_range(batch, i, predictions.values())
        _road(ax, batch.nbr_hist[i].cpu().numpy(), batch.nbr_mask[i].cpu().numpy(), y_range)
        ax.plot(h[:, 1], h[:, 0], "k.-", lw=1.5, label="history")
        ax.plot(f[:, 1], f[:, 0], "--", color="k", lw=1.5, label="ground truth")
        for c, (name, pred) in zip(colors, predictions.items()):
            traj = pred.traj[i].detach().cpu().numpy()  # (M, T_f, 5)
            prob = pred.mode_prob[i].detach().cpu().numpy()  # (M,)
            best = int(prob.argmax())
            for m in np.argsort(prob):
                p = float(prob[m])
                ax.plot(traj[m, :, 1], traj[m, :, 0], "-", color=c, alpha=0.15 + 0.85 * p, lw=0.6 + 2.4 * p,
                        label=f"{name} (most likely p={p:.2f})" if m == best else None)
        ax.set(xlim=y_range, ylim=(3 * LANE_WIDTH_M, -3 * LANE_WIDTH_M), ylabel="lateral x (m)")
        ax.set_title(f"test sample {i}", fontsize=8)
    axes[-1, 0].set(xlabel="longitudinal y (m); grey: neighbours' histories, dashed: 12 ft lanes")
    axes[0, 0].legend(fontsize=7, loc="upper left", ncol=3)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, out, also=("svg",))


def plot_heatmaps(pred: Prediction, batch, out: str | Path, *, title: str, samples: list[int]) -> Path:
    """The paper's qualitative figure: the mixture density over the road (log scale, brighter is more
    likely) with history, ground truth and the most likely mode, one panel per sample."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(samples), 1, figsize=(11, 2.3 * len(samples) + 0.6), squeeze=False)
    for ax, i in zip(axes[:, 0], samples):
        h, f = batch.hist[i].cpu().numpy(), batch.fut[i].cpu().numpy()
        ys = np.linspace(*_y_range(batch, i, [pred]), 300)
        xs = np.linspace(-3 * LANE_WIDTH_M, 3 * LANE_WIDTH_M, 90)
        dens = mixture_density(pred, i, xs, ys)
        img = ax.imshow(np.log10(dens.T + 1e-6), extent=(ys[0], ys[-1], xs[-1], xs[0]), aspect="auto",
                        cmap="inferno", vmin=-4, vmax=max(-3.5, float(np.log10(dens.max() + 1e-6))))
        for k in (-2.5, -1.5, -0.5, 0.5, 1.5, 2.5):
            ax.axhline(k * LANE_WIDTH_M, color="w", lw=0.6, ls=(0, (6, 6)), alpha=0.5)
        ml = pred.most_likely()[i].detach().cpu().numpy()
        ax.plot(h[:, 1], h[:, 0], "w.-", lw=1.5, label="history")
        ax.plot(f[:, 1], f[:, 0], "--", color="cyan", lw=1.5, label="ground truth")
        ax.plot(ml[:, 1], ml[:, 0], "-", color="lime", lw=1.5, label="most likely mode")
        ax.set(ylabel="lateral x (m)")
        ax.set_title(f"test sample {i}", fontsize=8)
        fig.colorbar(img, ax=ax, pad=0.01, label="log10 density")
    axes[-1, 0].set(xlabel="longitudinal y (m)")
    axes[0, 0].legend(fontsize=7, loc="upper left", ncol=3)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, out, also=("svg",))
