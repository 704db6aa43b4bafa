"""``hltp-export nir``: a run's spiking layer as a NIR graph (Affine + LIF)."""

from __future__ import annotations

import argparse

from hltp.cli.args import add_out_argument, add_run_argument, add_threads_argument

# The exporter (torch, nir) is imported inside run(), not here, so that `hltp-export --help`
# does not import torch.


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "nir",
        help="export the fasnn spiking layer of a trained run to NIR",
        description=(
            "Write the run model's fasnn.FASNN layer as a NIR graph: input -> Affine -> LIF -> "
            "output, per-neuron thresholds as vectors and fasnn's own parameters in the LIF "
            "node's metadata. NIR's LIF resets to a value; fasnn's subtractive reset is recorded "
            "in the metadata (see hltp_export.nir). Only the spiking layer is exported; "
            "--decoder-out also writes a spiking decoder (model.decoder.kind=spiking): its "
            "recurrent LIF cell and leaky-integrator readout (see hltp_export.nir_decoder)."
        ),
    )
    add_run_argument(p)
    add_out_argument(p, folder=False, metavar="FILE.nir", help="NIR (HDF5) file to write")
    p.add_argument("--decoder-out", default=None, metavar="FILE.nir",
                   help="also write the spiking decoder's graph (Affine, recurrent LIF, Affine, LI) here")
    p.add_argument("--check", action=argparse.BooleanOptionalAction, default=True,
                   help="read the file back, import it to fasnn and compare spikes (default: on)")
    add_threads_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hltp_export.nir import check_round_trip, export_nir
    from hltp_export.nir_decoder import export_decoder_nir, spiking_decoder
    from hltp_export.runs import load_run

    loaded = load_run(args.run)
    if args.decoder_out:
        spiking_decoder(loaded.model)  # refuse before writing anything
    summary = export_nir(loaded.model, args.out)
    print(f"wrote {summary['path']}: layer {summary['layer']} of the {loaded.kind}, "
          f"{summary['in_features']} inputs -> {summary['neurons']} LIF neurons")
    same = True
    if args.check:
        same, compared = check_round_trip(loaded.model, args.out)
        print(f"round trip: {'identical' if same else 'DIFFERENT'} spikes on {compared} neuron steps")
    if args.decoder_out:
        dec = export_decoder_nir(loaded.model, args.decoder_out, check=args.check)
        print(f"wrote {dec['path']}: spiking decoder, {dec['neurons']} recurrent LIF neurons, "
              f"{dec['steps']} steps" + ("" if not args.check else
                                         f"; round trip: {'identical' if dec['identical'] else 'DIFFERENT'} outputs"))
        same = same and dec.get("identical", True)
    return 0 if same else 1
