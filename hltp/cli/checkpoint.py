"""``hltp checkpoint convert``: rewrite a trusted older checkpoint as plain data."""

from __future__ import annotations

import argparse

from hltp.cli.args import add_out_argument, add_run_argument
from hltp.errors import UserError

# The checkpoint module (torch) is imported inside run(), not here, so that `hltp --help`
# does not import torch.


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "checkpoint",
        help="convert a run checkpoint of an older hltp to the safe plain-data format",
        description=(
            "Checkpoints are read with torch.load(weights_only=True): plain tensors, numbers, "
            "strings and dicts only, so a shared run folder cannot run code. Checkpoints of an "
            "older hltp pickled numpy objects and are refused. 'convert' unpickles one fully "
            "(which runs whatever code it carries: only for files you trust, hence the "
            "required --trust-checkpoint) and rewrites it in the current format."
        ),
    )
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    c = sub.add_parser("convert", help="rewrite a trusted checkpoint in the current format",
                       description="Rewrite RUN/checkpoint.pt (or FILE.pt) in the current, "
                                   "weights-only loadable format, in place unless --out is given.")
    add_run_argument(c)
    c.add_argument("--trust-checkpoint", action="store_true",
                   help="confirm that you trust the file: converting it unpickles it fully")
    add_out_argument(c, folder=False, required=False, metavar="FILE.pt",
                     help="write the converted checkpoint here instead of in place")
    c.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hltp.training.checkpoint import convert_checkpoint

    if not args.trust_checkpoint:
        raise UserError("converting unpickles the checkpoint fully, which runs any code it carries; "
                        "pass --trust-checkpoint if you made or trust this file")
    out = convert_checkpoint(args.run, args.out)
    print(f"wrote {out} (plain data, loads with weights_only=True)")
    return 0
