"""ONNX export of every model type, verified with onnxruntime against PyTorch.

Exports are slow (seconds each), so each model is exported once per module.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from hltp.training.checkpoint import save_checkpoint
from hltp.config import to_dict
from hltp.models.decoder import DecoderConfig
from hltp.models.registry import build_model, default_config
from hltp.models.student import StudentConfig
from hltp_export.cli import main as export_main
from hltp_export.onnx import VerifyReport, _compare_spikes, export_onnx, ort_session, verify_onnx
from hltp_export.samples import model_hist_steps, synthetic_batch


def small_config(kind: str):
    if kind == "student":
        return StudentConfig(hidden=16, encoding=16, decoder=DecoderConfig(hidden=16))
    return default_config(kind)


def write_run(root: Path, kind: str, seed: int = 0) -> Path:
    """A run folder as 'hltp train' leaves it, holding an untrained model."""
    torch.manual_seed(seed)
    cfg = small_config(kind)
    model = build_model(kind, cfg)
    run = root / f"run_{kind}"
    run.mkdir()
    save_checkpoint(run / "checkpoint.pt", {"kind": kind, "config": {"model": to_dict(cfg)},
                                            "model": model.state_dict()})
    return run


# Teacher and CS-LSTM exports are the slow ones (marked so).
@pytest.fixture(scope="module", params=["student", pytest.param("teacher", marks=pytest.mark.slow),
                                        pytest.param("cslstm", marks=pytest.mark.slow)])
def exported(request, tmp_path_factory):
    kind = request.param
    torch.manual_seed(0)
    model = build_model(kind, small_config(kind)).eval()
    path = tmp_path_factory.mktemp(kind) / f"{kind}.onnx"
    report = export_onnx(model, synthetic_batch(3), path)
    return kind, model, path, report


def test_export_verifies_on_new_batches(exported) -> None:
    kind, model, path, report = exported
    assert report.inputs["hist"] == ["batch", 8 if kind == "student" else 16, 2]  # its own history
    assert report.outputs["traj"] == ["batch", 6, 25, 5]
    # One self-contained file holding every weight (float32), no external-data sidecar.
    assert list(path.parent.iterdir()) == [path]
    assert report.size_bytes > 4 * sum(p.numel() for p in model.parameters())
    result = verify_onnx(model, path, synthetic_batch(9, seed=5))
    assert result.ok, result.problems
    assert result.checker and result.samples == 9
    assert result.max_scaled_err["traj"] <= 1e-5
    if kind == "student":
        # The threshold is a plain comparison; spikes match exactly.
        assert "Greater" in report.ops
        assert result.spikes_compared == 8 * 9 * 16
        assert result.spike_mismatches == 0


@pytest.mark.parametrize("batch_size", [1, 5])
def test_batch_axis_is_dynamic(exported, batch_size: int) -> None:
    _, model, path, _ = exported
    batch = synthetic_batch(batch_size, seed=7)
    batch = batch.last_steps(model_hist_steps(model, batch.hist_steps))  # what the graph takes
    session = ort_session(path)
    feed = {i.name: getattr(batch, i.name).numpy() for i in session.get_inputs()}
    traj = session.run(["traj"], feed)[0]
    with torch.no_grad():
        want = model(batch).traj.numpy()
    assert traj.shape == want.shape
    np.testing.assert_allclose(traj, want, rtol=1e-5, atol=1e-5)


def test_verify_fails_on_other_weights(exported) -> None:
    kind, model, path, _ = exported
    other = build_model(kind, small_config(kind)).eval()
    with torch.no_grad():
        for p in other.parameters():
            p.add_(0.1)
    result = verify_onnx(other, path, synthetic_batch(4, seed=2))
    assert not result.ok
    assert any(p.startswith("traj") for p in result.problems)


class Spectrum(torch.nn.Module):
    def forward(self, v: torch.Tensor) -> torch.Tensor:  # (B, T, H) -> (B, T // 2 + 1, H)
        x = torch.fft.rfft(v, dim=1)
        return (x.real.abs() + x.imag.abs()) ** 2


def test_rfft_exports_as_onnx_dft(tmp_path: Path) -> None:
    """torch.fft.rfft itself exports (to ONNX DFT) and onnxruntime runs it."""
    import onnx

    from hltp_export.onnx import _onnx_export

    v = torch.randn(3, 8, 4)
    dim = torch.export.Dim("batch", min=1)
    _onnx_export(Spectrum(), (v,), tmp_path / "fft.onnx", ["v"], ["w"], ({0: dim},), None)
    assert "DFT" in {n.op_type for n in onnx.load(str(tmp_path / "fft.onnx")).graph.node}
    v5 = torch.randn(5, 8, 4)
    got = ort_session(tmp_path / "fft.onnx").run(None, {"v": v5.numpy()})[0]
    np.testing.assert_allclose(got, Spectrum()(v5).numpy(), rtol=1e-5, atol=1e-4)


def test_spike_mismatch_excused_only_near_threshold() -> None:
    want = np.array([[1.0, 0.0, 1.0, 0.0]])
    got = np.array([[0.0, 0.0, 1.0, 1.0]])
    report = VerifyReport(checker=True, samples=1, source="hand", tolerance=1e-5)
    _compare_spikes(report, "s", got, want, margin=np.array([[5e-6, 0.3, 0.2, -2e-6]]))
    assert (report.spike_mismatches, report.spike_mismatches_near_threshold) == (2, 2)
    assert report.ok
    _compare_spikes(report, "s", got, want, margin=np.array([[1e-3, 0.3, 0.2, -2e-6]]))
    assert report.problems == ["s: 1 spikes differ away from the threshold"]


def test_cli_streaming_export_verifies(tmp_path: Path, capsys) -> None:
    run = write_run(tmp_path, "student")
    out = tmp_path / "step.onnx"
    code = export_main(["onnx", str(run), "--out", str(out), "--streaming", "--verify", "--opset", "18",
                        "--samples", "6", "--json", str(tmp_path / "r.json")])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "parity: ok" in printed
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["verify"]["ok"] and report["verify"]["spikes_compared"] == 8 * 6 * 16
    assert report["opset"] == 18
    assert report["inputs"]["dft_re"] == [5, "batch", 16]
    assert report["outputs"]["v_next"] == ["batch", 16]


def test_cli_user_errors_exit_2(tmp_path: Path, capsys) -> None:
    assert export_main(["onnx", str(tmp_path), "--out", str(tmp_path / "x.onnx")]) == 2
    assert "checkpoint not found" in capsys.readouterr().err
    run = write_run(tmp_path, "cslstm")
    assert export_main(["onnx", str(run), "--out", str(tmp_path / "x.onnx"), "--streaming"]) == 2
    assert "FA-SNN" in capsys.readouterr().err
    assert export_main(["onnx", str(run), "--out", str(tmp_path / "x.onnx"), "--opset", "17"]) == 2
    assert "opset 18 or newer" in capsys.readouterr().err
    assert not (tmp_path / "x.onnx").exists()


@pytest.mark.slow
def test_streaming_without_fourier_features(tmp_path: Path) -> None:
    from hltp_export.onnx import verify_streaming

    torch.manual_seed(3)
    cfg = StudentConfig(hidden=16, encoding=16, fourier=False, adaptive_threshold=False,
                        velocity_anchor=False, decoder=DecoderConfig(hidden=16))
    student = build_model("student", cfg).eval()
    report = export_onnx(student, synthetic_batch(2), tmp_path / "step.onnx", streaming=True)
    assert list(report.inputs) == ["visual_t", "weight_t", "agent_mask", "v", "spike_count"]
    result = verify_streaming(student, report.path, synthetic_batch(5, seed=4))
    assert result.ok, result.problems
    assert result.spikes_compared == 8 * 5 * 16


def _python_block(markdown: Path, contains: str) -> str:
    blocks = markdown.read_text().split("```python\n")[1:]
    return next(b.split("```")[0] for b in blocks if contains in b)


def test_streaming_graph_is_documented_and_the_readme_snippet_runs_at_any_size(tmp_path: Path, monkeypatch) -> None:
    import onnx

    run = write_run(tmp_path, "student")  # H = 16, not the default 128
    assert export_main(["onnx", str(run), "--out", str(tmp_path / "student_step.onnx"), "--streaming"]) == 0
    proto = onnx.load(str(tmp_path / "student_step.onnx"))
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["hltp.graph"] == "streaming" and meta["history_steps"] == "8"
    assert all(v.doc_string for v in [*proto.graph.input, *proto.graph.output])
    batch = synthetic_batch(1, seed=3).last_steps(8)
    observations = [(batch.visual[:, :, t].numpy(), batch.visual_weight[:, :, t].numpy(),
                     batch.agent_mask.numpy()) for t in range(8)]
    monkeypatch.chdir(tmp_path)
    scope = {"observations": observations}
    exec(_python_block(Path(__file__).resolve().parents[1] / "docs" / "deployment.md", 'InferenceSession("student_step.onnx")'), scope)
    assert scope["traj"].shape == (1, 6, 25, 5) and np.isfinite(scope["traj"]).all()


def test_features_graph_carries_metadata_and_docs(exported) -> None:
    import onnx

    from hltp_export.metadata import describe

    kind, model, path, _ = exported
    meta = describe(path, kind, model, graph="features", hist_steps=16, fut_steps=25)
    proto = onnx.load(str(path))
    assert {p.key: p.value for p in proto.metadata_props} == meta
    assert meta["history_steps"] == ("8" if kind == "student" else "16")
    assert all(v.doc_string for v in [*proto.graph.input, *proto.graph.output])
    assert "mu_x, mu_y" in next(v.doc_string for v in proto.graph.output if v.name == "traj")
