"""export_run: the library behind 'hltp-export onnx' and the demo's export step."""

from __future__ import annotations

import json
from pathlib import Path

import onnx
import pytest

from hltp.errors import UserError
from hltp_export.run_export import RunExportConfig, check_config, export_run
from test_export_onnx import write_run


def test_a_verified_int8_export_reports_both_graphs(tmp_path: Path) -> None:
    run = write_run(tmp_path, "student")
    out = tmp_path / "s.onnx"
    report = export_run(run, out, RunExportConfig(verify=True, quantize="int8", samples=4))
    assert (report["kind"], report["graph"], report["source"]) == ("student", "features", "synthetic")
    assert report["path"] == str(tmp_path / "s.fp32.onnx") and report["verify"]["ok"]
    assert report["verify"]["samples"] == 4
    q = report["quantization"]
    assert (q["path"], q["fp32_path"], q["samples"], q["threads"]) == (str(out), report["path"], 4, 1)
    assert "rmse_m" not in q  # synthetic samples have no ground truth to score
    meta = {p.key: p.value for p in onnx.load(out).metadata_props}
    assert meta["hltp.quantization"] == "int8 dynamic (onnxruntime)"
    fp32_meta = {p.key for p in onnx.load(report["path"]).metadata_props}
    assert "hltp.quantization" not in fp32_meta and fp32_meta < set(meta)
    json.dumps(report)  # the report is JSON as it stands


def test_an_unverified_export_has_no_verify_report(tmp_path: Path) -> None:
    report = export_run(write_run(tmp_path, "student"), tmp_path / "s.onnx", RunExportConfig(samples=2))
    assert report["verify"] is None and "quantization" not in report
    assert Path(report["path"]) == tmp_path / "s.onnx" and report["size_bytes"] == (tmp_path / "s.onnx").stat().st_size


@pytest.mark.parametrize("cfg, message", [
    (RunExportConfig(samples=0), "--samples must be at least 1, got 0"),
    (RunExportConfig(opset=17), "--opset 17: the exporter"),
    (RunExportConfig(graph="streaming", quantize="int8"), "not --streaming"),
    (RunExportConfig(graph="graph"), "unknown graph 'graph'"),
])
def test_bad_options_are_refused_in_one_line(cfg, message):
    with pytest.raises(UserError, match=message):
        check_config(cfg)
