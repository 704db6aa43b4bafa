"""Energy and latency of a trained run: ``hltp energy`` and ``hltp bench`` as one library call.

Used by the ``complexity`` and ``efficiency`` experiments and by the demo. Both
reports are what the commands write with ``--json`` (``energy_<model>.json``,
``bench_<model>.json``); :func:`measure_run` caches them in files, so a rerun reuses
them when the run and the settings are unchanged.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hltp.training import checkpoint as ck
from hltp.experiments.budget import MeasureConfig
from hltp.io import atomic_write_json
from hltp_export.latency import BenchConfig, benchmark
from hltp_energy.report import REPORT_VERSION, EnergyConfig, estimate_energy
from hltp_export.runs import load_run
from hltp_export.samples import data_batch


def checkpoint_stamp(run: str | Path) -> dict[str, int]:
    """What a file derived from a run depends on: its checkpoint's size and modification time."""
    stat = ck.checkpoint_path(run).stat()
    return {"checkpoint_mtime_ns": stat.st_mtime_ns, "checkpoint_bytes": stat.st_size}


def _stamp(run: Path, cfg: MeasureConfig) -> dict[str, Any]:
    return {**checkpoint_stamp(run), "settings": json.loads(json.dumps(asdict(cfg))), "energy_report": REPORT_VERSION}


def is_measured(run: str | Path, energy_json: Path, bench_json: Path, cfg: MeasureConfig) -> bool:
    """Whether both files hold reports of this checkpoint under these settings."""
    if not (energy_json.exists() and bench_json.exists()):
        return False
    stamp = _stamp(Path(run), cfg)
    return all(json.loads(p.read_text()).get("stamp") == stamp for p in (energy_json, bench_json))


def measure_run(run: str | Path, data: str | Path, energy_json: Path, bench_json: Path,
                cfg: MeasureConfig = MeasureConfig(), *,
                onnx_path: Path | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(energy report, bench report)`` of ``run`` on ``data``'s test split, written to the two files.

    ``onnx_path``: an exported graph of this run for the onnxruntime timing (else one is exported).
    """
    run = Path(run)
    if is_measured(run, energy_json, bench_json, cfg):
        return json.loads(energy_json.read_text()), json.loads(bench_json.read_text())
    stamp = _stamp(run, cfg)
    loaded = load_run(run)
    batch = data_batch(data, cfg.energy_samples, split="test")
    energy = estimate_energy(loaded.model, batch, EnergyConfig(samples=cfg.energy_samples))
    energy.update(model=loaded.kind, run=str(run), data=str(data), split="test", stamp=stamp)
    bench = benchmark(loaded.model, batch, BenchConfig(backends=cfg.backends, warmup=cfg.warmup,
                                                       repeats=cfg.repeats,
                                                       throughput_repeats=cfg.throughput_repeats),
                      onnx_path=onnx_path)
    bench.update(model=loaded.kind, run=str(run), params=loaded.params, inputs=f"{data} (test)", stamp=stamp)
    atomic_write_json(energy_json, energy)
    atomic_write_json(bench_json, bench)
    return energy, bench


def latency_ms(bench: dict[str, Any]) -> tuple[str, float]:
    """``(backend, median batch-1 latency in ms)``: onnxruntime where measured, else the first backend."""
    lat = bench["latency_ms"]
    backend = "onnxruntime" if "onnxruntime" in lat else next(iter(lat))
    return backend, lat[backend]["median"]
