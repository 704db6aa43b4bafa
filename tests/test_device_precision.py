"""--device cuda and --precision bf16|fp32: flags, recorded config, clear errors without a GPU."""

from __future__ import annotations

import json

import pytest
import torch

import tiny_registry
from hltp import cli
from hltp.data.synthetic import synthetic_batch
from hltp.errors import UserError
from hltp.evaluation.evaluate import EvalConfig, evaluate, evaluate_model
from hltp.models.fusion import FusionConfig, FusionModule
from hltp.models.registry import build_model, default_config
from hltp.training.registry import build_objective
from hltp.runtime.precision import autocast, check_precision, cpu_has_native_bf16, run_recurrent
from hltp.training.runs import TrainRequest, train
from single_thread import one_thread  # noqa: F401 (autouse fixture)

BASE = dict(kind="teacher", data="memory", epochs=1, batch_size=16, overrides=["train.progress=false"])
no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error of a machine without CUDA")


def test_autocast_runs_matmuls_in_bf16_only_when_asked():
    lin = torch.nn.Linear(3, 2)
    x = torch.randn(4, 3)
    with autocast("cpu", "bf16"):
        assert lin(x).dtype == torch.bfloat16
    with autocast("cpu", "fp32"):
        assert lin(x).dtype == torch.float32


native_bf16 = pytest.mark.skipif(not cpu_has_native_bf16(),
                                 reason="this CPU has no native bf16: the commands refuse bf16 (tested)")


