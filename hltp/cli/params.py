"""``hltp params``: exact parameter counts of each model, per top-level module."""

from __future__ import annotations

import argparse

from hltp.cli.args import MODEL_KINDS, add_config_argument
from hltp.errors import UserError
from hltp.training.run_config import resolve_section

# The model registry (torch) is imported inside run(), not here, so that `hltp --help`
# does not import torch.


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "params",
        help="print the exact parameter count of a model per top-level module",
        description=(
            "Build a model from its default config (or the [model] table of a training "
            "config, the file 'hltp train --config' reads) and print its exact number of "
            "parameters per top-level module and in total."
        ),
    )
    p.add_argument("kind", nargs="?", default="all", choices=[*MODEL_KINDS, "all"],
                   help="which model (default: all three)")
    add_config_argument(p, help="training config whose [model] table overrides the defaults (one kind only)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hltp.models import registry
    from hltp.models.summary import parameter_counts, parameter_table

    kinds = registry.MODEL_KINDS if args.kind == "all" else (args.kind,)
    if args.config and len(kinds) > 1:
        raise UserError("--config describes one model: name its kind (teacher, student or cslstm)")
    tables = []
    for kind in kinds:
        cfg = resolve_section("model", registry.default_config(kind), args.config, [])
        model = registry.build_model(kind, cfg)
        tables.append(parameter_table(kind, parameter_counts(model)))
    print("\n\n".join(tables))
    return 0
