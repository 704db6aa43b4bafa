"""Streaming and full-sequence ONNX export of models with ``velocity_anchor``.

The anchored decoder adds the target's last 5 Hz displacement (hist[:, -1] -
hist[:, -2]) to every step; the streaming step rebuilds it from agent 0's S and
the ``prev_pos`` state. Each graph is exported once per module (seconds each).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hltp.config import from_dict
from hltp.models.decoder import DecoderConfig
from hltp.models.student import Student, StudentConfig
from hltp.models.teacher import Teacher, TeacherConfig
from hltp_export.onnx import export_onnx, ort_session, verify_onnx, verify_streaming
from hltp_export.samples import synthetic_batch
from hltp_export.streaming import StudentStep, init_state


def small_student(anchor: bool, seed: int = 0) -> Student:
    torch.manual_seed(seed)
    cfg = StudentConfig(hidden=16, encoding=16, decoder=DecoderConfig(hidden=16), velocity_anchor=anchor)
    return Student(cfg).eval()


def tiny_teacher(anchor: bool) -> Teacher:
    torch.manual_seed(1)
    cfg = from_dict(TeacherConfig, {"temporal": {"embed": 8, "hidden": 8, "heads": 2},
                                    "spatial": {"channels": 4, "heads": 2, "head_features": 2},
                                    "itransformer": {"d_model": 8, "heads": 2, "ff": 8, "layers": 1},
                                    "decoder": {"hidden": 8}, "velocity_anchor": anchor})
    return Teacher(cfg).eval()


# Each export is slow, so the plain student's is marked so; test_export_onnx.py also exports a
# default-config student's step.
@pytest.fixture(scope="module", params=[pytest.param(False, marks=pytest.mark.slow), True],
                ids=["plain", "anchored"])
def streamed(request, tmp_path_factory):
    student = small_student(request.param)
    path = tmp_path_factory.mktemp("step") / "step.onnx"
    return student, export_onnx(student, synthetic_batch(2), path, streaming=True)


def test_prev_pos_state_only_with_anchor(streamed) -> None:
    student, report = streamed
    state = ["v", "dft_re", "dft_im", "step", "spike_count"]
    if student.cfg.velocity_anchor:
        state.append("prev_pos")
        assert report.inputs["prev_pos"] == ["batch", 2]
        assert report.outputs["prev_pos_next"] == ["batch", 2]
    assert list(report.inputs) == ["visual_t", "weight_t", "agent_mask", *state]
    assert list(report.outputs)[4:] == [f"{n}_next" for n in state]


def test_onnx_host_loop_equals_sequence_model(streamed) -> None:
    """A host feeding the 8 steps of prepared-style samples gets the sequence model's prediction."""
    student, report = streamed
    batch = synthetic_batch(6, seed=4)
    session = ort_session(report.path)
    outs = [o.name for o in session.get_outputs()]
    state = {k: v.numpy() for k, v in init_state(student, len(batch)).items()}
    steps = batch.last_steps(8)
    for t in range(8):
        feed = {"visual_t": steps.visual[:, :, t].numpy(), "weight_t": steps.visual_weight[:, :, t].numpy(),
                "agent_mask": steps.agent_mask.numpy(), **state}
        got = dict(zip(outs, session.run(None, feed)))
        state = {k: got[f"{k}_next"] for k in state}
    with torch.no_grad():
        want = student(batch)
    np.testing.assert_allclose(got["traj"], want.traj.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(got["lat_prob"], want.lat_prob.numpy(), rtol=1e-5, atol=1e-6)
    if student.cfg.velocity_anchor:
        np.testing.assert_array_equal(state["prev_pos"], batch.hist[:, -1].numpy())
    result = verify_streaming(student, report.path, synthetic_batch(5, seed=6))
    assert result.ok, result.problems
    assert result.max_scaled_err["traj"] <= 1e-5 and result.spike_mismatches == 0


def test_anchor_moves_the_prediction_by_the_drift() -> None:
    """A prev_pos off by d shifts step k's mean by -k d (the drift enters every step)."""
    student = small_student(True, seed=2)
    batch = synthetic_batch(3, seed=1).last_steps(8)
    step = StudentStep(student)
    state = init_state(student, 3)
    with torch.no_grad():
        for t in range(8):
            args = (batch.visual[:, :, t], batch.visual_weight[:, :, t], batch.agent_mask)
            if t == 7:
                d = torch.tensor([0.25, -1.5])
                off = step(*args, *{**state, "prev_pos": state["prev_pos"] + d}.values())[0]
            outs = step(*args, *state.values())
            state = dict(zip(state, outs[4:]))
        want = student(batch).traj
    k = torch.arange(1.0, 26.0)[:, None]  # (T_f, 1)
    torch.testing.assert_close(outs[0], want, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(off[..., :2] - outs[0][..., :2], (-k * d).expand_as(off[..., :2]),
                               rtol=0, atol=1e-4)
    torch.testing.assert_close(off[..., 2:], outs[0][..., 2:])


def test_verify_rejects_a_graph_of_the_other_variant(streamed) -> None:
    student, report = streamed
    other = small_student(not student.cfg.velocity_anchor)
    result = verify_streaming(other, report.path, synthetic_batch(2))
    assert not result.ok
    assert result.problems[0].startswith("graph inputs")


# The teacher is the anchored model test_export_onnx.py does not export in its fast tests.
@pytest.mark.parametrize("kind", [pytest.param("student", marks=pytest.mark.slow), "teacher"])
def test_full_sequence_export_with_anchor(kind: str, tmp_path) -> None:
    model = small_student(True) if kind == "student" else tiny_teacher(True)
    report = export_onnx(model, synthetic_batch(2), tmp_path / f"{kind}.onnx")
    batch = synthetic_batch(7, seed=8)
    result = verify_onnx(model, report.path, batch)
    assert result.ok, result.problems
    assert result.max_scaled_err["traj"] <= 1e-5
    # The drift reaches the graph: without it the same weights predict elsewhere.
    plain = small_student(False) if kind == "student" else tiny_teacher(False)
    with torch.no_grad():
        gap = (model(batch).traj[..., :2] - plain(batch).traj[..., :2]).abs().max()
    assert gap > 1.0
