"""The demo's deployment steps: ONNX export with verification, energy and latency, REPORT.md.

Each step writes its files under the demo folder and is skipped ("done") on a
rerun when its inputs are unchanged: a step's JSON records the checkpoint it was
made from (:func:`hltp.experiments.measure.checkpoint_stamp`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

from hltp.experiments.budget import MeasureConfig
from hltp.experiments.measure import checkpoint_stamp, is_measured, latency_ms, measure_run
from hltp.io import atomic_write_json, atomic_write_text
from hltp_export.onnx import ExportError
from hltp_export.run_export import RunExportConfig, export_run

VERIFY_SAMPLES = 64
PRESET = "fp32"
ENERGY_PRESETS = ("fp32", "loihi")  # REPORT.md's memory-inclusive columns


def export_student(run: Path, data: Path, out: Path, log: Callable[[str], None]) -> dict[str, dict]:
    """``student.onnx`` (sequence) and ``student_step.onnx`` (streaming), both verified with
    onnxruntime against PyTorch (:func:`hltp_export.run_export.export_run`); their reports
    as ``export_<name>.json``, reused while the checkpoint is unchanged and parity held."""
    stamp = checkpoint_stamp(run)
    reports = {}
    for name, graph in (("student", "features"), ("student_step", "streaming")):
        onnx_path, report_path = out / f"{name}.onnx", out / f"export_{name}.json"
        if onnx_path.exists() and report_path.exists():
            previous = json.loads(report_path.read_text())
            if previous.get("stamp") == stamp and previous["verify"]["ok"]:
                log(f"export {name}: done, reusing {onnx_path}")
                reports[name] = previous
                continue
        cfg = RunExportConfig(graph=graph, verify=True, samples=VERIFY_SAMPLES, data=data)
        try:
            report = export_run(run, onnx_path, cfg)
        except ExportError as e:
            raise RuntimeError(f"the demo's student did not export: {e}") from e
        reports[name] = {**report, "stamp": stamp}
        atomic_write_json(report_path, reports[name])
        log(f"export {name}: {onnx_path} ({report['size_bytes'] / 1e3:.0f} kB), onnxruntime parity "
            f"{'ok' if report['verify']['ok'] else 'FAILED'} on {VERIFY_SAMPLES} test samples")
    return reports


def measure_models(runs: dict[str, Path], data: Path, out: Path, cfg: MeasureConfig,
                   log: Callable[[str], None]) -> dict[str, tuple[dict, dict]]:
    """``energy_<model>.json`` and ``bench_<model>.json`` of every run (``<name>.onnx`` timed where exported)."""
    results = {}
    for name, run in runs.items():
        files = out / f"energy_{name}.json", out / f"bench_{name}.json"
        done = is_measured(run, *files, cfg)
        onnx = out / f"{name}.onnx"
        results[name] = measure_run(run, data, *files, cfg, onnx_path=onnx if onnx.exists() else None)
        backend, ms = latency_ms(results[name][1])
        energy = results[name][0]
        log(f"energy and latency {name}: {'done, reusing' if done else 'measured'} "
            f"({energy['total_energy_pj'][PRESET] / 1e3:.1f} nJ {PRESET} with memory, "
            f"{energy['energy_pj'][PRESET] / 1e3:.1f} compute only; {ms:.2f} ms {backend})")
    return results


def _rmse_cells(report: dict, cv: dict) -> list[str]:
    beats = report["rmse_avg_m"] < cv["rmse_avg_m"]
    return [*(f"{v:.3f}" for v in report["rmse_m"]), f"{report['rmse_avg_m']:.3f}",
            "-" if report is cv else ("yes" if beats else "**no**")]


def write_report(out: Path, evals: dict[str, dict], measured: dict[str, tuple[dict, dict]],
                 files: list[Path], note: str) -> Path:
    """``REPORT.md``: one table (params, MACs, SOPs, energy with memory and compute only, the quantized-ANN
    baseline's, latency, RMSE at 1-5 s), then every file."""
    cv = evals["cv"]
    energy_head = [f"energy + memory {p} (nJ)" for p in ENERGY_PRESETS] + [
        f"compute only {PRESET} (nJ)", *(f"QANN + memory {p} (nJ)" for p in ENERGY_PRESETS)]
    head = ["model", "params", "MACs/sample", "SOPs/sample", *energy_head, "latency b=1 (ms)",
            "1 s", "2 s", "3 s", "4 s", "5 s", "avg", "beats CV"]
    lines = ["# HLTP++ demo report", "", note, "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, report in evals.items():
        if name in measured:
            energy, bench = measured[name]
            backend, ms = latency_ms(bench)
            nj = [energy["total_energy_pj"][p] for p in ENERGY_PRESETS] + [energy["energy_pj"][PRESET]] + [
                energy["qann_total_energy_pj"][p] for p in ENERGY_PRESETS]
            cost = [f"{energy['params']:,}", f"{energy['macs_per_sample']:,.0f}", f"{energy['sops_per_sample']:,.0f}",
                    *(f"{v / 1e3:,.1f}" for v in nj), f"{ms:.3f} ({backend})"]
        else:  # constant velocity: no network
            cost = ["0", "-", "-", *("-" for _ in energy_head), "-"]
        lines.append("| " + " | ".join([name, *cost, *_rmse_cells(report, cv)]) + " |")
    lines += ["", f"RMSE in m on the most likely predicted maneuver, {cv['samples']:,} of {cv['split_samples']:,} "
              "test samples (the same for every model). Energy per sample (`hltp energy`, docs/energy.md): "
              "arithmetic plus weight and state memory traffic first, arithmetic only beside it; QANN is the "
              "same architecture with ceil(log2(T+1))-bit activations once per window, priced the same way; "
              "latency is the median batch-1 call on this machine (`hltp bench`).", "", "## Files", ""]
    lines += [f"- [{p.relative_to(out)}]({p.relative_to(out)})" for p in files if p.exists()]
    path = out / "REPORT.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
