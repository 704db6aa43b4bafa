"""``hltp plot RUN...``: figures of trained runs on a prepared dataset (PNG and SVG)."""

from __future__ import annotations

import argparse

from hltp.errors import UserError
from hltp.cli.args import add_data_argument, add_out_argument, add_split_argument, add_threads_argument

# The plotting stack (torch, matplotlib) is imported inside run(), not here, so that
# `hltp --help` does not import torch.


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plot",
        help="draw predicted modes, mixture heat maps, RMSE vs horizon, training and KDM curves of runs",
        description=(
            "For run folders of 'hltp train' and a prepared dataset, write under --out (PNG and SVG): "
            "modes.png (test samples over the road: history, ground truth, neighbours and every predicted "
            "mode by its probability), heatmap_<run>.png (the Gaussian-mixture density, as in the paper's "
            "figure), rmse_horizon.png (every run and constant velocity on the same test samples), "
            "training_curves.png and kdm_curves.png (per epoch, from metrics.csv), and with --experiment "
            "the missing-data curve of 'hltp experiment missing'. Titles give model sizes and the data."
        ),
    )
    p.add_argument("runs", nargs="+", metavar="RUN", help="run folders of 'hltp train'")
    add_data_argument(p)
    add_out_argument(p, folder=True, metavar="DIR", help="folder for the figures")
    p.add_argument("--samples", type=int, default=3, help="test samples drawn per figure (default: 3)")
    p.add_argument("--eval-samples", type=int, default=2000,
                   help="test samples scored for rmse_horizon.png, 0 = all (default: 2000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sample choice (default: 0)")
    add_split_argument(p, help="split to draw from")
    add_threads_argument(p)
    p.add_argument("--experiment", action="append", default=[], metavar="missing.json",
                   help="also draw the missing-data curve of this 'hltp experiment missing' JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hltp.plots.runs import PlotConfig, plot_runs

    if args.samples < 1 or args.eval_samples < 0:
        raise UserError("--samples must be at least 1 and --eval-samples at least 0")
    cfg = PlotConfig(samples=args.samples, eval_samples=args.eval_samples, seed=args.seed, split=args.split)
    for png in plot_runs(args.runs, args.data, args.out, cfg, experiments=args.experiment):
        print(f"wrote {png} and {png.with_suffix('.svg').name}")
    return 0
