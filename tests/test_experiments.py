"""'hltp experiment NAME' at the tiny budget: every table's rows and columns, reuse, records.

One tiny simulated dataset and one experiment folder are shared by the whole module, so the
teacher and the students are trained once (at toy sizes) and every experiment reuses them,
as ``hltp experiment all`` does.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from hltp.cli import main
from hltp.experiments import paper
from single_thread import one_thread  # noqa: F401 (autouse fixture)

TINY = ["--budget", "tiny", "--seeds", "2"]
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, Path]:
    """(prepared tiny dataset, experiment folder shared by every test of this module)."""
    root = tmp_path_factory.mktemp("experiments")
    sim, data = root / "sim", root / "data"
    assert main(["simulate", "--out", str(sim), "--minutes", "0.5", "--lanes", "3", "--no-progress"]) == 0
    assert main(["prepare", "--format", "ngsim", "--input", str(sim), "--out", str(data), "--no-progress"]) == 0
    return data, root / "out"


def experiment(name: str, tiny, capsys) -> tuple[dict, str]:
    data, out = tiny
    assert main(["experiment", name, "--data", str(data), "--out", str(out), *TINY]) == 0
    return json.loads((out / f"{name}.json").read_text()), capsys.readouterr().out


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_comparison_table_rows_columns_records_and_reuse(tiny, capsys):
    data, out = tiny
    result, printed = experiment("comparison", tiny, capsys)
    models = [r["model"] for r in result["rows"]]
    assert models == ["CV (constant velocity)", "CS-LSTM", "teacher, HLTP++(TM)", "student, HLTP++ (KDM)",
                      "HLTP++(h): teacher on 1.5 s"]
    head = result["tables"][0]["head"]
    assert head[1:7] == ["1 s", "2 s", "3 s", "4 s", "5 s", "AVG"]
    assert head[-3:] == ["paper, NGSIM AVG", "paper, HighD AVG", "paper, MoCAD AVG"]
    student = result["rows"][3]
    assert student["seeds"] == 2 and len(student["avg_seeds"]) == 2
    assert student["paper_NGSIM_avg"] == paper.TABLE1["NGSIM"]["HLTP++"][-1] == 1.63
    assert result["rows"][0]["paper_NGSIM_avg"] is None  # CV is not in the paper
    # Every other row is compared with HLTP++, and the mark agrees with the recorded spread.
    for row in result["rows"][:3]:
        gap = abs(row["avg_mean"] - student["avg_mean"])
        spread = (row["avg_std"] ** 2 + student["avg_std"] ** 2) ** 0.5
        if abs(gap - spread) > 1e-3:  # the recorded figures are rounded to 4 decimals
            assert row["within_seed_spread"] == (gap <= spread)
    manifest = json.loads((data / "manifest.json").read_text())
    assert result["data"]["hash"] == manifest["hash"] and result["seeds"] == [0, 1]
    trained = {(r["run"], r["seed"]) for r in result["runs"]}
    assert trained == {(n, s) for n in ("teacher", "student", "cslstm") for s in (0, 1)}
    assert all(r["command"].startswith("hltp train ") and r["config"]["data"]["hash"] == manifest["hash"]
               for r in result["runs"])
    rows = read_csv(out / "comparison.csv")
    assert [r["model"] for r in rows] == models and "avg_std" in rows[0]
    md = (out / "comparison.md").read_text()
    assert "| student, HLTP++ (KDM) |" in md and "hltp train student" in md
    assert (out / "comparison_rmse.png").read_bytes()[:8] == PNG and (out / "comparison_rmse.svg").exists()
    assert "teacher seed 0: training" in printed

    ckpt = (out / "runs" / "student" / "seed0" / "checkpoint.pt").read_bytes()
    again, printed = experiment("comparison", tiny, capsys)
    assert "teacher seed 0: done" in printed and "training" not in printed
    assert (out / "runs" / "student" / "seed0" / "checkpoint.pt").read_bytes() == ckpt
    assert again["rows"] == result["rows"] and {r["status"] for r in again["runs"]} == {"done"}


def test_another_budget_in_the_same_folder_is_refused(tiny, capsys):
    data, out = tiny
    experiment("comparison", tiny, capsys)
    assert main(["experiment", "comparison", "--data", str(data), "--out", str(out), "--budget", "cpu"]) == 2
    assert "budget 'tiny'" in capsys.readouterr().err
