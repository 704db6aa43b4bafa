"""``hltp config show``: the resolved training config of a model kind, as TOML."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "config",
        help="print the resolved training config of a model as TOML",
        description="Print the [train], [model] and [objective] tables that 'hltp train KIND' "
                    "would use: the defaults, a --config file over them, then --set overrides. "
                    "The output is a valid --config file; every run also writes its own as "
                    "RUN/config.toml.",
    )
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    show = sub.add_parser("show", help="print the resolved config as TOML",
                          description="Print the resolved config of KIND as TOML.")
    # The kinds of hltp.models.registry.MODEL_KINDS (spelt out so --help needs no torch).
    show.add_argument("kind", choices=["teacher", "student", "cslstm"], help="which model")
    show.add_argument("--config", metavar="FILE.toml", help="TOML with [train], [model], [objective] tables")
    show.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                      help="override one value, e.g. model.hidden=32 (repeatable)")
    show.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hltp.config import to_dict, to_toml
    from hltp.models import registry
    from hltp.objective_registry import default_objective_config
    from hltp.run_config import resolve_section, resolve_train_config

    tables = {
        "train": to_dict(resolve_train_config(args.config, args.overrides, {})),
        "model": to_dict(resolve_section("model", registry.default_config(args.kind), args.config,
                                         args.overrides)),
        "objective": to_dict(resolve_section("objective", default_objective_config(args.kind),
                                             args.config, args.overrides)),
    }
    print(f"# hltp train {args.kind}: defaults < --config < --set\n" + to_toml(tables), end="")
    return 0
