"""``hltp eval --fixed-point int8`` scores the deployable student in fixed point."""

from __future__ import annotations

import json

import torch

from hltp import cli
from hltp.config import to_dict
from hltp.data.dataset import open_prepared
from hltp.models.fixed_point import to_fixed_point
from hltp.models.student import Student, StudentConfig
from hltp.training.checkpoint import save_checkpoint


def test_fixed_point_flag_scores_the_int8_graph(tmp_path, capsys) -> None:
    assert cli.main(["simulate", "--out", str(tmp_path / "sim"), "--minutes", "0.5", "--lanes", "3",
                     "--seed", "2", "--no-progress"]) == 0
    assert cli.main(["prepare", "--format", "ngsim", "--input", str(tmp_path / "sim"), "--out",
                     str(tmp_path / "prep"), "--no-progress"]) == 0
    torch.manual_seed(0)
    model = Student(StudentConfig(neuromorphic=True, hidden=16, neuromorphic_hidden=12)).eval()
    with torch.no_grad():
        model.graph.layers[0].synapse.weight.mul_(10.0)
    run = tmp_path / "run"
    run.mkdir()
    save_checkpoint(run / "checkpoint.pt", {"kind": "student", "config": {"model": to_dict(model.cfg)},
                                            "model": model.state_dict(), "epoch": 0, "finished": True})
    reports = {}
    for flag in ([], ["--fixed-point", "int8"]):
        out = tmp_path / f"eval{len(flag)}.json"
        assert cli.main(["eval", str(run), "--data", str(tmp_path / "prep"), "--json", str(out),
                         "--no-progress", *flag]) == 0
        reports[bool(flag)] = json.loads(out.read_text())
    assert "student[int8]" in capsys.readouterr().out
    assert reports[True]["fixed_point"] == "int8" and reports[False]["fixed_point"] is None
    samples = open_prepared(tmp_path / "prep").split("test")
    batch = samples.batch(list(range(len(samples))))
    with torch.no_grad():  # the report is the fixed-point model's own RMSE at 5 s
        pred = to_fixed_point(model)(batch).most_likely()
    want = float(((pred[:, -1] - batch.fut[:, -1]) ** 2).sum(-1).mean().sqrt())
    assert abs(reports[True]["rmse_m"][-1] - want) < 1e-4
    assert abs(reports[True]["rmse_m"][-1] - reports[False]["rmse_m"][-1]) < 0.05 * reports[False]["rmse_m"][-1]
