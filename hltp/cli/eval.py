"""``hltp eval``: score a trained run or a baseline on a prepared split."""

from __future__ import annotations

import argparse

from hltp.errors import UserError
from hltp.io import atomic_write_json
from hltp.runtime.precision import PRECISIONS, check_precision
from hltp.runtime.threads import add_threads_argument, thread_info

# The evaluation stack (torch) is imported inside run(), not here, so that `hltp --help`
# does not import torch.


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval",
        help="evaluate a trained run or the constant-velocity baseline",
        description=(
            "Evaluate on a prepared split: RMSE (m) at 1-5 s pooled over all samples "
            "(CS-LSTM's protocol) on the most likely PREDICTED maneuver's trajectory, "
            "its average, minADE/minFDE over all modes, NLL and maneuver accuracy."
        ),
    )
    p.add_argument("run", nargs="?", metavar="RUN", help="run folder written by 'hltp train'")
    p.add_argument("--baseline", choices=["cv"], help="evaluate a baseline instead of a run")
    p.add_argument("--data", required=True, help="prepared dataset folder ('hltp prepare --out')")
    p.add_argument("--split", default="test", help="split to score (default: test)")
    p.add_argument("--missing", type=float, default=None, metavar="SECONDS",
                   help="drop this many seconds of history and fill them by linear interpolation")
    p.add_argument("--half-history", action="store_true",
                   help="feed only the last 1.5 s of history (HLTP++(h))")
    p.add_argument("--max-samples", type=int, default=0, metavar="N",
                   help="score a seeded random subset of N samples of the split (default 0: all)")
    p.add_argument("--seed", type=int, default=0, help="seed of the --max-samples subset (default 0)")
    p.add_argument("--json", metavar="FILE", help="also write the report as JSON")
    p.add_argument("--batch-size", type=int, default=1024, metavar="N", help="samples per forward (default 1024)")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"], help="device (default cpu)")
    p.add_argument("--precision", default="fp32", choices=list(PRECISIONS),
                   help="fp32 (default) or bf16: the forward under autocast; faster on GPUs and "
                        "on CPUs with bf16 matrix units (AMX)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="show a progress bar")
    add_threads_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hltp.runtime.distributed import resolve_device
    from hltp.evaluation.evaluate import EvalConfig, evaluate_baseline, evaluate_run, format_table

    if (args.run is None) == (args.baseline is None):
        raise UserError("give either a RUN folder or --baseline cv")
    if args.missing is not None and args.missing < 0:
        raise UserError(f"--missing must be >= 0 seconds, got {args.missing}")
    if args.max_samples < 0:
        raise UserError(f"--max-samples must be >= 0 (0 scores every sample), got {args.max_samples}")
    if args.batch_size < 1:
        raise UserError(f"--batch-size must be >= 1, got {args.batch_size}")
    # no GPU, or bf16 on a CPU without it: one clear line before the data is read
    check_precision(args.precision, resolve_device(args.device))
    cfg = EvalConfig(split=args.split, missing_s=args.missing, half_history=args.half_history,
                     batch_size=args.batch_size, device=args.device, precision=args.precision,
                     progress=args.progress, max_samples=args.max_samples, seed=args.seed)
    if args.baseline:
        report = evaluate_baseline(args.baseline, args.data, cfg)
    else:
        report = evaluate_run(args.run, args.data, cfg)
    print(format_table([report]))
    if report.get("finished") is False:
        print(f"note: {args.run} is not finished; scored its checkpoint after epoch {report['epoch']}")
    if args.json:
        atomic_write_json(args.json, report | {"threads": thread_info()})
    return 0
