"""``comparison``: the paper's Table 1 on your data: CV, CS-LSTM, teacher, student, HLTP++(h).

RMSE at 1-5 s and their average per model, mean ± std over seeds, the difference of
each row's average from HLTP++ (the KDM student, the paper's reported model) marked
when within the seed spread, and the paper's published averages beside them (NGSIM,
HighD, MoCAD of Table 1; the teacher, absent from Table 1, from the complexity table).
HLTP++(h) is the teacher scored on the last 1.5 s of history (``hltp eval --half-history``).
"""

from __future__ import annotations

from hltp.experiments import paper, specs
from hltp.experiments.report import (
    RMSE_COLUMNS, ExperimentResult, Table, delta_cell, paper_cell, seed_columns, spread_legend, versus)
from hltp.experiments.runner import Runner
from hltp.experiments.stats import cell
from hltp.plots.figures import plot_rmse_horizons

TITLE = "Comparison (the paper's Table 1): RMSE (m) at 1-5 s"
# label, how it is scored, name in the paper
ROWS = (("CV (constant velocity)", "cv", None),
        ("CS-LSTM", "cslstm", "CS-LSTM"),
        ("teacher, HLTP++(TM)", "teacher", "HLTP++(TM)"),
        ("student, HLTP++ (KDM)", "student", "HLTP++"),
        ("HLTP++(h): teacher on 1.5 s", "teacher(h)", "HLTP++ (h)"))


def published(name: str | None, dataset: str) -> tuple[float, ...] | None:
    """The paper's (1-5 s, AVG) of ``name`` on ``dataset``; the teacher's AVG only."""
    if name is None:
        return None
    if name == "HLTP++(TM)":
        return (None,) * 5 + (paper.COMPLEXITY[name][1 + paper.DATASETS.index(dataset)],)
    return paper.TABLE1[dataset].get(name)


def scores(runner: Runner, how: str) -> list[list[float]]:
    """Per seed: RMSE at 1-5 s and the average."""
    if how == "cv":  # deterministic: the same numbers for every seed
        r = runner.evaluate_cv()
        return [r["rmse_m"] + [r["rmse_avg_m"]] for _ in runner.seeds]
    run = {"cslstm": specs.CSLSTM, "teacher": specs.TEACHER, "student": specs.STUDENT,
           "teacher(h)": specs.TEACHER}[how]
    return runner.rmse_by_seed(run, half_history=how == "teacher(h)")


def run(runner: Runner) -> ExperimentResult:
    per_row = {label: scores(runner, how) for label, how, _ in ROWS}
    reference = per_row[ROWS[3][0]]
    head = ["Model", *(f"{h} s" for h in range(1, 6)), "AVG", "Δ AVG vs HLTP++",
            *(f"paper, {d} AVG" for d in paper.DATASETS)]
    table, rows = [], []
    for label, how, name in ROWS:
        vals = per_row[label]
        delta, within = versus(vals, reference) if how != "student" else (None, None)
        pub = {d: published(name, d) for d in paper.DATASETS}
        table.append([label, *(cell([v[j] for v in vals]) for j in range(6)), delta_cell(delta, within),
                      *(paper_cell(p[-1] if p else None) for p in pub.values())])
        row = {"model": label, "scored": how, **seed_columns(vals), "delta_avg_vs_hltp": delta,
               "within_seed_spread": within}
        for d, p in pub.items():
            row.update({f"paper_{d}_{c}": (p[j] if p else None) for j, c in enumerate(RMSE_COLUMNS)})
        rows.append(row)
    published_rows = [[f"{name} ({d})", *(paper_cell(v) for v in pub)]
                      for d in paper.DATASETS for _, _, name in ROWS
                      if name and (pub := published(name, d)) is not None]
    plot = plot_rmse_horizons(
        {label: per_row[label] for label, _, _ in ROWS}, runner.out / "comparison_rmse.png",
        title=f"RMSE vs horizon on {runner.data_label}, {runner.budget.name} budget, "
              f"{len(runner.seeds)} seed(s)\n" + params_note(runner))
    return ExperimentResult(
        "comparison", TITLE,
        [Table(head, table, "Ours (mean ± std over seeds):"),
         Table(["Published model (dataset)", *(f"{h} s" for h in range(1, 6)), "AVG"], published_rows,
               f"The paper's numbers, {paper.TABLE1_SOURCE}; the teacher's AVG from {paper.COMPLEXITY_SOURCE}:")],
        rows, notes=[spread_legend(len(runner.seeds)),
                     "HLTP++(h) is the teacher scored on the last 1.5 s of history (`hltp eval --half-history`)."],
        plots=[plot, plot.with_suffix(".svg")])


def params_note(runner: Runner) -> str:
    """``teacher 453K, student 127K, CS-LSTM 195K`` from the seed-0 evaluation reports."""
    parts = []
    for name, spec in (("teacher", specs.TEACHER), ("student", specs.STUDENT), ("CS-LSTM", specs.CSLSTM)):
        parts.append(f"{name} {runner.evaluate(spec, runner.seeds[0])['params'] / 1e3:.0f}K")
    return ", ".join(parts) + " params"
