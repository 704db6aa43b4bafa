"""ONNX export of the student's decoder and readout variants, sequence and streaming, checked with onnxruntime."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from hltp.models.decoder import DecoderConfig
from hltp.models.student import Student, StudentConfig
from hltp_export.onnx import export_onnx, verify_onnx, verify_streaming
from hltp_export.samples import synthetic_batch
from hltp_export.streaming import state_names

pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

VARIANTS = {
    "oneshot+spikes": dict(readout="spikes", decoder=DecoderConfig(hidden=16, kind="oneshot")),
    "spiking+spikes": dict(readout="spikes", decoder=DecoderConfig(hidden=16, kind="spiking")),
    "oneshot-basis+features": dict(decoder=DecoderConfig(hidden=16, kind="oneshot", basis=5)),
}


def loud(batch):
    """Visual vectors scaled up so the FA-SNN fires (the model then reads no positions from S: no anchor)."""
    return dataclasses.replace(batch, visual=8.0 * batch.visual)


@pytest.mark.parametrize("name", VARIANTS)
def test_sequence_and_streaming_graphs_match_torch(name: str, tmp_path: Path) -> None:
    torch.manual_seed(0)
    student = Student(StudentConfig(hidden=16, encoding=16, velocity_anchor=False, **VARIANTS[name])).eval()
    batch = loud(synthetic_batch(5, seed=2))
    with torch.no_grad():
        assert student.snn(batch.visual[:, :, -8:].permute(2, 0, 1, 3).flatten(2)).spikes.sum() > 0
    seq = export_onnx(student, batch, tmp_path / "model.onnx")
    result = verify_onnx(student, seq.path, batch)
    assert result.ok, result.problems
    step = export_onnx(student, batch, tmp_path / "step.onnx", streaming=True)
    readout = "readout_v" if student.cfg.readout == "spikes" else "spike_count"
    assert list(step.inputs)[3:] == state_names(student) and readout in step.inputs
    result = verify_streaming(student, step.path, batch)
    assert result.ok, result.problems
    assert result.spikes_compared == 8 * 5 * 16
