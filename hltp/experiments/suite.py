"""Run one experiment, or all of them, and write each one's files."""

from __future__ import annotations

import importlib
from pathlib import Path

from hltp.experiments import EXPERIMENTS, NOT_IN_ALL
from hltp.experiments.report import ExperimentResult, write_result
from hltp.experiments.runner import Runner


def run_experiment(name: str, runner: Runner, argv: list[str]) -> list[tuple[ExperimentResult, list[Path]]]:
    """Run ``name`` (every experiment for ``all``); each result with the files it wrote."""
    names = [n for n in EXPERIMENTS if n not in NOT_IN_ALL] if name == "all" else [name]
    done = []
    for n in names:
        module = importlib.import_module(f"hltp.experiments.{EXPERIMENTS[n]}")
        runner.start_experiment()  # each NAME.json records the runs it used, reused ones as done
        result = module.run(runner)
        done.append((result, write_result(runner.out, result, runner.record(), argv)))
    return done
