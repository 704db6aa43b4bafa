"""Training and inference speed of the teacher, the student and CS-LSTM on CPU.

Per model (registry defaults, random-but-valid batches from
``hltp.data.synthetic``), prints:

- ``train``: samples/s of one training step at ``--batch`` (objective forward,
  backward, Adam step), the supervised objective of ``build_objective``;
  ``student-kdm`` is the student's real training step, KDM distillation
  against a default-size (untrained) teacher run in eval mode inside it
  (its ``infer`` and ``latency`` are the student's); ``student-kdm-cached``
  the same step reading the teacher's outputs from a built teacher-output
  cache (``hltp.training.teacher_cache``; the row look-up is timed with the step);
- ``infer``: samples/s of ``model(batch)`` in eval mode under ``inference_mode``
  (as ``hltp eval``) at ``--batch``;
- ``latency``: milliseconds of one eval forward at batch 1.

Then, from the same run: this machine's fp32 GEMM rate, the teacher's
training FLOPs per sample and the fraction of that compute bound it reaches,
its evaluation rate, teacher / CS-LSTM and KDM / student-alone training ratios.

Each figure is the median of ``--repeats`` timed passes after ``--warmup``
untimed ones, in wall-clock time and, in brackets, in process CPU time. The
machine (CPU model, torch's CPU capability, threads: ``machine_stamp``) and the
load average are printed (``--json``: written with every figure), because on a shared
machine they decide the numbers; there the CPU-time figures with
``--threads 1`` are the steadiest (the work done, not the waiting).

    python benchmarks/model_speed.py
    python benchmarks/model_speed.py --models teacher --repeats 5 --threads 2
    python benchmarks/model_speed.py --models teacher cslstm --precision fp32 bf16
    python benchmarks/model_speed.py --models teacher --occupancy 0.02   # as sparse as US-101
    python benchmarks/model_speed.py --models teacher --batch 64 --threads 1 --profile 10

``--occupancy`` sets how many neighbours the synthetic scenes hold: the teacher's
temporal encoder runs on the present agents only, so its speed depends on it.

``--precision bf16`` runs the forwards under CPU autocast, as ``hltp train``
and ``hltp eval --precision bf16`` do: a gain only on CPUs with bf16 matrix
units (AMX, AVX512-BF16), where its GEMM rate is printed beside fp32's. The
commands refuse bf16 on other CPUs; this script measures it there too (the
recurrent layers then run in fp32, ``hltp.runtime.precision.run_recurrent``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from hltp.runtime.allocator import keep_freed_memory
from hltp.runtime.machine import format_stamp, machine_stamp
from hltp.data.synthetic import MemorySampleSet, synthetic_batch
from hltp.runtime.distributed import DistEnv
from hltp.models.registry import MODEL_KINDS, build_model, default_config
from hltp.training.registry import build_objective
from hltp.runtime.precision import PRECISIONS, autocast
from hltp.training.teacher_cache import taught_split
from hltp_energy.counts import count_operations

KDM = "student-kdm"  # the student trained by distillation from a teacher
KDM_CACHED = "student-kdm-cached"  # the same, the teacher's outputs read from its cache


def median_seconds(fn: Callable[[], object], warmup: int, repeats: int) -> tuple[float, float]:
    """Median (wall-clock, process CPU) seconds of one call of ``fn``."""
    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu)


def measure(kind: str, batch_size: int, warmup: int, repeats: int,
            precision: str = "fp32", occupancy: float = 0.4, profile: int = 0) -> dict[str, tuple[float, float]]:
    torch.manual_seed(0)
    distilled = kind in (KDM, KDM_CACHED)
    teacher = build_model("teacher", default_config("teacher")).eval() if distilled else None
    model_kind = "student" if distilled else kind
    model = build_model(model_kind, default_config(model_kind))
    objective = build_objective(model_kind, model, teacher=teacher)
    optimizer = torch.optim.Adam([p for p in objective.parameters() if p.requires_grad], lr=1e-4)
    batch = synthetic_batch(batch_size, occupancy=occupancy)
    single = synthetic_batch(1, seed=1, occupancy=occupancy)
    samples, idx = MemorySampleSet(batch), np.arange(batch_size)
    workdir = tempfile.TemporaryDirectory()
    if kind == KDM_CACHED:
        samples = taught_split(samples, split="train", indices=idx, teacher=teacher, teacher_sha="bench",
                               data_hash="bench", base=workdir.name, batch_size=256,
                               env=DistEnv(rank=0, world=1, local_rank=0, device="cpu"))

    def train_step() -> None:
        optimizer.zero_grad(set_to_none=True)
        with autocast("cpu", precision):  # as hltp train --precision
            loss = objective(samples.batch(idx) if kind == KDM_CACHED else batch).total
        loss.backward()
        optimizer.step()

    objective.train()
    train_s = median_seconds(train_step, warmup, repeats)
    model.eval()
    with torch.inference_mode(), autocast("cpu", precision):  # as hltp eval runs
        infer_s = median_seconds(lambda: model(batch), warmup, repeats)
        latency_s = median_seconds(lambda: model(single), warmup, repeats)
        if profile:
            print_profile(f"{kind} {precision} infer, batch {batch_size}", lambda: model(batch), profile)
    if profile:
        objective.train()
        print_profile(f"{kind} {precision} train step, batch {batch_size}", train_step, profile)
    workdir.cleanup()
    return {"train": tuple(batch_size / t for t in train_s), "infer": tuple(batch_size / t for t in infer_s),
            "latency_ms": tuple(1e3 * t for t in latency_s)}


def print_profile(title: str, fn: Callable[[], object], rows: int) -> None:
    """The ``rows`` operators of ``fn`` (3 calls under ``torch.profiler``) with the most self CPU time."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(3):
            fn()
    print(f"\nprofile: {title} (3 calls)")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows))


