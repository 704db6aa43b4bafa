"""``hltp config show``: the resolved training config of a model kind, as TOML."""

from __future__ import annotations

import argparse

from hltp.cli.args import MODEL_KINDS, add_config_argument, add_set_argument
from hltp.config import to_dict, to_toml
from hltp.training.presets import PRESETS, describe, preset_overrides
from hltp.training.run_config import SECTIONS, resolve_run

# The model and objective registries (torch) are imported inside run(), not here, so that
# `hltp --help` does not import torch.


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "config",
        help="print the resolved training config of a model as TOML",
        description="Print the [train], [model] and [objective] tables that 'hltp train KIND' "
                    "would use: the defaults, a --preset over them, a --config file, then --set "
                    "overrides. "
                    "The output is a valid --config file; every run also writes its own as "
                    "RUN/config.toml.",
    )
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    show = sub.add_parser("show", help="print the resolved config as TOML",
                          description="Print the resolved config of KIND as TOML.")
    show.add_argument("kind", choices=MODEL_KINDS, help="which model")
    show.add_argument("--preset", choices=list(PRESETS),
                      help="a named configuration over the defaults ('paper': the paper's; each of its "
                           "values is printed with its source, or the choice made where the paper is silent)")
    add_config_argument(show, help="TOML with [train], [model], [objective] tables")
    add_set_argument(show, help="override one value, e.g. model.hidden=32 (repeatable)")
    show.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hltp.training.runs import DEFAULT_REGISTRY

    configs = resolve_run(DEFAULT_REGISTRY, args.kind, args.config, args.overrides,
                          base=preset_overrides(args.preset, args.kind))
    tables = {name: to_dict(cfg) for name, cfg in zip(SECTIONS, configs)}
    head = [f"# hltp train {args.kind}: defaults < --preset < --config < --set"]
    if args.preset:
        head += [f"# --preset {args.preset}: each value, then [paper] with the paper's words or "
                 "[our choice] where the paper is silent:", *describe(args.preset, args.kind)]
    print("\n".join(head) + "\n" + to_toml(tables), end="")
    return 0
