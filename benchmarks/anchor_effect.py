"""The velocity anchor's effect on every learned model, at a budget smaller than ``cpu``.

``hltp experiment comparison --with-anchor`` trains CS-LSTM, the teacher, the KDM student
and HLTP++(h) under ``--preset paper`` with and without ``model.velocity_anchor`` and
reports each model's difference with the seed spread. Its budgets are fixed (``tiny``
toy models, ``cpu`` 16,000 samples x 2 epochs); this script runs the same experiment
with the paper's model sizes at a budget you name, for a machine that cannot afford
``cpu``, and prints one line per model: the anchored and unanchored AVG RMSE (mean ±
std over seeds), their difference and whether it is within the seed spread.

    python benchmarks/anchor_effect.py --data runs/us101/data --out runs/anchor \\
        --train-samples 4000 --epochs 2 --eval-samples 2000 --seeds 2 --threads 1

``OUT/comparison.md`` and ``.json`` are the experiment's files (budget, commands,
configs, machine stamp), ``OUT/anchor_effect.json`` the lines printed with the machine;
rerunning with the same arguments reuses every finished run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hltp.experiments.budget import MeasureConfig, Budget
from hltp.experiments.runner import Runner
from hltp.experiments.stats import cell
from hltp.experiments.suite import run_experiment
from hltp.io import atomic_write_json
from hltp.runtime.machine import format_stamp, machine_stamp
from hltp.runtime.threads import apply_threads


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="prepared dataset")
    p.add_argument("--out", required=True, help="experiment folder")
    p.add_argument("--train-samples", type=int, default=4000, help="seeded training subset per epoch")
    p.add_argument("--val-samples", type=int, default=500)
    p.add_argument("--eval-samples", type=int, default=2000, help="seeded test subset, the same for every model")
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    apply_threads(args.threads)
    # Under --preset paper (the comparison's rule) the preset's batch size and learning rates
    # replace the budget's, so batch_size and lr here are not used.
    budget = Budget(f"anchor-{args.train_samples}x{args.epochs}", epochs=args.epochs, batch_size=256, lr=1e-3,
                    max_train_samples=args.train_samples, max_val_samples=args.val_samples,
                    max_eval_samples=args.eval_samples, seeds=args.seeds, measure=MeasureConfig())
    runner = Runner(args.data, args.out, budget, tuple(range(args.seeds)), with_anchor=True)
    argv = ["python", "benchmarks/anchor_effect.py", *(argv if argv is not None else sys.argv[1:])]
    [(result, files)] = run_experiment("comparison", runner, argv)
    stamp = machine_stamp(args.threads)
    print(f"\nThe velocity anchor's effect, AVG RMSE (m) 1-5 s, {args.seeds} seed(s), budget {budget.name}; "
          f"Machine: {format_stamp(stamp)}.")
    rows = {r["model"]: r for r in result.rows}
    within = {None: "one seed: no spread", True: "within the seed spread", False: "beyond the seed spread"}
    effects = []
    for row in result.rows:
        if row["anchor_effect_avg"] is None:
            continue
        plain = rows[row["model"].removesuffix(", anchored")]
        effects.append({"model": plain["model"], "without": plain["avg_seeds"], "with": row["avg_seeds"],
                        "effect": row["anchor_effect_avg"], "within_seed_spread": row["anchor_effect_within_seed_spread"]})
        print(f"- {plain['model']}: without {cell(plain['avg_seeds'])}, with {cell(row['avg_seeds'])}, "
              f"anchor {row['anchor_effect_avg']:+.3f} ({within[row['anchor_effect_within_seed_spread']]})")
    json_path = Path(args.out) / "anchor_effect.json"
    atomic_write_json(json_path, {"command": argv, "budget": budget.name, "effects": effects, "machine": stamp})
    files = [*files, json_path]
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
