"""A side-by-side table: the student's decoder and readout variants on the real US-101 excerpt.

Every variant is a KDM student distilled from the same teacher with one
CPU recipe (3 epochs over all training samples, batch 64, lr 2e-3, 2000
validation samples), once per seed. For each finished run the script scores
all test samples (RMSE at 1-5 s on the most likely predicted maneuver), counts
operations and energy on 256 test samples (``hltp energy``'s report: 45 nm
fp32 / int8 and Loihi, compute only and with memory traffic) and times
onnxruntime at batch 1 (p50, p99) and batch 256 (``hltp bench``'s code), then
prints the table with the mean over seeds and the seed spread, checks the
efficiency targets and writes ``OUT/efficiency/efficiency.md`` and ``.json``.

    # the data and teacher of benchmarks/acceptance_us101.py:
    python benchmarks/acceptance_us101.py --out runs/us101 --only teacher
    # train (resumable; finished runs are reused), e.g. one seed per process:
    python benchmarks/efficiency.py --out runs/us101 --train --seeds 0
    python benchmarks/efficiency.py --out runs/us101 --train --seeds 1
    # the table, from the finished runs:
    python benchmarks/efficiency.py --out runs/us101

Every variant pins ``model.decoder.kind`` and ``model.readout``, so the table
means the same whatever the defaults are. The students share one teacher-output
cache (``OUT/teacher_cache``). Timings depend on the machine's load: the JSON
records the load average next to them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

from hltp.training.checkpoint import load_checkpoint
from hltp.evaluation.evaluate import EvalConfig, evaluate_run
from hltp.io import atomic_write_json, atomic_write_text
from hltp.runtime.machine import format_stamp, machine_stamp
from hltp.training.runs import TrainRequest, train
from hltp_export.latency import BenchConfig, benchmark
from hltp_energy.report import EnergyConfig, estimate_energy
from hltp_export.runs import load_run
from hltp_export.samples import data_batch

VARIANTS = {  # name -> overrides; each pins the decoder and the readout
    "lstm+features": {"model.decoder.kind": "lstm", "model.readout": "features"},
    "oneshot+features": {"model.decoder.kind": "oneshot", "model.readout": "features"},
    "oneshot-basis8+features": {"model.decoder.kind": "oneshot", "model.decoder.basis": 8,
                                "model.readout": "features"},
    "oneshot+spikes": {"model.decoder.kind": "oneshot", "model.readout": "spikes"},
    "spiking+spikes": {"model.decoder.kind": "spiking", "model.readout": "spikes"},
}
BASELINE = "lstm+features"  # today's student
PRESETS = ("fp32", "int8", "loihi")
RMSE_BAR = 0.03          # 5 s RMSE within 3 % of today's student
ENERGY_FACTOR = 10       # <= 1/10 of today's student (fp32, compute only)
TEACHER_FACTOR = 50      # <= 1/50 of the teacher
THROUGHPUT_TARGET = 30_000  # samples/s at batch 256 on 2 cores
LATENCY_TARGET_MS = 0.1     # batch-1 p50


def folder(out: Path, variant: str, seed: int) -> Path:
    return out / "efficiency" / f"{variant.replace('+', '_')}_s{seed}"


def finished(run: Path) -> bool:
    if not (run / "checkpoint.pt").exists():
        return False
    return bool(load_checkpoint(run).get("finished"))


def train_variant(out: Path, variant: str, seed: int, args) -> None:
    run = folder(out, variant, seed)
    if finished(run):
        print(f"{run}: finished, reused")
        return
    overrides = {"train.max_train_samples": args.train_samples, "train.lr": args.lr,
                 "train.max_val_samples": args.val_samples,
                 "objective.kdm.teacher_cache_dir": str(out / "teacher_cache"), **VARIANTS[variant]}
    start = time.perf_counter()
    train(TrainRequest(kind="student", data=str(out / "data"), out=str(run), overrides=overrides,
                       teacher=str(args.teacher or out / "teacher"), epochs=args.epochs,
                       batch_size=args.batch_size, seed=seed, threads=args.train_threads,
                       resume=(run / "checkpoint.pt").exists()))
    print(f"{run}: trained in {time.perf_counter() - start:.0f} s")


def measure(run: Path, data: Path, bench: BenchConfig | None, *, score: bool = True) -> dict:
    """:func:`measure_run`, kept in ``RUN/efficiency.json`` and reused while the checkpoint is older."""
    cached = run / "efficiency.json"
    if cached.exists() and cached.stat().st_mtime > (run / "checkpoint.pt").stat().st_mtime:
        found = json.loads(cached.read_text())
        if (found["timing"] is not None or bench is None) and (found["rmse_m"] is not None or not score):
            return found
    result = measure_run(run, data, bench, score=score)
    atomic_write_json(cached, result)
    return result


def measure_run(run: Path, data: Path, bench: BenchConfig | None, *, score: bool = True) -> dict:
    """RMSE on the whole test split (``score``), energy on 256 test samples, onnxruntime timings."""
    report = evaluate_run(run, data, EvalConfig()) if score else {"rmse_m": None, "rmse_avg_m": None,
                                                                   "samples": None}
    model = load_run(run).model
    batch = data_batch(data, 256, split="test")
    energy = estimate_energy(model, batch, EnergyConfig(presets=PRESETS))
    timing = benchmark(model, batch, bench) if bench is not None else None
    recipe = load_checkpoint(run)["config"]["train"]
    return {"rmse_m": report["rmse_m"], "rmse_avg_m": report["rmse_avg_m"], "test_samples": report["samples"],
            "energy": energy, "timing": timing, "load": os.getloadavg(), "recipe": recipe}


def _mean(xs):
    return statistics.fmean(xs)


def summarise(variant: str, rows: list[dict]) -> dict:
    """Mean over seeds of the RMSEs, the seed spread (max - min) at 5 s; energy and timings of seed 0."""
    e, t = rows[0]["energy"], rows[0]["timing"]
    scored = [r for r in rows if r["rmse_m"] is not None]
    rmse = [_mean([r["rmse_m"][h] for r in scored]) for h in range(5)] if scored else None
    spread = max(r["rmse_m"][4] for r in scored) - min(r["rmse_m"][4] for r in scored) if scored else 0.0
    out = {"variant": variant, "seeds": len(rows), "rmse_m": rmse, "rmse_5s_spread": spread,
           "params": e["params"], "macs": e["macs_per_sample"], "sops": e["sops_per_sample"],
           "firing_rate": e["firing_rate"], "energy_pj": e["energy_pj"], "ann_energy_pj": e["ann_energy_pj"],
           "total_energy_pj": e["total_energy_pj"], "ann_total_energy_pj": e["ann_total_energy_pj"]}
    if t is not None:
        lat = t["latency_ms"]["onnxruntime"]
        out.update(p50_ms=lat["median"], p99_ms=lat["p99"],
                   throughput=t["throughput_sps"]["onnxruntime"]["median"])
    return out


def _uj(pj: float) -> str:
    return f"{pj / 1e6:.3g}"


def table(rows: list[dict], teacher: dict | None) -> str:
    head = ["variant", "seeds", "params", "1 s", "2 s", "3 s", "4 s", "5 s (spread)", "MACs", "SOPs",
            *(f"{p} µJ" for p in PRESETS), *(f"{p} + mem µJ" for p in PRESETS), "Loihi ANN-eq. µJ",
            "ORT b1 p50/p99 ms", "ORT b256 /s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in ([teacher] if teacher else []) + rows:
        timing = (f"{r['p50_ms']:.3f} / {r['p99_ms']:.3f}", f"{r['throughput']:,.0f}") if "p50_ms" in r \
            else ("-", "-")
        rmse = ([f"{v:.3f}" for v in r["rmse_m"][:4]] + [f"{r['rmse_m'][4]:.3f} (±{r['rmse_5s_spread'] / 2:.3f})"]
                if r["rmse_m"] else ["-"] * 5)
        cells = [r["variant"], str(r["seeds"]), f"{r['params']:,}", *rmse, f"{r['macs'] / 1e6:.3g} M",
                 f"{r['sops']:,.0f}", *(_uj(r["energy_pj"][p]) for p in PRESETS),
                 *(_uj(r["total_energy_pj"][p]) for p in PRESETS), _uj(r["ann_energy_pj"]["loihi"]), *timing]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def targets(rows: dict[str, dict], teacher: dict | None) -> list[str]:
    """The efficiency targets, each 'met' or 'NOT met' with its measured figures."""
    base = rows[BASELINE]
    lines = []

    def check(ok: bool, text: str) -> None:
        lines.append(f"[{'met' if ok else 'NOT met'}] {text}")

    for name in (n for n in rows if n != BASELINE):
        r = rows[name]
        ratio = base["energy_pj"]["fp32"] / r["energy_pj"]["fp32"]
        gap = r["rmse_m"][4] / base["rmse_m"][4] - 1
        check(ratio >= ENERGY_FACTOR, f"{name}: fp32 compute energy {_uj(r['energy_pj']['fp32'])} µJ, "
              f"1/{ratio:.1f} of today's student ({_uj(base['energy_pj']['fp32'])} µJ); target 1/{ENERGY_FACTOR}")
        if teacher is not None:
            t_ratio = teacher["energy_pj"]["fp32"] / r["energy_pj"]["fp32"]
            check(t_ratio >= TEACHER_FACTOR, f"{name}: 1/{t_ratio:.0f} of the teacher; target 1/{TEACHER_FACTOR}")
        check(gap <= RMSE_BAR, f"{name}: 5 s RMSE {r['rmse_m'][4]:.3f} m vs {base['rmse_m'][4]:.3f} m "
              f"({gap:+.1%}, mean of {r['seeds']} seeds); bar +{RMSE_BAR:.0%}")
        if "throughput" in r:
            check(r["throughput"] >= THROUGHPUT_TARGET and r["p50_ms"] <= LATENCY_TARGET_MS,
                  f"{name}: ORT batch 256 {r['throughput']:,.0f}/s (target {THROUGHPUT_TARGET:,}), "
                  f"batch 1 p50 {r['p50_ms']:.3f} ms (target {LATENCY_TARGET_MS})")
        if name.startswith("spiking"):
            check(r["sops"] > 0 and r["energy_pj"]["loihi"] < r["ann_energy_pj"]["loihi"],
                  f"{name}: SOPs {r['sops']:,.0f}/sample, Loihi {_uj(r['energy_pj']['loihi'])} µJ vs ANN-equivalent "
                  f"{_uj(r['ann_energy_pj']['loihi'])} µJ")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/us101", help="folder with data/ and teacher/ of acceptance_us101.py")
    p.add_argument("--teacher", default=None, help="teacher run folder (default: OUT/teacher)")
    p.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--seeds", nargs="*", type=int, default=[0, 1])
    p.add_argument("--train", action=argparse.BooleanOptionalAction, default=False,
                   help="train the variants' runs that are not finished (else: only read finished runs)")
    p.add_argument("--epochs", type=int, default=3)
    p.add_argument("--train-samples", type=int, default=0, help="per epoch, 0 = all")
    p.add_argument("--val-samples", type=int, default=2000)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--threads", type=int, default=2, help="torch and onnxruntime threads for the timings")
    p.add_argument("--train-threads", type=int, default=1, help="torch threads of each training")
    p.add_argument("--bench", action=argparse.BooleanOptionalAction, default=True, help="time onnxruntime")
    args = p.parse_args()

    out = Path(args.out)
    if args.train:
        for seed in args.seeds:
            for variant in args.variants:
                train_variant(out, variant, seed, args)
        return
    data = out / "data"
    bench = BenchConfig(backends=("onnxruntime",), repeats=300, threads=args.threads) if args.bench else None
    measured = {}
    for variant in args.variants:
        runs = [folder(out, variant, s) for s in args.seeds if finished(folder(out, variant, s))]
        if runs:
            rows = [measure(run, data, bench if i == 0 else None) for i, run in enumerate(runs)]
            measured[variant] = {"summary": summarise(variant, rows), "runs": rows}
    if BASELINE not in measured:
        raise SystemExit(f"no finished {BASELINE} run under {out / 'efficiency'}; train first (--train)")
    teacher = None
    teacher_run = Path(args.teacher or out / "teacher")
    if finished(teacher_run):
        teacher = summarise("teacher", [measure(teacher_run, data, None, score=False)])
        scored = out / "acceptance_partial.json"  # acceptance_us101.py scored the same test split
        rows = json.loads(scored.read_text()) if scored.exists() else []
        teacher["rmse_m"] = next((r["rmse_m"] for r in rows if r.get("name") == "teacher"), None)
    summaries = {k: v["summary"] for k, v in measured.items()}
    text = table(list(summaries.values()), teacher)
    checks = targets(summaries, teacher)
    first = measured[BASELINE]["runs"][0]
    stamp = machine_stamp(args.threads)
    recipe = first["recipe"]
    note = (f"{data}: KDM students from one teacher, {recipe['epochs']} epochs of "
            f"{recipe['max_train_samples'] or 'all'} samples, batch {recipe['batch_size']}, lr {recipe['lr']:g}; "
            f"RMSE (m) on all {first['test_samples']:,} test samples, mean over seeds {args.seeds} (± half the "
            f"5 s spread); energy per sample on 256 test samples (seed 0; µJ, compute only, then with "
            f"memory); onnxruntime on {args.threads} threads, load average {os.getloadavg()[0]:.1f}. "
            f"Machine: {format_stamp(stamp)}.")
    print(note + "\n\n" + text + "\n\n" + "\n".join(checks))
    atomic_write_text(out / "efficiency" / "efficiency.md", note + "\n\n" + text + "\n\n" + "\n".join(checks) + "\n")
    atomic_write_json(out / "efficiency" / "efficiency.json",
                      {"note": note, "summary": summaries, "teacher": teacher, "targets": checks,
                       "runs": {k: v["runs"] for k, v in measured.items()}, "args": vars(args),
                       "machine": stamp})


if __name__ == "__main__":
    main()
