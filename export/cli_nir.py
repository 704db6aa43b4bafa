"""``hltp-export nir``: a run's spiking layer as a NIR graph (Affine + LIF)."""

from __future__ import annotations

import argparse
from hltp.threads import add_threads_argument


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "nir",
        help="export the fasnn spiking layer of a trained run to NIR",
        description=(
            "Write the run model's fasnn.FASNN layer as a NIR graph: input -> Affine -> LIF -> "
            "output, per-neuron thresholds as vectors and fasnn's own parameters in the LIF "
            "node's metadata. NIR's LIF resets to a value; fasnn's subtractive reset is recorded "
            "in the metadata (see hltp_export.nir). Only the spiking layer is exported."
        ),
    )
    p.add_argument("run", metavar="RUN", help="run folder of 'hltp train' (or its checkpoint.pt)")
    p.add_argument("--out", required=True, metavar="FILE.nir", help="NIR (HDF5) file to write")
    p.add_argument("--check", action=argparse.BooleanOptionalAction, default=True,
                   help="read the file back, import it to fasnn and compare spikes (default: on)")
    add_threads_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hltp_export.nir import check_round_trip, export_nir
    from hltp_export.runs import load_run

    loaded = load_run(args.run)
    summary = export_nir(loaded.model, args.out)
    print(f"wrote {summary['path']}: layer {summary['layer']} of the {loaded.kind}, "
          f"{summary['in_features']} inputs -> {summary['neurons']} LIF neurons")
    if not args.check:
        return 0
    same, compared = check_round_trip(loaded.model, args.out)
    print(f"round trip: {'identical' if same else 'DIFFERENT'} spikes on {compared} neuron steps")
    return 0 if same else 1
