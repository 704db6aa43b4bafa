"""``hltp simulate``: write a simulated highway recording in NGSIM raw format."""

from __future__ import annotations

import argparse
import time

from hltp.config import read_toml, resolve
from hltp.data.simulate.config import SimulationConfig
from hltp.cli.args import (add_config_argument, add_out_argument, add_progress_argument, add_set_argument,
                           add_threads_argument)

# The simulator and its writer (torch, through hltp.data.schema) are imported inside run(),
# not here, so that `hltp --help` does not import torch.


def register(subparsers) -> None:
    d = SimulationConfig()
    p = subparsers.add_parser(
        "simulate",
        help="simulate multi-lane highway traffic with an on-ramp (the default dataset)",
        description=(
            "Simulate a multi-lane highway with an on-ramp merge (IDM car following, MOBIL "
            "lane changes, heterogeneous cars and trucks, NGSIM-like position noise) and "
            "write it as an NGSIM raw trajectories-<name>.txt (feet, 10 Hz) plus a "
            ".summary.json beside it. Same config and seed give a byte-identical file. "
            "Read it with 'hltp prepare --format ngsim --input DIR'."
        ),
    )
    add_out_argument(p, folder=True, metavar="DIR", help="folder to write into")
    p.add_argument("--minutes", type=float, help=f"simulated minutes to record (default {d.minutes:g})")
    p.add_argument("--lanes", type=int, help=f"mainline lanes, besides the on-ramp (default {d.lanes})")
    p.add_argument("--seed", type=int, help=f"random seed (default {d.seed})")
    p.add_argument("--name", help="file name part: trajectories-NAME.txt (default sim-seed<S>)")
    p.add_argument("--ramp", action=argparse.BooleanOptionalAction, default=None,
                   help="include the on-ramp acceleration lane (default: yes)")
    add_config_argument(p, help="SimulationConfig values (keys as in the .summary.json 'config')")
    add_set_argument(p, metavar="KEY=VALUE", help="override one config value, e.g. --set drivers.truck_fraction=0.1 "
                        "(repeatable; over --config, under the flags above)")
    add_progress_argument(p, help="show a progress bar")
    add_threads_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hltp.data.simulate.output import simulate_to_folder

    cfg = resolve(SimulationConfig(), table=read_toml(args.config) if args.config else None, overrides=args.overrides,
                  flags={k: getattr(args, k) for k in ("minutes", "lanes", "seed", "name", "ramp")})
    start = time.perf_counter()
    path, summary_path, summary = simulate_to_folder(cfg, args.out, progress=args.progress)
    seconds = time.perf_counter() - start
    bands = ", ".join(f"{k}: {v:,}" for k, v in summary["speed_band_rows_kmh"].items())
    changes = summary["lane_changes"]
    print(f"wrote {path}: {summary['vehicles']:,} vehicles, {summary['rows']:,} rows, "
          f"{summary['minutes']:g} min in {seconds:.1f} s")
    print(f"  lane changes: {changes['left']:,} left, {changes['right']:,} right")
    print(f"  rows per speed band (km/h): {bands}")
    print(f"  frames with a full 3 s history and 5 s future: {summary['full_window_frames']:,}")
    print(f"wrote {summary_path}")
    return 0
