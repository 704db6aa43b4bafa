"""``learning-curve``: RMSE against the number of real training vehicles, with and without
simulator pretraining and mirroring.

Each point trains the teacher on 25 / 50 / 100 % of the real training split's vehicles
(:func:`hltp.data.subset.vehicle_subset`, a seeded choice; validation and test splits
unchanged), four ways: from scratch or fine-tuned (``--init``) from a teacher pretrained
on simulated traffic of the calibrated ``us101`` preset, each with and without
``train.mirror``. The simulated recording (:data:`SIM_MINUTES` per budget; the hours are
in the notes) is simulated and prepared once under ``OUT/learning-curve/``, the way
``--data`` was prepared where that is a positions-only CSV (the US-101 excerpt). Every run is
scored on the same test samples of ``--data`` against constant velocity.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from hltp.data.cache import check_output_folder, make_folder
from hltp.data.prepare import PrepareConfig, prepare
from hltp.data.simulate.like_real import csv_options, write_like
from hltp.data.simulate.output import write_simulation
from hltp.data.simulate.presets import preset_config
from hltp.data.simulate.traffic import simulate
from hltp.data.subset import vehicle_subset
from hltp.experiments.report import (ExperimentResult, Table, delta_cell, seed_columns, spread_legend,
                                     versus)
from hltp.experiments.runner import RunSpec, Runner
from hltp.experiments.stats import cell
from hltp.plots.learning_curve import plot_learning_curve

TITLE = "Learning curve: RMSE (m) against the share of real training vehicles, with and without simulator pretraining"
FRACTIONS = (0.25, 0.5, 1.0)
KIND = "teacher"
PRESET = "us101"
SIM_MINUTES = {"tiny": 1.0, "cpu": 30.0, "paper": 600.0}  # simulated per budget (pretraining data)
SIM_SEED = 101
SUBSET_SEED = 0


def simulated_data(runner: Runner) -> tuple[Path, float]:
    """The prepared simulated recording for pretraining (made once) and its hours.

    It is prepared as ``--data`` was where that is a positions-only CSV
    (:mod:`hltp.data.simulate.like_real`): speeds and lanes from positions on both sides.
    """
    minutes = SIM_MINUTES.get(runner.budget.name, SIM_MINUTES["cpu"])
    root = runner.out / "learning-curve"
    name = f"sim-{PRESET}-{minutes:g}min"
    raw, like, data = root / name, root / f"{name}-like-real" / "trajectories.csv", root / f"{name}-data"
    options = csv_options(runner.data)
    if not list(raw.glob("*.summary.json")) or (options is not None and not like.exists()):
        check_output_folder(raw)
        make_folder(raw)
        result = simulate(preset_config(PRESET, minutes=minutes, seed=SIM_SEED))
        write_simulation(result, raw)
        if options is not None:
            make_folder(like.parent)
            write_like(result, like, options)
    if options is None:
        prepare("ngsim", [raw], data, PrepareConfig(), progress=runner.progress)  # a cache hit on reruns
    else:
        prepare("csv", [like], data, PrepareConfig(read=dataclasses.replace(options, progress=runner.progress)),
                progress=runner.progress)
    return data, minutes / 60


def real_data(runner: Runner, fraction: float) -> str:
    if fraction == 1.0:
        return str(runner.data)
    folder = runner.out / "learning-curve" / f"real-{fraction * 100:g}pct"
    vehicle_subset(runner.data, folder, fraction, seed=SUBSET_SEED)
    return str(folder)


def specs(runner: Runner, sim: Path) -> dict[tuple[float, bool, bool], RunSpec]:
    """(fraction, pretrained, mirrored) -> its run."""
    out = {}
    for mirror in (False, True):
        m = ("train.mirror=true",) if mirror else ()
        pre = RunSpec(f"lc_pretrain_sim{'_mirror' if mirror else ''}", KIND, m, data=str(sim))
        for f in FRACTIONS:
            data = real_data(runner, f)
            for pretrained in (False, True):
                name = f"lc_real{f * 100:g}{'_pre' if pretrained else ''}{'_mirror' if mirror else ''}"
                out[(f, pretrained, mirror)] = RunSpec(name, KIND, m, data=data,
                                                       init=pre if pretrained else None)
    return out


def _label(pretrained: bool, mirror: bool) -> str:
    return ("pretrained on sim" if pretrained else "real only") + (" + mirror" if mirror else "")


def run(runner: Runner) -> ExperimentResult:
    sim, hours = simulated_data(runner)
    runs = specs(runner, sim)
    runner.train_all([(spec, seed) for spec in runs.values() for seed in runner.seeds])
    cv = runner.evaluate_cv()
    cv5 = cv["rmse_m"][-1]
    scores = {key: runner.rmse_by_seed(spec) for key, spec in runs.items()}
    vehicles = {f: runner.manifest["splits"]["train"]["vehicles"] if f == 1.0 else None for f in FRACTIONS}
    for f in FRACTIONS:
        if vehicles[f] is None:
            vehicles[f] = vehicle_subset(runner.data, Path(real_data(runner, f)), f, seed=SUBSET_SEED)[
                "splits"]["train"]["vehicles"]
    head = ["real training vehicles", "recipe", "1 s", "2 s", "3 s", "4 s", "5 s", "AVG", "5 s / CV",
            "Δ 5 s vs real only"]
    table, rows = [], []
    for (f, pretrained, mirror), per_seed in scores.items():
        base = scores[(f, False, False)]
        delta, within = versus(per_seed, base, column=4) if (pretrained or mirror) else (None, None)
        ratio = [s[4] / cv5 for s in per_seed]
        table.append([f"{f:.0%} ({vehicles[f]})", _label(pretrained, mirror),
                      *(cell([s[j] for s in per_seed]) for j in range(6)), cell(ratio), delta_cell(delta, within)])
        rows.append({"train_vehicle_fraction": f, "train_vehicles": vehicles[f], "pretrained": pretrained,
                     "mirror": mirror, "run": runs[(f, pretrained, mirror)].name, **seed_columns(per_seed),
                     "ratio_5s_vs_cv_mean": round(sum(ratio) / len(ratio), 4),
                     "delta_5s_vs_real_only": delta, "within_seed_spread": within})
    table.append(["-", "CV (constant velocity)", *(f"{v:.3f}" for v in cv["rmse_m"]), f"{cv['rmse_avg_m']:.3f}",
                  "1.000", "-"])
    curve = {_label(p, m): {f: [s[4] for s in scores[(f, p, m)]] for f in FRACTIONS}
             for p in (False, True) for m in (False, True)}
    plot = plot_learning_curve(curve, cv5, runner.out / "learning-curve.png",
                               title=f"{KIND} on {runner.data_label}, {runner.budget.name} budget, "
                                     f"{len(runner.seeds)} seed(s); pretraining: {hours:.3g} h simulated")
    return ExperimentResult(
        "learning-curve", TITLE, [Table(head, table, f"The {KIND}, mean ± std over seeds:")], rows,
        notes=[spread_legend(len(runner.seeds)),
               f"Pretraining data: {hours:.3g} simulated hours of the calibrated '{PRESET}' preset "
               f"(seed {SIM_SEED}, `{sim}`), trained under the same budget as every other run; a "
               "pretrained run then trains on the real vehicles with `--init`, from the weights "
               "of the pretraining run of its seed (mirrored when it is).",
               f"The real subsets keep a seeded random {', '.join(f'{f:.0%}' for f in FRACTIONS[:-1])} of the "
               "training split's vehicles (seed 0); validation and test splits are unchanged, so every row "
               "is scored on the same test samples."],
        plots=[plot, plot.with_suffix(".svg")])
