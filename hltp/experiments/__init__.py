"""The paper's experiments, one command each: ``hltp experiment NAME --data D --out O``.

Each experiment module has ``run(runner) -> ExperimentResult``; :data:`EXPERIMENTS`
maps the command's names to them in the order ``all`` runs them.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Callable

from hltp.experiments.budget import BUDGETS, Budget, get_budget
from hltp.experiments.report import ExperimentResult, write_result
from hltp.experiments.runner import Runner, RunSpec

__all__ = ["BUDGETS", "EXPERIMENTS", "Budget", "ExperimentResult", "RunSpec", "Runner", "get_budget",
           "run_experiment"]

# command name -> module under hltp.experiments
EXPERIMENTS: dict[str, str] = {
    "comparison": "comparison",
}


def run_experiment(name: str, runner: Runner, argv: list[str]) -> list[tuple[ExperimentResult, list[Path]]]:
    """Run ``name`` (or every experiment for ``all``); each result with the files written."""
    names = list(EXPERIMENTS) if name == "all" else [name]
    done = []
    for n in names:
        module: Callable = importlib.import_module(f"hltp.experiments.{EXPERIMENTS[n]}").run
        runner.start_experiment()  # each NAME.json records the runs it used, reused ones as done
        result = module(runner)
        done.append((result, write_result(runner.out, result, runner.record(), argv)))
    return done
