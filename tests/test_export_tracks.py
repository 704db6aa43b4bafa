"""The tracks graph: scene features built in-graph from positions, equal to prepared data;
its metadata and doc strings; the numpy-only example run where hltp cannot be imported."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from hltp import cli
from hltp.training.checkpoint import save_checkpoint
from hltp.config import to_dict
from hltp.data.dataset import open_prepared
from hltp.data.grid import CELL_LENGTH_M
from hltp.data.scene import VisualPoolingConfig
from hltp.models.decoder import DecoderConfig
from hltp.models.registry import build_model
from hltp.models.student import StudentConfig
from hltp_export.cli import main as export_main
from hltp_export.tracks import (FEATURE_FIELDS, Kinematics, grid_neighbours, scene_batch, step_kinematics,
                                tracks_inputs)

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "predict_with_onnxruntime.py"


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    root = tmp_path_factory.mktemp("tracks")
    assert cli.main(["simulate", "--out", str(root / "sim"), "--minutes", "1", "--lanes", "3",
                     "--seed", "2", "--no-progress"]) == 0
    assert cli.main(["prepare", "--format", "ngsim", "--input", str(root / "sim"), "--out",
                     str(root / "prep"), "--no-progress"]) == 0
    return root


def _all_test_samples(root: Path):
    samples = open_prepared(root / "prep").split("test")
    idx = np.arange(len(samples))
    kin = samples.kinematics(idx)
    return samples.batch(idx), Kinematics(*(torch.from_numpy(kin[k]) for k in ("v", "a", "heading")))


def test_in_graph_scene_reproduces_every_prepared_sample(prepared):
    batch, kin = _all_test_samples(prepared)
    assert len(batch) > 500 and int(batch.nbr_mask.sum()) > 1000
    with torch.no_grad():
        rebuilt = scene_batch(*tracks_inputs(batch).values(), VisualPoolingConfig(), kin)
    assert torch.equal(rebuilt.nbr_mask, batch.nbr_mask)
    for name in FEATURE_FIELDS[:1] + FEATURE_FIELDS[2:]:
        torch.testing.assert_close(getattr(rebuilt, name), getattr(batch, name), rtol=0, atol=1e-5,
                                   msg=name)
    torch.testing.assert_close(rebuilt.hist, batch.hist, rtol=0, atol=0)


def test_headings_from_positions_equal_the_prepared_ones_after_the_first_step(prepared):
    batch, kin = _all_test_samples(prepared)
    agents = torch.cat([batch.hist[:, None], batch.nbr_hist], 1)    # (B, A, T, 2)
    _, _, heading = step_kinematics(agents)
    present = batch.agent_mask[:, :, None].expand_as(heading[..., 1:])
    torch.testing.assert_close(heading[..., 1:][present], kin.heading[..., 1:][present], rtol=0, atol=2e-3)


def test_grid_keeps_one_lane_either_side_within_90_ft_and_the_last_slot_wins():
    t = 3
    dy = torch.tensor([0.0, 2.0 * CELL_LENGTH_M, 2.0 * CELL_LENGTH_M + 0.1, 0.0, 95 * 0.3048, 0.0])
    xy = torch.zeros(1, 6, t, 2)
    xy[0, :, :, 1] = dy[:, None]
    lane = torch.tensor([[-1, 1, 1, 2, 0, 0]])
    mask = torch.tensor([[True, True, True, True, True, False]])
    nbr_hist, nbr_mask = grid_neighbours(xy, lane, mask)
    # Slot 0: left lane alongside (cell 6); slots 1 and 2 share right-lane row 8 (cell 34): slot 2 wins;
    # slot 3 two lanes away, slot 4 beyond 90 ft and slot 5 masked are dropped.
    assert torch.nonzero(nbr_mask[0]).flatten().tolist() == [6, 34]
    assert nbr_hist[0, 34, -1, 1].item() == pytest.approx(dy[2].item())


def small_student_run(root: Path, data: Path) -> Path:
    torch.manual_seed(0)
    cfg = StudentConfig(hidden=16, encoding=16, decoder=DecoderConfig(hidden=16))
    run = root / "student"
    run.mkdir()
    save_checkpoint(run / "checkpoint.pt", {"kind": "student", "config": {
        "model": to_dict(cfg), "data": {"dir": str(data)}}, "model": build_model("student", cfg).state_dict()})
    return run


@pytest.fixture(scope="module")
def tracks_graph(prepared):
    run = small_student_run(prepared, prepared / "prep")
    out = prepared / "tracks.onnx"
    code = export_main(["onnx", str(run), "--out", str(out), "--inputs", "tracks", "--verify",
                        "--samples", "48", "--json", str(prepared / "tracks.json")])
    return code, out, json.loads((prepared / "tracks.json").read_text())


def test_tracks_graph_verifies_against_eval_outputs_on_prepared_samples(tracks_graph):
    code, _, report = tracks_graph
    assert code == 0, report["verify"]["problems"]
    verify = report["verify"]
    assert verify["ok"] and verify["samples"] == 48
    assert report["inputs"]["target_xy"] == ["batch", 8, 2]          # the student's own 8 steps
    assert report["inputs"]["neighbour_xy"] == ["batch", "neighbours", 8, 2]
    for key in ("features.visual", "features.context", "prepared.traj", "onnx.traj"):
        assert verify["max_scaled_err"][key] <= 1e-5, key
    gap = verify["from_positions"]
    assert np.isfinite([gap["rmse_eval_m"], gap["rmse_graph_m"]]).all()


def test_every_graph_input_and_output_is_documented_with_metadata(tracks_graph):
    import onnx

    _, path, _ = tracks_graph
    proto = onnx.load(str(path))
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["hltp.graph"] == "tracks" and meta["hltp.model_kind"] == "student"
    assert meta["history_steps"] == "8" and meta["future_steps"] == "25" and meta["sample_rate_hz"] == "5"
    assert meta["traj_layout"] == "mu_x,mu_y,sigma_x,sigma_y,rho" and meta["mode_order"] == "m = lon * n_lat + lat"
    assert json.loads(meta["lat_classes"]) == ["keep", "left", "right"]
    assert json.loads(meta["lon_classes"]) == ["normal", "brake"]
    assert len(meta["hltp.config_hash"]) == 16 and meta["hltp_version"] and meta["fasnn_version"]
    for value in [*proto.graph.input, *proto.graph.output]:
        assert value.doc_string, value.name


def test_neighbour_slots_are_a_dynamic_axis(tracks_graph, prepared):
    from hltp_export.onnx import ort_session

    _, path, _ = tracks_graph
    session = ort_session(path)
    batch, _ = _all_test_samples(prepared)
    inputs = {k: v[:3].numpy() for k, v in tracks_inputs(batch.last_steps(8)).items()}
    full = session.run(["traj"], inputs)[0]
    occupied = np.flatnonzero(inputs["neighbour_mask"].any(0))     # drop slots empty in all three
    fewer = {k: (v[:, occupied] if k != "target_xy" else v) for k, v in inputs.items()}
    np.testing.assert_allclose(session.run(["traj"], fewer)[0], full, rtol=0, atol=1e-5)


BLOCK_IMPORTS = textwrap.dedent("""
    import runpy, sys

    class Blocked:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("hltp", "hltp_export", "hltp_energy", "fasnn", "torch"):
                raise ImportError(f"{name} is blocked: the example must not need it")
            return None

    sys.meta_path.insert(0, Blocked())
