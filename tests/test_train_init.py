"""Fine-tuning: ``--init RUN`` starts from RUN's weights, ``--freeze`` keeps modules there,
both recorded in the config, and a killed fine-tuning run resumes exactly (mirroring on)."""

from __future__ import annotations

import json

import pytest
import torch

import tiny_registry
from hltp.errors import UserError
from hltp.training import trainer as trainer_module
from hltp.training.checkpoint import load_checkpoint
from hltp.training.run_config import run_relative
from hltp.training.runs import TrainRequest, train

OVERRIDES = ["train.checkpoint_every_steps=2", "train.progress=false"]


def run(out, data_seed=0, **kw):
    base = dict(kind="teacher", data="memory", out=str(out), epochs=1, batch_size=16, seed=5,
                overrides=list(OVERRIDES))
    base.update(kw)
    return train(TrainRequest(**base), registry=tiny_registry,
                 data=tiny_registry.MemoryData(seed=data_seed))


@pytest.fixture(scope="module")
def pretrained(tmp_path_factory):
    out = tmp_path_factory.mktemp("init") / "pre"
    run(out, epochs=1)
    return out


def test_init_loads_weights_and_freeze_keeps_them(pretrained, tmp_path):
    pre = load_checkpoint(pretrained)["model"]
    run(tmp_path / "frozen", data_seed=10, init=str(pretrained), freeze=("body",))
    frozen = load_checkpoint(tmp_path / "frozen")
    for k in pre:
        if k.startswith("body."):
            assert torch.equal(frozen["model"][k], pre[k]), k      # loaded, then never moved
        else:
            assert not torch.equal(frozen["model"][k], pre[k]), k  # trained on
    cfg = json.loads((tmp_path / "frozen" / "config.json").read_text())
    assert cfg["init"]["run"] == run_relative(pretrained, tmp_path / "frozen")
    assert cfg["init"]["freeze"] == ["body"] and cfg["init"]["epochs"] == 1
    assert cfg["init"]["data_hash"] == "memory-0-96-40-40" and cfg["data"]["hash"] == "memory-10-96-40-40"
    assert "# init: {'run'" in (tmp_path / "frozen" / "config.toml").read_text()

    run(tmp_path / "free", data_seed=10, init=str(pretrained))
    scratch = tmp_path / "scratch"
    run(scratch, data_seed=10)
    free, fresh = load_checkpoint(tmp_path / "free")["model"], load_checkpoint(scratch)["model"]
    assert not torch.equal(free["body.0.weight"], pre["body.0.weight"])
    assert not torch.equal(free["body.0.weight"], fresh["body.0.weight"])


def test_killed_fine_tuning_resumes_exactly(pretrained, tmp_path, monkeypatch):
    kw = dict(data_seed=10, init=str(pretrained), freeze=("lat",), epochs=2,
              overrides=OVERRIDES + ["train.mirror=true"])
    straight = run(tmp_path / "straight", **kw)

    calls = {"n": 0}
    original = trainer_module.Trainer.save

    def dying_save(self, finished=False):
        original(self, finished)
        calls["n"] += 1
        if calls["n"] == 3:  # the start, after 2 steps, after 4 steps (of 6): mid-epoch 1
            raise KeyboardInterrupt("killed")

    monkeypatch.setattr(trainer_module.Trainer, "save", dying_save)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path / "killed", **kw)
    monkeypatch.setattr(trainer_module.Trainer, "save", original)
    ckpt = load_checkpoint(tmp_path / "killed")
    assert ckpt["epoch"] == 0 and ckpt["step_in_epoch"] == 4
    resumed = run(tmp_path / "killed", resume=True, data_seed=10, epochs=2)
    assert [r["train_loss"] for r in resumed] == [r["train_loss"] for r in straight]
    a, b = load_checkpoint(tmp_path / "killed")["objective"], load_checkpoint(tmp_path / "straight")["objective"]
    for k in b:
        assert torch.equal(a[k], b[k]), k
    assert load_checkpoint(tmp_path / "killed")["config"]["init"]["freeze"] == ["lat"]


def test_mirror_changes_training(pretrained, tmp_path):
    plain = load_checkpoint(pretrained)["history"]
    mirrored = run(tmp_path / "mirrored", overrides=OVERRIDES + ["train.mirror=true"])
    assert plain[0]["train_loss"] != mirrored[0]["train_loss"]


def test_init_and_freeze_errors(pretrained, tmp_path):
    with pytest.raises(UserError, match="--freeze keeps modules .* give --init"):
        run(tmp_path / "a", freeze=("body",))
    with pytest.raises(UserError, match="no module 'encoder'; its modules: body, traj, lat, lon"):
        run(tmp_path / "b", init=str(pretrained), freeze=("encoder",))
    with pytest.raises(UserError, match="--init .* is a teacher checkpoint, expected a student"):
        run(tmp_path / "c", kind="student", init=str(pretrained))
    with pytest.raises(UserError, match="--init .*weights do not fit"):
        run(tmp_path / "d", init=str(pretrained), overrides=OVERRIDES + ["model.hidden=8"])
