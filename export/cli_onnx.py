"""``hltp-export onnx``: a run's model as an ONNX file, optionally verified by onnxruntime."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hltp.errors import UserError
from hltp.io import atomic_write_json
from hltp.cli.args import add_data_argument, add_json_argument, add_run_argument, add_threads_argument
from hltp.runtime.threads import thread_info

# The exporter (torch, onnx, onnxruntime) is imported inside run(), not here, so that
# `hltp-export --help` does not import torch.


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "onnx",
        help="export a trained run to ONNX (dynamic batch), optionally verified with onnxruntime",
        description=(
            "Export the model of a run folder to ONNX with a dynamic batch axis. "
            "--inputs tracks exports a graph that starts from positions (no hltp needed to run "
            "it). --streaming exports the student's single time step (x_t, state) -> (out_t, state'). "
            "Every graph carries metadata_props (units, rates, output layout, classes, versions) "
            "and a doc string on each input and output. "
            "--verify runs onnx.checker and onnxruntime on samples of the run's data "
            "(synthetic batches when it is gone) and compares with PyTorch; exit code 1 when "
            "parity fails."
        ),
    )
    add_run_argument(p)
    p.add_argument("--out", required=True, metavar="FILE.onnx", help="ONNX file to write")
    p.add_argument("--opset", type=int, default=None, metavar="N",
                   help="ONNX opset, 18 or newer (default: the exporter's, 20 with torch 2.13)")
    p.add_argument("--inputs", choices=["features", "tracks"], default="features",
                   help="graph inputs: 'features', the scene tensors S, H, M of prepared data "
                        "(default), or 'tracks', the target's and up to N neighbours' positions "
                        "in metres at 5 Hz with their lanes and mask, S, H, M built in-graph")
    p.add_argument("--streaming", action=argparse.BooleanOptionalAction, default=False,
                   help="export the student's single step with explicit state")
    p.add_argument("--quantize", choices=["int8"], default=None,
                   help="also write an int8 graph (onnxruntime dynamic quantization) at --out, the "
                        "float32 one beside it as NAME.fp32.onnx, and report their differences, "
                        "RMSE and latency (--threads, default 1) on the verification samples")
    p.add_argument("--verify", action=argparse.BooleanOptionalAction, default=False,
                   help="check the file with onnx.checker and onnxruntime against PyTorch")
    add_data_argument(p, required=False, help="prepared dataset for verification samples (default: the run's)")
    p.add_argument("--samples", type=int, default=64, help="samples to verify on (default: 64)")
    add_json_argument(p)
    add_threads_argument(p)
    p.set_defaults(func=run)


def _fp32_path(out: str) -> Path:
    """Where the float32 graph of a quantized export goes: ``model.onnx`` -> ``model.fp32.onnx``."""
    out = Path(out)
    return out.with_name(out.stem + ".fp32" + out.suffix)


def _print_verify(result, source: str, graph: str) -> None:
    errs = ", ".join(f"{k} {v:.2e} ({result.max_scaled_err[k]:.2e})" for k, v in result.max_abs_err.items())
    print(f"verify on {result.samples} samples ({source}): checker {'ok' if result.checker else 'FAILED'}; "
          f"max |ort - torch| (/ max(1, |torch|)): {errs}; tolerance {result.tolerance:g}")
    print(f"spikes: {result.spike_mismatches} of {result.spikes_compared} differ "
          f"({result.spike_mismatches_near_threshold} within 1e-5 of the threshold)")
    if graph == "tracks":
        gap = result.from_positions
        print(f"kinematics from positions vs the prepared ones ('hltp eval'): max |traj mean| "
              f"difference {gap['max_abs_traj_mean_m']:.3g} m; RMSE {gap['rmse_graph_m']:.4f} m "
              f"vs {gap['rmse_eval_m']:.4f} m on these samples")
    for problem in result.problems:
        print(f"FAILED: {problem}")
    print("parity: " + ("ok" if result.ok else "FAILED"))


def run(args: argparse.Namespace) -> int:
    from hltp_export.metadata import describe
    from hltp_export.onnx import ExportError, batch_inputs, export_onnx, verify_onnx, verify_streaming
    from hltp_export.quantize import compare_graphs, format_comparison, quantize_int8
    from hltp_export.runs import load_run
    from hltp_export.samples import model_hist_steps, sample_batch
    from hltp_export.tracks import (export_tracks, pooling_config, prepared_kinematics, tracks_inputs,
                                    verify_tracks)

    if args.samples < 1:
        raise UserError(f"--samples must be at least 1, got {args.samples}")
    if args.opset is not None and args.opset < 18:
        raise UserError(f"--opset {args.opset}: the exporter (torch dynamo) writes opset 18 or newer")
    if args.streaming and args.inputs == "tracks":
        raise UserError("--streaming takes the scene features of one step; it has no --inputs tracks")
    if args.streaming and args.quantize:
        raise UserError("--quantize applies to the features and tracks graphs, not --streaming")
    loaded = load_run(args.run)
    data_dir = args.data or loaded.data_dir
    batch, source = sample_batch(args.samples, data_dir)
    graph = "streaming" if args.streaming else args.inputs
    pooling = pooling_config(data_dir)
    fp32 = _fp32_path(args.out) if args.quantize else Path(args.out)
    try:
        if graph == "tracks":
            report = export_tracks(loaded.model, batch, fp32, pooling=pooling, opset=args.opset)
        else:
            report = export_onnx(loaded.model, batch, fp32, opset=args.opset, streaming=args.streaming)
    except ExportError as e:
        print(f"hltp-export: error: {e}", file=sys.stderr)
        return 1
    describe(fp32, loaded.kind, loaded.model, graph=graph, hist_steps=batch.hist_steps,
             fut_steps=batch.fut_steps, pooling=pooling)
    print(f"wrote {report.path}: {loaded.kind}, opset {report.opset}, {report.size_bytes / 1e6:.2f} MB, "
          f"{report.seconds:.1f} s")
    print("inputs:  " + ", ".join(f"{k} {v}" for k, v in report.inputs.items()))
    print("outputs: " + ", ".join(f"{k} {v}" for k, v in report.outputs.items()))
    ok = True
    if args.verify:
        if graph == "tracks":
            result = verify_tracks(loaded.model, fp32, batch, pooling=pooling, source=source,
                                   kinematics=prepared_kinematics(data_dir, args.samples))
        else:
            check = verify_streaming if args.streaming else verify_onnx
            result = check(loaded.model, fp32, batch, source=source)
        report.verify = result.to_dict()
        ok = result.ok
        _print_verify(result, source, graph)
    out = report.to_dict()
    if args.quantize:
        quantize_int8(fp32, args.out)
        describe(args.out, loaded.kind, loaded.model, graph=graph, hist_steps=batch.hist_steps,
                 fut_steps=batch.fut_steps, pooling=pooling, quantization="int8 dynamic (onnxruntime)")
        window = batch.last_steps(model_hist_steps(loaded.model, batch.hist_steps))
        feed = tracks_inputs(window) if graph == "tracks" else batch_inputs(window)
        comparison = compare_graphs(fp32, args.out, {k: v.numpy() for k, v in feed.items()},
                                    None if source == "synthetic" else window.fut.numpy(),
                                    threads=args.threads or 1)
        out["quantization"] = {"mode": "int8 dynamic", "path": args.out, "fp32_path": str(fp32), **comparison}
        print(f"wrote {args.out}: int8 (the float32 graph stays in {fp32})")
        for line in format_comparison(comparison):
            print(line)
    if args.json:
        atomic_write_json(args.json, out | {"threads": thread_info()})
    return 0 if ok else 1