def cell(wall_cpu: tuple[float, float]) -> str:
    return f"{wall_cpu[0]:.1f} ({wall_cpu[1]:.1f})"


def gemm_gflops(warmup: int, repeats: int, precision: str = "fp32") -> tuple[float, float]:
    """This machine's matrix-product rate at ``precision`` and the current threads, GFLOP/s
    (wall, CPU): the compute bound the models are measured against."""
    dtype = torch.bfloat16 if precision == "bf16" else torch.float32
    a, b = torch.randn(2048, 512, dtype=dtype), torch.randn(512, 512, dtype=dtype)
    flops = 2 * 2048 * 512 * 512
    return tuple(flops / t / 1e9 for t in median_seconds(lambda: a @ b, warmup, 5 * repeats))


def train_flops_per_sample(kind: str, batch_size: int, occupancy: float) -> float:
    """FLOPs of one training sample: 2 x the forward's MACs (counted by hltp_energy) x 3, the
    usual estimate of forward + backward (the backward takes about twice the forward)."""
    torch.manual_seed(0)
    model = build_model(kind, default_config(kind))
    objective = build_objective(kind, model).train()
    batch = synthetic_batch(batch_size, occupancy=occupancy)
    macs = count_operations(objective, batch, samples=batch_size).total().macs
    return 6.0 * macs / batch_size


def ratio(a: tuple[float, float], b: tuple[float, float]) -> str:
    return f"{a[0] / b[0]:.2f}x wall, {a[1] / b[1]:.2f}x CPU"


def summary(results: dict, args, precision: str) -> None:
    """The speed figures: ratios within this run and the fraction of the compute bound."""
    print(f"\n{precision}:")
    gemm = gemm_gflops(args.warmup, args.repeats, precision)
    print(f"{precision} GEMM (2048x512 @ 512x512): {gemm[0]:.1f} GFLOP/s wall, {gemm[1]:.1f} GFLOP/s CPU "
          f"at {torch.get_num_threads()} thread(s)")
    if "teacher" in results:
        teacher = results["teacher"]["train"]
        flops = train_flops_per_sample("teacher", args.batch, args.occupancy)
        bound = tuple(1e9 * g / flops for g in gemm)
        print(f"teacher train: {flops / 1e6:.0f} MFLOP/sample (6 x forward MACs) -> compute bound "
              f"{bound[0]:.0f} samples/s wall ({bound[1]:.0f} CPU); reached {teacher[0] / bound[0]:.0%} "
              f"wall, {teacher[1] / bound[1]:.0%} CPU")
        print(f"teacher eval (infer): {cell(results['teacher']['infer'])} samples/s")
        if "cslstm" in results:
            print(f"teacher / CS-LSTM train samples/s: {ratio(teacher, results['cslstm']['train'])}")
    if "student" in results:
        for kind in (KDM, KDM_CACHED):
            if kind in results:
                print(f"{kind} / student alone train samples/s: "
                      f"{ratio(results[kind]['train'], results['student']['train'])}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", choices=[*MODEL_KINDS, KDM, KDM_CACHED],
                        default=[*MODEL_KINDS, KDM, KDM_CACHED])
    parser.add_argument("--batch", type=int, default=256, help="batch size of the train/infer figures")
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    parser.add_argument("--precision", nargs="+", choices=PRECISIONS, default=["fp32"],
                        help="forwards under autocast as hltp train/eval --precision; several are "
                             "measured side by side, with their ratios")
    parser.add_argument("--occupancy", type=float, default=0.4,
                        help="share of the 39 neighbour cells holding a vehicle (0.4: dense traffic, "
                             "16 neighbours; the US-101 excerpt has 0.02, the simulator's default 0.09)")
    parser.add_argument("--profile", type=int, default=0, metavar="N",
                        help="also print the N operators with the most self CPU time in each model's "
                             "training step and inference (torch.profiler)")
    parser.add_argument("--json", help="write every figure ([wall, CPU] pairs) and the machine here")
    args = parser.parse_args()
    kept = keep_freed_memory()  # as every hltp compute command (HLTP_KEEP_FREED_MEMORY=0: not)
    if not 0.0 <= args.occupancy <= 1.0:
        parser.error(f"--occupancy must be within [0, 1], got {args.occupancy}")
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    stamp = machine_stamp()
    print(f"machine: {format_stamp(stamp)}")
    print(f"load average {load}, freed memory kept for reuse: {'yes' if kept else 'no'} "
          "(hltp.runtime.allocator)")
    print(f"{'model':<23} {'train samples/s':>15} {'infer samples/s':>20} {'latency ms (B=1)':>20}"
          f"   (batch {args.batch}, occupancy {args.occupancy}, median of {args.repeats}; wall (CPU))")
    results: dict[str, dict] = {}
    for precision in args.precision:
        results[precision] = {}
        for kind in args.models:
            r = results[precision][kind] = measure(kind, args.batch, args.warmup, args.repeats, precision,
                                                   args.occupancy, args.profile)
            name = kind if len(args.precision) == 1 else f"{kind} {precision}"
            print(f"{name:<23} {cell(r['train']):>15} {cell(r['infer']):>20} {cell(r['latency_ms']):>20}",
                  flush=True)
    for precision in args.precision:
        summary(results[precision], args, precision)
    if "fp32" in results and "bf16" in results:
        print("\nbf16 / fp32:")
        for kind in args.models:
            for figure in ("train", "infer"):
                print(f"  {kind} {figure}: {ratio(results['bf16'][kind][figure], results['fp32'][kind][figure])}")
    print(f"load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "results": results, "machine": stamp},
                                              indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