""")
RUN_SCRIPT = "sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__')"


def test_example_predicts_from_an_ngsim_file_without_hltp(tracks_graph, prepared):
    _, path, _ = tracks_graph
    (trajectories,) = (prepared / "sim").glob("*.txt")
    result = subprocess.run([sys.executable, "-c", BLOCK_IMPORTS + RUN_SCRIPT, str(EXAMPLE), str(path),
                             str(trajectories), "--vehicles", "2"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    heads = [ln for ln in lines if ln.startswith("vehicle ")]
    assert len(heads) == 2 and all(" / " in h and "(p = " in h for h in heads)
    assert sum(ln.strip().startswith("+") for ln in lines) == 2 * 5   # 1 ... 5 s for each
    blocked = subprocess.run([sys.executable, "-c", BLOCK_IMPORTS + "import hltp"], capture_output=True,
                             text=True, timeout=60)
    assert blocked.returncode != 0 and "blocked" in blocked.stderr  # the blocker works


def test_int8_export_is_measured_against_fp32(prepared, capsys):
    import onnx

    run = prepared / "student"  # written by the tracks_graph fixture's run
    if not run.exists():
        small_student_run(prepared, prepared / "prep")
    out = prepared / "q.onnx"
    assert export_main(["onnx", str(run), "--out", str(out), "--inputs", "tracks", "--quantize", "int8",
                        "--samples", "16", "--json", str(prepared / "q.json")]) == 0
    printed = capsys.readouterr().out
    assert "RMSE of the most likely mode: int8" in printed and "batch 256 median" in printed
    q = json.loads((prepared / "q.json").read_text())["quantization"]
    assert q["samples"] == 16 and (prepared / "q.fp32.onnx").exists()
    assert q["size_bytes"]["int8"] < q["size_bytes"]["fp32"]
    assert q["max_abs_diff_traj_mean_m"] > 0  # the graph really runs int8 kernels
    # What int8 error means is the accuracy it costs: dynamic int8 rounds each activation
    # tensor to 1/255 of its range, a noise far below the model's own error, so the RMSE
    # moves by a small fraction of itself; a broken graph moves it by its own size. The
    # worst single point is no bound: how int8 kernels round differs between CPUs (VNNI or not).
    rmse = q["rmse_m"]
    assert abs(rmse["int8"] - rmse["fp32"]) <= 0.05 * rmse["fp32"], rmse
    assert set(q["latency_ms"]) == {"batch_1", "batch_256"}
    proto = onnx.load(str(out))
    assert "DynamicQuantizeLinear" in {n.op_type for n in proto.graph.node}
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["hltp.quantization"].startswith("int8") and meta["hltp.graph"] == "tracks"
    assert all(v.doc_string for v in [*proto.graph.input, *proto.graph.output])