def test_bf16_on_a_cpu_without_native_bf16_is_one_line_naming_the_capability(tmp_path, capsys):
    if cpu_has_native_bf16():
        assert check_precision("bf16", "cpu") == "bf16"
        return
    capability = torch.backends.cpu.get_cpu_capability()
    out = tmp_path / "bf16"
    with pytest.raises(UserError, match=f"torch CPU capability {capability}.*use --precision fp32"):
        train(TrainRequest(out=str(out), precision="bf16", **BASE), registry=tiny_registry,
              data=tiny_registry.MemoryData())
    assert not out.exists()
    assert check_precision("bf16", "cuda:0") == "bf16"  # a GPU's bf16 is native
    capsys.readouterr()
    assert cli.main(["eval", "--baseline", "cv", "--data", str(tmp_path / "none"), "--precision", "bf16"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and capability in err


@pytest.mark.parametrize("rnn", [torch.nn.LSTM(5, 7, batch_first=True), torch.nn.GRU(5, 7)])
def test_recurrent_layers_under_cpu_bf16_autocast_match_fp32(rnn):
    # A bare float32 input under autocast is what fails on a CPU without a bf16 LSTM kernel.
    x = torch.randn(3, 4, 5)
    full, _ = rnn(x)
    with autocast("cpu", "bf16"):
        half, _ = run_recurrent(rnn, x)
    expected = torch.bfloat16 if cpu_has_native_bf16() else torch.float32
    assert half.dtype == expected
    torch.testing.assert_close(half.float(), full, rtol=0.02, atol=0.02 if cpu_has_native_bf16() else 1e-6)


@native_bf16
def test_bf16_training_records_its_precision_and_stays_finite(tmp_path):
    history = train(TrainRequest(out=str(tmp_path / "bf16"), precision="bf16", **BASE),
                    registry=tiny_registry, data=tiny_registry.MemoryData())
    config = json.loads((tmp_path / "bf16" / "config.json").read_text())
    assert config["train"]["precision"] == "bf16" and config["train"]["device"] == "cpu"
    assert all(torch.isfinite(torch.tensor([r["train_loss"], r["val_loss"]])).all() for r in history)
    fp32 = train(TrainRequest(out=str(tmp_path / "fp32"), **BASE), registry=tiny_registry,
                 data=tiny_registry.MemoryData())
    assert json.loads((tmp_path / "fp32" / "config.json").read_text())["train"]["precision"] == "fp32"
    assert fp32[0]["train_loss"] != history[0]["train_loss"]  # the forward really ran in bf16


def test_unknown_precision_is_refused_before_writing(tmp_path):
    with pytest.raises(UserError, match="unknown precision 'fp16'"):
        train(TrainRequest(out=str(tmp_path / "r"), **(BASE | {"overrides": ["train.precision=fp16"]})),
              registry=tiny_registry, data=tiny_registry.MemoryData())
    assert not (tmp_path / "r").exists()


def test_bf16_evaluation_is_close_to_fp32():
    data = tiny_registry.MemoryData()
    model = tiny_registry.TinyModel(tiny_registry.TinyConfig())
    full = evaluate(model, data.split("test")).compute()
    half = evaluate(model, data.split("test"), precision="bf16").compute()
    assert half["rmse_avg_m"] == pytest.approx(full["rmse_avg_m"], rel=0.05)


@no_cuda
def test_cuda_without_a_gpu_is_one_clear_line(tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(UserError, match="CUDA is not available"):
        train(TrainRequest(out=str(out), device="cuda", **BASE), registry=tiny_registry,
              data=tiny_registry.MemoryData())
    assert not out.exists()
    model = tiny_registry.TinyModel(tiny_registry.TinyConfig())
    with pytest.raises(UserError, match="CUDA is not available"):
        evaluate_model(model, "tiny", tmp_path / "no-data", EvalConfig(device="cuda"))
    capsys.readouterr()
    assert cli.main(["eval", "--baseline", "cv", "--data", str(tmp_path / "no-data"), "--device", "cuda"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "CUDA is not available" in err


def test_precision_flag_choices(capsys):
    for command in ("train", "eval"):
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        assert "--precision {fp32,bf16}" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli.main(["train", "teacher", "--data", "d", "--out", "o", "--precision", "fp16"])
    assert "invalid choice: 'fp16'" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["teacher", "student", "cslstm"])
def test_every_model_trains_a_step_under_cpu_bf16_autocast(kind):
    grads = {}
    for precision in ("fp32", "bf16"):
        torch.manual_seed(0)
        model = build_model(kind, default_config(kind))
        objective = build_objective(kind, model).train()
        with autocast("cpu", precision):
            out = objective(synthetic_batch(6))
        out.total.backward()
        assert torch.isfinite(out.total)
        grads[precision] = {n: p.grad for n, p in model.named_parameters() if p.grad is not None}
    assert grads["bf16"].keys() == grads["fp32"].keys() and grads["fp32"]
    assert all(torch.isfinite(g).all() for g in grads["bf16"].values())
    # bf16 keeps 8 significant bits (relative rounding 2**-8, 0.4 %) per operation; through a
    # whole model and its loss the error grows, so: the whole gradient within 3 % of fp32's in
    # norm, each parameter's within 10 % of its own norm, plus 1e-3 of the largest norm for a
    # gradient that is nearly zero in fp32 (a bias before a normalization layer).
    fp32, bf16 = grads["fp32"], grads["bf16"]
    diff = torch.cat([(bf16[n].float() - g).flatten() for n, g in fp32.items()])
    whole = torch.cat([g.flatten() for g in fp32.values()])
    assert diff.norm() <= 0.03 * whole.norm()
    floor = 1e-3 * max(g.norm() for g in fp32.values())
    far = {n: f"{(bf16[n].float() - g).norm() / g.norm():.3f}" for n, g in fp32.items()
           if (bf16[n].float() - g).norm() > 0.1 * g.norm() + floor}
    assert not far, far


def test_fusion_attention_under_bf16_autocast_matches_fp32():
    torch.manual_seed(0)
    fuse = FusionModule(FusionConfig(d_model=16, heads=4, ff=32, layers=2)).eval()
    temporal, spatial = torch.randn(3, 4, 24), torch.randn(3, 4, 8)
    full, st_full = fuse(temporal, spatial)
    with autocast("cpu", "bf16"):
        half, st_half = fuse(temporal, spatial)
    assert half.dtype == torch.bfloat16
    torch.testing.assert_close(half.float(), full, rtol=0.05, atol=0.05)
    torch.testing.assert_close(st_half.float(), st_full, rtol=0.05, atol=0.01)
