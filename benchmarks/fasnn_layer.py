"""Forward+backward time per batch: ``fasnn.FASNN`` against a plain ``snntorch.Leaky``.

Both layers are ``Linear(64, 64)`` followed by a spiking neuron of 64 units, run
over T = 16 steps for a batch of 256, and trained through
``loss = sum(spikes) + sum(last voltage)`` (plus the spectrum for FASNN's
features). The two are timed interleaved in the same process, so both see the
same machine load; the script prints the median wall-clock and process-CPU time of ``--repeats``
passes and the ratios FASNN / Leaky (target: <= 1.5). On a shared CPU the CPU
time is the steadier figure; with ``--threads 1`` it is the work done.

    python benchmarks/fasnn_layer.py
    python benchmarks/fasnn_layer.py --repeats 50 --threads 2 --compile inductor

``--compile inductor`` compiles both models with ``torch.compile`` (inductor
generates C++ on CPU, so it needs a compiler and a warm-up of tens of seconds);
``aot_eager`` traces without code generation.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from pathlib import Path

import snntorch
import torch
from torch import Tensor, nn

from fasnn import FASNN
from hltp.runtime.machine import format_stamp, machine_stamp

VARIANTS = {"SNN": (False, False), "A-SNN": (True, False), "F-SNN": (False, True), "FA-SNN": (True, True)}


class LeakyLayer(nn.Module):
    """``Linear(F, H)`` + ``snntorch.Leaky`` run over a (T, B, F) sequence."""

    def __init__(self, in_features: int, hidden: int) -> None:
        super().__init__()
        self.synapse = nn.Linear(in_features, hidden)
        self.neuron = snntorch.Leaky(beta=math.exp(-1.0), threshold=1.0)

    def forward(self, x: Tensor) -> Tensor:
        currents = self.synapse(x)  # (T, B, H)
        mem = torch.zeros_like(currents[0])  # (B, H)
        spikes = []
        for current in currents.unbind(0):
            spk, mem = self.neuron(current, mem)
            spikes.append(spk)
        return torch.stack(spikes).sum() + mem.sum()


class FASNNLoss(nn.Module):
    """The same loss through ``FASNN``, including its features (spectrum when enabled)."""

    def __init__(self, in_features: int, hidden: int, adaptive: bool, fourier: bool) -> None:
        super().__init__()
        self.layer = FASNN(in_features, hidden, adaptive_threshold=adaptive, fourier=fourier)

    def forward(self, x: Tensor) -> Tensor:
        out = self.layer(x)
        return out.spikes.sum() + out.features().sum()


def time_step(model: nn.Module, x: Tensor, sync) -> tuple[float, float]:
    """Wall-clock and process CPU seconds for one forward + backward pass."""
    model.zero_grad(set_to_none=True)
    sync()
    wall, cpu = time.perf_counter(), time.process_time()
    model(x).backward()
    sync()
    return time.perf_counter() - wall, time.process_time() - cpu


def get_args_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description="Time FASNN vs snntorch.Leaky forward+backward per batch.")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--steps", type=int, default=16, help="time steps T")
    parser.add_argument("--features", type=int, default=64, help="input and hidden size")
    parser.add_argument("--repeats", type=int, default=30, help="timed passes per model")
    parser.add_argument("--warmup", type=int, default=5, help="untimed passes per model")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--compile", choices=["none", "aot_eager", "inductor"], default="none",
                        help="torch.compile backend for both models")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--json", help="write the medians (ms) and the machine here")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = get_args_parser().parse_args(argv)
    torch.manual_seed(0)
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    x = torch.randn(args.steps, args.batch_size, args.features, device=device)  # (T, B, F)
    models = {"Leaky": LeakyLayer(args.features, args.features)}
    for name in args.variants:
        models[name] = FASNNLoss(args.features, args.features, *VARIANTS[name])
    for name, model in models.items():
        model.to(device)
        if args.compile != "none":
            models[name] = torch.compile(model, backend=args.compile)
    walls: dict[str, list[float]] = {name: [] for name in models}
    cpus: dict[str, list[float]] = {name: [] for name in models}
    for i in range(args.warmup + args.repeats):
        for name, model in models.items():  # interleaved: all see the same load
            wall, cpu = time_step(model, x, sync)
            if i >= args.warmup:
                walls[name].append(wall)
                cpus[name].append(cpu)
    stamp = machine_stamp(args.threads)
    print(f"machine: {format_stamp(stamp)}")
    print(f"batch {args.batch_size}, T = {args.steps}, {args.features} -> {args.features}, "
          f"{args.threads} thread(s), device {device}, compile {args.compile}; "
          f"medians of {args.repeats} forward+backward passes")
    wall_ref, cpu_ref = statistics.median(walls["Leaky"]), statistics.median(cpus["Leaky"])
    medians = {}
    for name in models:
        wall, cpu = statistics.median(walls[name]), statistics.median(cpus[name])
        medians[name] = {"wall_ms": 1e3 * wall, "cpu_ms": 1e3 * cpu}
        print(f"{name:>7}: wall {1e3 * wall:7.2f} ms (ratio to Leaky {wall / wall_ref:.2f})   "
              f"cpu {1e3 * cpu:7.2f} ms (ratio {cpu / cpu_ref:.2f})")
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "medians": medians, "machine": stamp},
                                              indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
