"""Resumable, seeded training: SIGKILL mid-epoch + --resume == uninterrupted; same seed == same run."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

import tiny_registry
from hltp.training.checkpoint import load_checkpoint
from hltp.errors import UserError
from hltp.training.runs import TrainRequest, train

TESTS = Path(__file__).resolve().parent
OVERRIDES = ["train.checkpoint_every_steps=2", "train.progress=false"]


def request(out: Path, **kw) -> TrainRequest:
    base = dict(kind="teacher", data="memory", out=str(out), epochs=3, batch_size=16, seed=5,
                overrides=list(OVERRIDES))
    base.update(kw)
    return TrainRequest(**base)


def run_tiny(out: Path, **kw) -> list[dict]:
    return train(request(out, **kw), registry=tiny_registry, data=tiny_registry.MemoryData())


def final_state(out: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(out)["objective"]


def test_sigkill_mid_epoch_then_resume_matches_uninterrupted(tmp_path):
    killed = tmp_path / "killed"
    script = tmp_path / "child.py"
    # The child kills itself with SIGKILL right after its first mid-epoch checkpoint of epoch 2
    # (6 steps an epoch, one every 2 steps: after step 2 of epoch 2), so the kill lands at the
    # same step however loaded the machine is.
    script.write_text(textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {str(TESTS)!r})
        import tiny_registry
        from hltp.training.runs import TrainRequest, train
        from hltp.training.trainer import Trainer

        save = Trainer.save

        def save_then_die(self, finished=False):
            save(self, finished)
            if self.epoch == 1 and self.step_in_epoch > 0:
                os.kill(os.getpid(), signal.SIGKILL)

        Trainer.save = save_then_die
        train(TrainRequest(kind="teacher", data="memory", out={str(killed)!r}, epochs=3,
                           batch_size=16, seed=5, overrides={OVERRIDES!r}),
              registry=tiny_registry, data=tiny_registry.MemoryData())
    """))
    child = subprocess.run([sys.executable, str(script)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           timeout=300)
    assert child.returncode == -signal.SIGKILL
    ckpt = load_checkpoint(killed)
    assert not ckpt["finished"] and ckpt["epoch"] == 1 and ckpt["step_in_epoch"] == 2
    assert len((killed / "metrics.csv").read_text().splitlines()) == 2  # header and epoch 1

    history = run_tiny(killed, resume=True)
    reference = run_tiny(tmp_path / "straight")
    assert [r["epoch"] for r in history] == [1, 2, 3]
    for a, b in zip(history, reference):
        assert a["train_loss"] == pytest.approx(b["train_loss"], rel=1e-6)
        assert a["val_rmse_avg"] == pytest.approx(b["val_rmse_avg"], rel=1e-6)
    resumed, straight = final_state(killed), final_state(tmp_path / "straight")
    assert resumed.keys() == straight.keys()
    for k in straight:
        torch.testing.assert_close(resumed[k], straight[k], rtol=1e-5, atol=1e-6)


def test_same_seed_same_metrics_and_other_seed_differs(tmp_path):
    a = run_tiny(tmp_path / "a", epochs=2)
    b = run_tiny(tmp_path / "b", epochs=2)
    c = run_tiny(tmp_path / "c", epochs=2, seed=6)
    keys = ["train_loss", "val_loss", "val_rmse_avg", "val_nll", "param_log_var"]
    for ra, rb in zip(a, b):
        assert [ra[k] for k in keys] == [rb[k] for k in keys]
    assert a[-1]["val_rmse_avg"] != c[-1]["val_rmse_avg"]
    csv_a = (tmp_path / "a" / "metrics.csv").read_text().splitlines()
    assert csv_a[0].startswith("epoch,") and len(csv_a) == 3
    assert "param_log_var" in csv_a[0] and "val_rmse_5s" in csv_a[0]


def test_learning_rate_follows_cosine_from_lr_to_lr_min(tmp_path):
    history = run_tiny(tmp_path / "r", epochs=2, overrides=OVERRIDES + ["train.lr=0.01", "train.lr_min=0.0001"])
    ckpt = load_checkpoint(tmp_path / "r")
    sched = ckpt["scheduler"]
    assert sched["T_0"] == 12 and sched["eta_min"] == pytest.approx(1e-4)
    # Last step of epoch 2 (step 11 of 12) used lr_min + (lr - lr_min) (1 + cos(pi 11/12)) / 2.
    import math
    expected = 1e-4 + (0.01 - 1e-4) * (1 + math.cos(math.pi * 11 / 12)) / 2
    assert history[-1]["lr"] == pytest.approx(expected, rel=1e-9)


def test_refuses_to_overwrite_a_run_and_resume_needs_one(tmp_path):
    run_tiny(tmp_path / "r", epochs=1)
    before = (tmp_path / "r" / "checkpoint.pt").read_bytes()
    with pytest.raises(UserError, match="already holds a run"):
        run_tiny(tmp_path / "r", epochs=1)
    assert (tmp_path / "r" / "checkpoint.pt").read_bytes() == before
    with pytest.raises(UserError, match="no checkpoint to resume"):
        run_tiny(tmp_path / "empty", resume=True)


def test_empty_train_split_is_refused_before_writing(tmp_path):
    with pytest.raises(UserError, match="train split is empty"):
        train(request(tmp_path / "r"), registry=tiny_registry, data=tiny_registry.MemoryData(n_train=0))
    assert not (tmp_path / "r").exists()
