"""Prepare throughput in raw rows per second on simulated NGSIM-sized input.

Full NGSIM is ~11.8 M rows in six 15-minute files (~2 M rows each). This script
simulates one highway recording with ``hltp simulate`` (NGSIM raw text), then
builds NGSIM-sized files from it: each file splices ``--copies-per-file``
copies of the simulation one after another in time (vehicle ids, frames and
Global_Time shifted so each copy is new traffic), so a file holds ~2 M rows
like an NGSIM file. Size k uses the first k files (each file is a recording).
For each size it runs the whole ``hltp prepare --format ngsim`` (hashing,
reading, samples, labels, grid, writing) in a fresh process and records wall
time and that process's peak resident memory (``os.wait4``).

    python benchmarks/prepare_throughput.py --files 1,2,3,6

Target: 12 M rows in <= 5 minutes on 2 cores, peak memory <= 8 GB.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from hltp.data.schema import NGSIM_RAW_COLUMNS
from hltp.runtime.machine import format_stamp, machine_stamp

INT_COLUMNS = ("Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "v_Class", "Lane_ID",
               "Preceding", "Following")


def simulate_base(work: Path, minutes: float, seed: int) -> Path:
    base = work / "base"
    if not any(base.glob("trajectories-*.txt")):
        subprocess.run(["hltp", "simulate", "--out", str(base), "--minutes", str(minutes),
                        "--seed", str(seed), "--no-progress"], check=True)
    return next(base.glob("trajectories-*.txt"))


def write_spliced(base: pd.DataFrame, path: Path, copies: int, file_index: int) -> int:
    """One NGSIM raw file of ``copies`` time-shifted copies of ``base``; returns its rows."""
    if path.exists():
        return sum(1 for _ in open(path, "rb"))
    span = int(base["Frame_ID"].max() - base["Frame_ID"].min()) + 1
    id_step = int(base["Vehicle_ID"].max()) + 1
    parts = []
    for c in range(copies):
        part = base.copy()
        part["Vehicle_ID"] += c * id_step
        for col in ("Preceding", "Following"):
            part[col] = np.where(part[col] > 0, part[col] + c * id_step, 0)
        part["Frame_ID"] += c * span
        part["Global_Time"] += (c * span + file_index * copies * span) * 100
        parts.append(part)
    df = pd.concat(parts, ignore_index=True)
    tmp = path.with_suffix(".tmp")
    df.to_csv(tmp, sep=" ", header=False, index=False, float_format="%.3f")
    os.replace(tmp, path)
    return len(df)


RUNNER = "import sys; from hltp.cli import main; sys.exit(main(sys.argv[1:]))"


def run_prepare(inputs: Path, out: Path) -> dict:
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", RUNNER, "prepare", "--format", "ngsim",
                             "--input", str(inputs), "--out", str(out), "--no-progress"],
                            stdout=subprocess.PIPE, text=True)
    stdout = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"prepare failed ({proc.returncode}):\n{stdout}")
    manifest = json.loads((out / "manifest.json").read_text())
    return {"wall_s": wall, "peak_rss_gb": usage.ru_maxrss / 2**20, "manifest": manifest,
            "stdout": stdout}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default="/tmp/hltp-prepare-bench", help="scratch folder (inputs, caches)")
    ap.add_argument("--files", default="1,2,3,6", help="sizes, in ~2 M-row files (comma list)")
    ap.add_argument("--copies-per-file", type=int, default=4, help="simulation copies per file")
    ap.add_argument("--sim-minutes", type=float, default=10.0, help="length of the base simulation")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write the results table (rows) and the machine here")
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    sizes = [int(v) for v in args.files.split(",")]
    base_path = simulate_base(work, args.sim_minutes, args.seed)
    base = pd.read_csv(base_path, sep=r"\s+", header=None, names=list(NGSIM_RAW_COLUMNS))
    pool = work / "pool"
    pool.mkdir(exist_ok=True)
    rows_per_file = [write_spliced(base, pool / f"trajectories-bench{k:02d}.txt", args.copies_per_file, k)
                     for k in range(max(sizes))]
    results = []
    stamp = machine_stamp()
    print(f"machine: {format_stamp(stamp)}")
    print(f"{'files':>5} {'rows':>12} {'samples':>11} {'wall s':>8} {'rows/s':>10} {'peak GB':>8}")
    for n in sizes:
        inputs = work / f"in-{n}"
        shutil.rmtree(inputs, ignore_errors=True)
        inputs.mkdir()
        for k in range(n):
            (inputs / f"trajectories-bench{k:02d}.txt").symlink_to(pool / f"trajectories-bench{k:02d}.txt")
        r = run_prepare(inputs, work / f"out-{n}")
        rows = sum(rows_per_file[:n])
        samples = sum(s["samples"] for s in r["manifest"]["splits"].values())
        results.append({"files": n, "rows": rows, "samples": samples, "wall_s": round(r["wall_s"], 2),
                        "rows_per_s": round(rows / r["wall_s"]), "peak_rss_gb": round(r["peak_rss_gb"], 3),
                        "timings_s": r["manifest"].get("timings_s")})
        print(f"{n:>5} {rows:>12,} {samples:>11,} {r['wall_s']:>8.1f} {rows / r['wall_s']:>10,.0f} "
              f"{r['peak_rss_gb']:>8.2f}", flush=True)
        shutil.rmtree(work / f"out-{n}", ignore_errors=True)
    if len(results) > 1:
        x = np.array([r["rows"] for r in results]) / 1e6
        y = np.array([r["wall_s"] for r in results])
        slope, intercept = np.polyfit(x, y, 1)
        print(f"linear fit: wall = {intercept:.1f} s + {slope:.1f} s per million rows "
              f"(12 M rows -> {intercept + 12 * slope:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": results, "machine": stamp}, indent=2) + "\n")


if __name__ == "__main__":
    main()
