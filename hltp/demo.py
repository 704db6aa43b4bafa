"""The end-to-end demo: simulate -> prepare -> teacher -> student (KDM) -> evaluate -> plots.

Everything is written under one folder::

    DIR/demo.json             the demo's options (a rerun must use the same ones)
    DIR/sim/                  simulated NGSIM raw recording
    DIR/data/                 prepared samples (a rerun is a cache hit)
    DIR/teacher/ DIR/student/ training runs (a rerun resumes or finds them finished)
    DIR/eval_<model>.json     test-split reports of teacher, student and constant velocity
    DIR/training_curves.png   loss and validation RMSE per epoch
    DIR/predictions.png       a few test samples: history, truth, predictions, heat map

The demo must finish in minutes on two CPU cores, so it trains small versions
of the models (:data:`DEMO_MODEL_OVERRIDES`) on a seeded subset of the training
samples (``max_train_samples``) for a few epochs, and scores a seeded subset of
the test split (``max_eval_samples``; the reports give both counts). Its figures show the pipeline
working, not the paper's accuracy; ``benchmarks/acceptance_us101.py`` trains the
full-size models.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from hltp.errors import UserError
from hltp.io import atomic_write_json

# Small model sizes for a CPU demo; the defaults are the paper's (teacher 453 K, student 127 K).
DEMO_MODEL_OVERRIDES = {
    "teacher": ["temporal.embed=16", "temporal.hidden=32", "temporal.heads=2", "spatial.channels=16",
                "spatial.heads=2", "spatial.head_features=8", "itransformer.d_model=16",
                "itransformer.heads=2", "itransformer.ff=32", "itransformer.layers=1",
                "decoder.hidden=32"],
    "student": ["hidden=32", "encoding=16", "decoder.hidden=32"],
}


@dataclass
class DemoConfig:
    minutes: float = 2.0
    lanes: int = 3
    seed: int = 0
    epochs: int = 3
    batch_size: int = 32
    lr: float = 3e-3
    max_train_samples: int = 8000
    max_val_samples: int = 500
    max_eval_samples: int = 2000
    progress: bool = True


def _simulate(cfg: DemoConfig, sim_dir: Path, log: Callable[[str], None]) -> None:
    from hltp.data.simulate import SimulationConfig
    from hltp.data.simulate_output import simulate_to_folder

    if list(sim_dir.glob("trajectories-*.txt")) and list(sim_dir.glob("*.summary.json")):
        log(f"simulation: reusing {sim_dir}")
        return
    sim_cfg = SimulationConfig(minutes=cfg.minutes, lanes=cfg.lanes, seed=cfg.seed)
    path, _, summary = simulate_to_folder(sim_cfg, sim_dir, progress=cfg.progress)
    log(f"simulation: {summary['vehicles']:,} vehicles, {summary['rows']:,} rows -> {path}")


def _train(kind: str, cfg: DemoConfig, data: Path, run: Path, teacher: Path | None,
           log: Callable[[str], None]) -> None:
    from hltp.runs import TrainRequest, train

    overrides = [f"model.{o}" for o in DEMO_MODEL_OVERRIDES[kind]] + [
        f"train.max_train_samples={cfg.max_train_samples}",
        f"train.max_val_samples={cfg.max_val_samples}", f"train.progress={cfg.progress}",
        f"train.lr={cfg.lr}"]
    resume = (run / "checkpoint.pt").exists()
    log(f"{kind}: {'resuming' if resume else 'training'} {run} ({cfg.epochs} epochs on "
        f"{cfg.max_train_samples or 'all'} training samples)")
    train(TrainRequest(kind=kind, data=str(data), out=str(run), teacher=str(teacher) if teacher else None,
                       overrides=overrides, epochs=cfg.epochs, batch_size=cfg.batch_size, seed=cfg.seed,
                       resume=resume))


def _prediction_figure(out: Path, data: Path, runs: dict[str, Path]) -> Path:
    from hltp.data.dataset import open_prepared
    from hltp.models.constant_velocity import ConstantVelocity
    from hltp.plots import plot_predictions
    from hltp.runs import load_run_model

    test = open_prepared(data).split("test")
    batch = test.batch(np.linspace(0, len(test) - 1, 4).astype(np.int64))
    preds = {}
    with torch.no_grad():
        for name, run in runs.items():
            model, _, _ = load_run_model(run)
            preds[name] = model(batch)
        preds["cv"] = ConstantVelocity(fut_len=batch.fut_len)(batch)
    return plot_predictions(preds, batch.hist, batch.fut, out / "predictions.png")


def run_demo(out_dir: str | Path, cfg: DemoConfig, log: Callable[[str], None] = print) -> list[dict]:
    """Run (or finish) the demo in ``out_dir``; returns the evaluation reports."""
    from hltp.data.prepare import PrepareConfig, prepare
    from hltp.evaluate import EvalConfig, evaluate_baseline, evaluate_run
    from hltp.plots import plot_training_curves

    out = Path(out_dir)
    settings = {k: v for k, v in asdict(cfg).items() if k != "progress"}
    marker = out / "demo.json"
    if marker.exists():
        import json

        try:
            previous = json.loads(marker.read_text())
        except ValueError:
            raise UserError(f"{marker}: unreadable; remove {out} or choose another --out") from None
        if previous != settings:
            raise UserError(f"{out}: holds a demo made with other options ({previous}); "
                            "rerun with those options or choose another --out")
    elif out.exists() and any(out.iterdir()):
        raise UserError(f"{out}: exists and is not a demo folder; choose another --out")
    atomic_write_json(marker, settings)

    _simulate(cfg, out / "sim", log)
    result = prepare("ngsim", [str(out / "sim")], out / "data", PrepareConfig(), progress=cfg.progress,
                     log=lambda _msg: None)
    splits = {k: v["samples"] for k, v in result.manifest["splits"].items()}
    log(f"prepared: {'cache hit' if result.cache_hit else 'written'} {out / 'data'} {splits}")
    runs = {"teacher": out / "teacher", "student": out / "student"}
    _train("teacher", cfg, out / "data", runs["teacher"], None, log)
    _train("student", cfg, out / "data", runs["student"], runs["teacher"], log)

    ecfg = EvalConfig(progress=cfg.progress, max_samples=cfg.max_eval_samples, seed=cfg.seed)
    reports = [evaluate_run(runs["teacher"], out / "data", ecfg),
               evaluate_run(runs["student"], out / "data", ecfg),
               evaluate_baseline("cv", out / "data", ecfg)]
    for r in reports:
        atomic_write_json(out / f"eval_{r['model']}.json", r)
    plot_training_curves({k: v / "metrics.csv" for k, v in runs.items()}, out / "training_curves.png")
    _prediction_figure(out, out / "data", runs)
    return reports
