"""Speed and yield of ``hltp simulate`` (target: ten minutes -> >= 100 K samples, well under a minute).

For each length it times the simulation (10 Hz steps, vectorised over vehicles)
and the NGSIM text writer separately, in CPU seconds of this process and wall
seconds, and reports rows, vehicles, lane changes and the frames that have a
full 3 s history and 5 s future. With ``--prepare`` it also runs
``hltp prepare --format ngsim`` on the ten-minute output (or the longest) and
prints its sample and maneuver-class counts, which are the ones that count.

    python benchmarks/simulate_speed.py --minutes 2.5,5,10 --prepare
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from hltp.data.simulate.traffic import SimulationConfig, simulate, total_steps
from hltp.data.simulate.output import write_simulation
from hltp.runtime.machine import format_stamp, machine_stamp


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", default="2.5,5,10", help="comma-separated lengths")
    parser.add_argument("--lanes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--prepare", action="store_true", help="count samples with 'hltp prepare'")
    parser.add_argument("--json", help="write the rows and the machine here")
    args = parser.parse_args()
    stamp = machine_stamp()
    print(f"machine: {format_stamp(stamp)}")
    rows = []

    with tempfile.TemporaryDirectory() as tmp:
        last = None
        print(f"{'minutes':>7} {'rows':>9} {'vehicles':>8} {'sim wall/cpu s':>15} "
              f"{'write wall/cpu s':>17} {'steps/s':>8} {'lc L/R':>9} {'full windows':>12}")
        for minutes in (float(m) for m in args.minutes.split(",")):
            cfg = SimulationConfig(minutes=minutes, lanes=args.lanes, seed=args.seed,
                                   name=f"bench-{minutes:g}min")
            result, sim_wall, sim_cpu = _timed(lambda: simulate(cfg))
            (path, _, summary), w_wall, w_cpu = _timed(
                lambda: write_simulation(result, Path(tmp) / cfg.name))
            steps = total_steps(cfg)
            lc = summary["lane_changes"]
            rows.append({"minutes": minutes, "rows": summary["rows"], "vehicles": summary["vehicles"],
                         "sim_wall_s": sim_wall, "sim_cpu_s": sim_cpu, "write_wall_s": w_wall,
                         "write_cpu_s": w_cpu, "steps_per_s": steps / sim_wall, "lane_changes": lc,
                         "full_window_frames": summary["full_window_frames"]})
            print(f"{minutes:>7g} {summary['rows']:>9,} {summary['vehicles']:>8,} "
                  f"{sim_wall:>7.1f}/{sim_cpu:<7.1f} {w_wall:>8.1f}/{w_cpu:<8.1f} "
                  f"{steps / sim_wall:>8.0f} {lc['left']:>4}/{lc['right']:<4} "
                  f"{summary['full_window_frames']:>12,}")
            last = path
        if args.prepare and last is not None:
            from hltp.cli import main as hltp_main

            out = Path(tmp) / "prepared"
            hltp_main(["prepare", "--format", "ngsim", "--input", str(last), "--out", str(out),
                       "--three-class-lon", "--no-progress"])
            splits = json.loads((out / "manifest.json").read_text())["splits"]
            total = sum(s["samples"] for s in splits.values())
            print(f"hltp prepare on {last.name}: {total:,} samples")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "machine": stamp}, indent=2) + "\n")


if __name__ == "__main__":
    main()
