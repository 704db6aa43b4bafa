"""Configs as TOML: 'hltp config show', RUN/config.toml accepted by --config, paths
stored relative to the run folder."""

from __future__ import annotations

import json
import shutil
import tomllib

import torch

import tiny_registry
from hltp import cli
from hltp.training.checkpoint import save_checkpoint
from hltp.config import to_dict
from hltp.models.registry import build_model, default_config
from hltp.training.run_config import RunConfig
from hltp.training import runs
from hltp.training.runs import TrainRequest, prepare_trainer, train
from hltp_export.runs import load_run


def test_config_show_prints_toml_that_config_reads_back(tmp_path, capsys):
    assert cli.main(["config", "show", "student", "--set", "model.hidden=32",
                     "--set", "train.lr=3e-4", "--set", "objective.kdm.learned=false"]) == 0
    text = capsys.readouterr().out
    tables = tomllib.loads(text)
    assert tables["model"]["hidden"] == 32 and tables["train"]["lr"] == 3e-4
    assert tables["objective"]["kdm"]["learned"] is False
    assert tables["model"]["decoder"]["hidden"] == 80  # nested tables kept
    (tmp_path / "c.toml").write_text(text)
    assert cli.main(["config", "show", "student", "--config", str(tmp_path / "c.toml")]) == 0
    assert capsys.readouterr().out == text


def test_teacher_defaults_with_an_unset_value_round_trip(tmp_path, capsys):
    assert cli.main(["config", "show", "teacher"]) == 0
    text = capsys.readouterr().out
    assert 'hist_steps = "none"' in text  # TOML has no null
    (tmp_path / "t.toml").write_text(text)
    assert cli.main(["config", "show", "teacher", "--config", str(tmp_path / "t.toml")]) == 0
    assert capsys.readouterr().out == text


def _run(out, **kw):
    req = dict(kind="teacher", data=str(out.parent / "memory"), out=str(out), epochs=1, batch_size=16, seed=5)
    req.update(kw)
    train(TrainRequest(**req), registry=tiny_registry, data=tiny_registry.MemoryData())
    return json.loads((out / "config.json").read_text())


def test_a_run_writes_config_toml_that_config_accepts(tmp_path):
    first = _run(tmp_path / "a", overrides=["train.lr=0.005", "model.hidden=8", "train.progress=false",
                                            "objective.distill_weight=0.5"])
    toml_text = (tmp_path / "a" / "config.toml").read_text()
    assert tomllib.loads(toml_text)["model"]["hidden"] == 8
    second = _run(tmp_path / "b", config_file=str(tmp_path / "a" / "config.toml"))
    for section in ("train", "model", "objective"):
        assert second[section] == first[section], section
    assert first["data"]["dir"] == "../memory"  # relative to the run folder


def test_train_precedence_defaults_toml_set_flags(tmp_path, monkeypatch):
    """hltp train: a flag wins over --set, which wins over the TOML (hltp.config.resolve)."""
    toml = tmp_path / "t.toml"
    toml.write_text("[train]\nepochs = 2\nlr = 0.1\nbatch_size = 8\n[model]\nhidden = 12\n")
    resolved = {}

    def fake_train(req):
        trainer, _ = prepare_trainer(req, registry=tiny_registry, data=tiny_registry.MemoryData())
        resolved.update(train=trainer.cfg.train, model=trainer.cfg.model)
        return []

    monkeypatch.setattr(runs, "train", fake_train)
    assert cli.main(["train", "teacher", "--data", str(tmp_path / "memory"), "--out", str(tmp_path / "r"),
                     "--config", str(toml), "--set", "train.epochs=3", "--set", "train.lr=0.01",
                     "--set", "model.hidden=10", "--epochs", "1", "--no-progress"]) == 0
    tc = resolved["train"]
    assert (tc.epochs, tc.lr, tc.batch_size, tc.seed) == (1, 0.01, 8, 0)  # flag, --set, TOML, default
    assert resolved["model"]["hidden"] == 10


def test_train_request_takes_typed_overrides(tmp_path):
    typed = _run(tmp_path / "typed", overrides={"train.lr": 0.005, "model.hidden": 8, "train.progress": False})
    text = _run(tmp_path / "text", overrides=["train.lr=0.005", "model.hidden=8", "train.progress=false"])
    for section in ("train", "model", "objective"):
        assert typed[section] == text[section], section
    assert typed["train"]["lr"] == 0.005 and typed["model"]["hidden"] == 8


def test_a_run_folder_moved_with_its_data_still_finds_it(tmp_path):
    root = tmp_path / "project"
    (root / "data").mkdir(parents=True)
    (root / "runs" / "s").mkdir(parents=True)
    cfg = default_config("cslstm")
    save_checkpoint(root / "runs" / "s" / "checkpoint.pt", {
        "kind": "cslstm", "config": {"model": to_dict(cfg), "data": {"dir": "../../data"}},
        "model": build_model("cslstm", cfg).state_dict()})
    moved = tmp_path / "elsewhere"
    shutil.move(str(root), str(moved))
    loaded = load_run(moved / "runs" / "s")
    assert loaded.data_dir is not None and loaded.data_dir.resolve() == (moved / "data").resolve()
    torch.testing.assert_close(next(loaded.model.parameters()).abs().sum() > 0, torch.tensor(True))


def test_a_run_config_with_the_old_data_length_names_still_loads():
    """Runs from before the *_steps rename stored data.hist_len/fut_len (RunConfig.from_dict)."""
    old = {"kind": "student", "train": {"epochs": 2}, "model": {},
           "data": {"dir": "../data", "hash": "ab", "hist_len": 16, "fut_len": 25}}
    cfg = RunConfig.from_dict(old)
    assert cfg.data == {"dir": "../data", "hash": "ab", "hist_steps": 16, "fut_steps": 25}
    assert cfg.to_dict()["data"] == cfg.data
