"""``ablation``: the paper's ablations A-F (Tables '(1)' and '(2)'), RMSE per horizon and AVG.

A no visual pooling, B no spatial encoder, C no fusion module, E no multimodal decoder:
the teacher without that component, compared with the full teacher; D no FA-SNN (a GRU)
and F no KDM (the student trained alone, HLTP++(SM)): students, compared with the full
KDM student. The table keeps the paper's layout (rows the horizon, columns the method);
its last row is each method's AVG difference from its full model, marked when within
the seed spread. The paper's cells are "NGSIM/HighD". F′ (ours, not the paper's) keeps KDM
and removes only its learned weighting (fixed equal weights).
"""

from __future__ import annotations

from hltp.experiments import paper, specs
from hltp.experiments.report import (
    RMSE_COLUMNS, ExperimentResult, Table, delta_cell, paper_cell, seed_columns, spread_legend, versus)
from hltp.experiments.runner import Runner
from hltp.experiments.stats import cell
from hltp.plots.figures import plot_rmse_horizons

TITLE = "Ablation A-F (the paper's Tables (1) and (2)): RMSE (m) per horizon"
COMPONENT = {"A": "visual pooling", "B": "spatial encoder", "C": "fusion module", "D": "FA-SNN",
             "E": "multimodal decoder", "F": "KDM", "F′": "learned KDM weights"}
# column -> (run, full model it is compared with)
COLUMNS = {
    **{k: (spec, specs.TEACHER) for k, spec in specs.TEACHER_ABLATIONS.items()},
    **{k: (spec, specs.STUDENT) for k, spec in specs.STUDENT_ABLATIONS.items()},
}
ORDER = ("A", "B", "C", "D", "E", "F", "F′")  # F′ is ours, not the paper's
PAPER_ORDER = ORDER[:6]
FULL = {"G teacher": specs.TEACHER, "G student": specs.STUDENT}


def run(runner: Runner) -> ExperimentResult:
    scores = {k: runner.rmse_by_seed(COLUMNS[k][0]) for k in ORDER}
    scores.update({k: runner.rmse_by_seed(spec) for k, spec in FULL.items()})
    full_of = {k: "G teacher" if COLUMNS[k][1] is specs.TEACHER else "G student" for k in ORDER}
    columns = [*ORDER, *FULL]
    head = ["Time (s)", *(f"{k} (no {COMPONENT[k]})" if k in COMPONENT else k for k in columns)]
    table = [[label, *(cell([v[j] for v in scores[k]]) for k in columns)]
             for j, label in enumerate(["1", "2", "3", "4", "5", "AVG"])]
    deltas = {k: versus(scores[k], scores[full_of[k]]) for k in ORDER}
    table.append(["Δ AVG vs its full model", *(delta_cell(*deltas[k]) + f" (vs {full_of[k]})" for k in ORDER),
                  "-", "-"])
    published = [[label, *(f"{paper_cell(paper.ABLATION[k]['NGSIM'][j])}/{paper_cell(paper.ABLATION[k]['HighD'][j])}"
                           for k in (*PAPER_ORDER, "G"))]
                 for j, label in enumerate(["1", "2", "3", "4", "5", "AVG"])]
    rows = []
    for k in columns:
        spec = COLUMNS[k][0] if k in COLUMNS else FULL[k]
        delta, within = deltas.get(k, (None, None))
        pub = None if k not in PAPER_ORDER and k not in FULL else paper.ABLATION[k if k in PAPER_ORDER else "G"]
        rows.append({"method": k, "removed": COMPONENT.get(k, "nothing (full model)"), "run": spec.name,
                     "compared_with": full_of.get(k), **seed_columns(scores[k]), "delta_avg_vs_full": delta,
                     "within_seed_spread": within,
                     **{f"paper_{d}_{c}": pub[d][j] if pub else None
                        for d in ("NGSIM", "HighD") for j, c in enumerate(RMSE_COLUMNS)}})
    plot = plot_rmse_horizons({head[1 + i]: scores[k] for i, k in enumerate(columns)},
                              runner.out / "ablation_rmse.png",
                              title=f"Ablations A-F on {runner.data_label}, {runner.budget.name} budget, "
                                    f"{len(runner.seeds)} seed(s)")
    return ExperimentResult(
        "ablation", TITLE,
        [Table(head, table, "Ours (mean ± std over seeds); A, B, C, E are teachers, D, F students:"),
         Table(["Time (s)", *PAPER_ORDER, "G"], published, f"The paper's numbers, NGSIM/HighD: {paper.ABLATION_SOURCE}:")],
        rows, notes=[spread_legend(len(runner.seeds)),
                     "The paper ablates HLTP++ as a whole; here A, B, C and E switch the component off in the "
                     "teacher (the student has no spatial encoder or fusion module), D and F in the student. "
                     "F′ is not in the paper: the student distilled with fixed equal weights "
                     "(`objective.kdm.learned=false`), KDM's learned weighting alone removed."],
        plots=[plot, plot.with_suffix(".svg")])
