"""int8 graphs (``hltp-export onnx ... --quantize int8``) and what quantization costs.

onnxruntime's dynamic quantization stores the weights of ``MatMul``/``Gemm``
(and other supported ops) as int8 and quantizes their activations per call
from the observed range, so it needs no calibration data. What it changes is
measured, not assumed (:func:`compare_graphs`): on the same inputs, the largest
difference of every head from the float32 graph, the RMSE (m) of the most
likely mode's trajectory against the ground truth for both, and the median
latency of both at batch 1 and batch 256, timed alternately on this machine.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from hltp_export.onnx import HEAD_NAMES, ort_session

QUANTIZATIONS = ("int8",)


def quantize_int8(src: str | Path, dst: str | Path) -> None:
    """Dynamic int8 quantization of the graph at ``src`` into ``dst`` (weights int8)."""
    import logging

    from onnxruntime.quantization import QuantType, quantize_dynamic

    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)  # it advises shape-inference pre-processing on the root logger
    try:
        quantize_dynamic(str(src), str(dst), weight_type=QuantType.QInt8)
    finally:
        root.setLevel(level)


def _rmse(out: dict[str, np.ndarray], fut: np.ndarray) -> float:
    traj = out["traj"]
    if "lat_prob" in out:
        best = (out["lon_prob"][:, :, None] * out["lat_prob"][:, None, :]).reshape(len(traj), -1).argmax(1)
    else:
        best = np.zeros(len(traj), np.int64)
    mean = traj[np.arange(len(traj)), best, :, :2]
    return float(np.sqrt(((mean - fut) ** 2).sum(-1).mean()))


def _tile(feed: dict[str, np.ndarray], size: int) -> dict[str, np.ndarray]:
    reps = -(-size // len(next(iter(feed.values()))))
    return {k: np.concatenate([v] * reps)[:size] for k, v in feed.items()}


def _latency_ms(sessions: list, feed: dict[str, np.ndarray], heads: list[str], repeats: int) -> list[float]:
    """Median ms per call of each session, calls alternating so that load hits both alike."""
    for s in sessions:
        s.run(heads, feed)  # warm-up
    times: list[list[float]] = [[] for _ in sessions]
    for _ in range(repeats):
        for i, s in enumerate(sessions):
            t0 = time.perf_counter()
            s.run(heads, feed)
            times[i].append((time.perf_counter() - t0) * 1e3)
    return [statistics.median(t) for t in times]


def compare_graphs(fp32: str | Path, int8: str | Path, feed: dict[str, np.ndarray], fut: np.ndarray | None,
                   *, threads: int = 1, repeats: int = 50) -> dict[str, Any]:
    """Parity, RMSE and latency of the int8 graph against the float32 one on ``feed``.

    ``fut`` (B, T_f, 2) is the ground truth of the samples (``None``: synthetic, no RMSE).
    """
    a, b = ort_session(fp32, threads=threads), ort_session(int8, threads=threads)
    heads = [o.name for o in a.get_outputs() if o.name in HEAD_NAMES]
    want = dict(zip(heads, a.run(heads, feed)))
    got = dict(zip(heads, b.run(heads, feed)))
    report: dict[str, Any] = {
        "samples": int(len(want["traj"])), "threads": threads,
        "size_bytes": {"fp32": Path(fp32).stat().st_size, "int8": Path(int8).stat().st_size},
        "max_abs_diff": {h: float(np.abs(got[h] - want[h]).max()) for h in heads},
        "max_abs_diff_traj_mean_m": float(np.abs(got["traj"][..., :2] - want["traj"][..., :2]).max()),
    }
    if fut is not None:
        report["rmse_m"] = {"fp32": _rmse(want, fut), "int8": _rmse(got, fut)}
    one = {k: v[:1] for k, v in feed.items()}
    report["latency_ms"] = {}
    for size, feed_n, reps in ((1, one, repeats), (256, _tile(feed, 256), max(5, repeats // 10))):
        fp, q = _latency_ms([a, b], feed_n, heads, reps)
        report["latency_ms"][f"batch_{size}"] = {"fp32": fp, "int8": q}
    return report


def format_comparison(report: dict[str, Any]) -> list[str]:
    """The lines ``hltp-export`` prints for :func:`compare_graphs`."""
    size = report["size_bytes"]
    lines = [f"int8 vs fp32 on {report['samples']} samples: file {size['int8'] / 1e6:.2f} MB vs "
             f"{size['fp32'] / 1e6:.2f} MB; max |int8 - fp32|: "
             + ", ".join(f"{k} {v:.3g}" for k, v in report["max_abs_diff"].items())
             + f" (trajectory means {report['max_abs_diff_traj_mean_m']:.3g} m)"]
    if "rmse_m" in report:
        r = report["rmse_m"]
        lines.append(f"RMSE of the most likely mode: int8 {r['int8']:.4f} m, fp32 {r['fp32']:.4f} m "
                     f"({r['int8'] - r['fp32']:+.4f} m)")
    for key, t in report["latency_ms"].items():
        lines.append(f"onnxruntime {key.replace('_', ' ')} median ({report['threads']} thread(s)): int8 "
                     f"{t['int8']:.3f} ms, fp32 {t['fp32']:.3f} ms ({t['fp32'] / t['int8']:.2f}x)")
    return lines
