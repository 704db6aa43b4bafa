"""Latency and throughput of a predictor on this machine: PyTorch eager, torch.compile, onnxruntime.

Each backend is called ``warmup`` times untimed, then ``repeats`` times timed
one call at a time (``time.perf_counter``); the report gives the median and
the spread (25th/75th percentile, min, max). Latency is per call at batch 1
(in milliseconds); throughput is samples per second at batch 256 from the
median call. All backends run on the CPU with the same thread count, which
the report records with the machine's core count.

>>> t = time_calls(lambda: sum(range(100)), warmup=2, repeats=5)
>>> t.repeats, t.min_s <= t.median_s <= t.max_s
(5, True)
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch import nn

from hltp_export.onnx import HEAD_NAMES, batch_inputs, export_onnx, ort_session
from hltp_export.samples import model_hist_steps, repeat_to

BACKENDS = ("eager", "compile", "onnxruntime")


@dataclass
class BenchConfig:
    backends: tuple[str, ...] = BACKENDS
    latency_batch: int = 1
    throughput_batch: int = 256
    warmup: int = 10
    repeats: int = 50             # timed calls at the latency batch
    throughput_repeats: int = 10  # timed calls at the throughput batch
    threads: int | None = None    # None: torch's current intra-op thread count


@dataclass
class Timing:
    median_s: float
    p25_s: float
    p75_s: float
    p99_s: float
    min_s: float
    max_s: float
    repeats: int


def time_calls(fn: Callable[[], Any], *, warmup: int, repeats: int) -> Timing:
    """Wall time of ``repeats`` calls of ``fn`` after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    t = np.asarray(times)
    return Timing(float(np.median(t)), float(np.percentile(t, 25)), float(np.percentile(t, 75)),
                  float(np.percentile(t, 99)), float(t.min()), float(t.max()), repeats)


def _latency_ms(t: Timing) -> dict[str, float]:
    ms = {k[:-2]: round(v * 1e3, 4) for k, v in asdict(t).items() if k.endswith("_s")}
    return {**ms, "repeats": t.repeats}


def _throughput(t: Timing, batch: int) -> dict[str, float]:
    return {"median": round(batch / t.median_s, 1), "min": round(batch / t.max_s, 1),
            "max": round(batch / t.min_s, 1), "repeats": t.repeats}


def _runners(model: nn.Module, backend: str, onnx_path: Path | None, threads: int) -> Callable:
    """``make(batch) -> call`` for one backend."""
    if backend == "eager":
        def make(batch):
            return lambda: model(batch)
        return make
    if backend == "compile":
        compiled = torch.compile(model, dynamic=False)

        def make(batch):
            return lambda: compiled(batch)
        return make
    if backend == "onnxruntime":
        session = ort_session(onnx_path, threads=threads)
        heads = [o.name for o in session.get_outputs() if o.name in HEAD_NAMES]
        names = [i.name for i in session.get_inputs()]

        def make(batch):
            batch = batch.last_steps(model_hist_steps(model, batch.hist_steps))  # the graph's history
            feed = {n: t.numpy() for n, t in batch_inputs(batch).items() if n in names}
            return lambda: session.run(heads, feed)
        return make
    raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")


def benchmark(model: nn.Module, sample, cfg: BenchConfig | None = None, *,
              onnx_path: str | Path | None = None) -> dict[str, Any]:
    """Latency and throughput of ``model`` on batches tiled from ``sample`` (a TrajBatch).

    ``onnx_path`` is an exported graph of this model (see ``hltp-export onnx``);
    without one the model is exported to a temporary file first.
    """
    cfg = cfg or BenchConfig()
    if cfg.threads is not None:
        torch.set_num_threads(cfg.threads)
    threads = torch.get_num_threads()
    model = model.eval()
    small = repeat_to(sample, cfg.latency_batch)
    large = repeat_to(sample, cfg.throughput_batch)
    result: dict[str, Any] = {
        "threads": {"torch": threads, "onnxruntime": threads, "cpu_count": os.cpu_count()},
        "machine": platform.processor() or platform.machine(),
        "torch": torch.__version__,
        "latency_batch": cfg.latency_batch, "throughput_batch": cfg.throughput_batch,
        "warmup": cfg.warmup, "latency_ms": {}, "throughput_sps": {}, "setup_s": {},
    }
    with tempfile.TemporaryDirectory() as tmp, torch.inference_mode():
        for backend in cfg.backends:
            start = time.perf_counter()
            path = onnx_path
            if backend == "onnxruntime" and path is None:
                with torch.inference_mode(False):
                    path = export_onnx(model, sample, Path(tmp) / "model.onnx").path
            make = _runners(model, backend, path, threads)
            first = make(small)
            first()  # torch.compile compiles here; counted as setup, not latency
            result["setup_s"][backend] = round(time.perf_counter() - start, 2)
            lat = time_calls(first, warmup=cfg.warmup, repeats=cfg.repeats)
            result["latency_ms"][backend] = _latency_ms(lat)
            thr = time_calls(make(large), warmup=max(1, cfg.warmup // 5), repeats=cfg.throughput_repeats)
            result["throughput_sps"][backend] = _throughput(thr, cfg.throughput_batch)
    return result


def format_bench(rows: dict[str, dict[str, Any]]) -> str:
    """A markdown table: batch-1 latency (median [p25, p75] ms) and batch-256 throughput per backend."""
    lines = ["| Model | Backend | Latency b=1 median (ms) | p25-p75 (ms) | Throughput b=256 (samples/s) |",
             "|---|---|---|---|---|"]
    for name, r in rows.items():
        for backend, lat in r["latency_ms"].items():
            thr = r["throughput_sps"][backend]["median"]
            lines.append(f"| {name} | {backend} | {lat['median']:.3f} | {lat['p25']:.3f}-{lat['p75']:.3f} "
                         f"| {thr:,.0f} |")
    return "\n".join(lines)
