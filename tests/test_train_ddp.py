"""Two CPU processes on gloo train exactly like one process with the same global batch."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

import tiny_registry
from hltp.training.runs import TrainRequest, train

TESTS = Path(__file__).resolve().parent
OVERRIDES = ["train.progress=false", "model.dropout=0.0"]


@pytest.mark.slow
def test_two_process_ddp_equals_single_process(tmp_path):
    out = tmp_path / "ddp"
    script = tmp_path / "ddp_child.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(TESTS)!r})
        import torch
        import tiny_registry
        from hltp.runtime.distributed import shutdown
        from hltp.training.runs import TrainRequest, prepare_trainer
        trainer, env = prepare_trainer(
            TrainRequest(kind="teacher", data="memory", out={str(out)!r}, epochs=2, batch_size=16,
                         seed=3, overrides={OVERRIDES!r}),
            registry=tiny_registry, data=tiny_registry.MemoryData())
        assert env.world == 2 and trainer.local_batch == 8
        history = trainer.fit()
        torch.save({{"state": trainer.objective.state_dict(), "history": history}},
                   {str(tmp_path)!r} + f"/rank{{env.rank}}.pt")
        shutdown(env)
    """))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone",
                           "--nproc-per-node", "2", str(script)],
                          capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]

    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=False) for r in (0, 1)]
    for k, v in ranks[0]["state"].items():
        torch.testing.assert_close(ranks[1]["state"][k], v, rtol=0, atol=0)  # DDP keeps ranks in sync

    single = train(TrainRequest(kind="teacher", data="memory", out=str(tmp_path / "single"), epochs=2,
                                batch_size=16, seed=3, overrides=OVERRIDES),
                   registry=tiny_registry, data=tiny_registry.MemoryData())
    ref = torch.load(tmp_path / "single" / "checkpoint.pt", weights_only=False)["objective"]
    for k, v in ref.items():
        torch.testing.assert_close(ranks[0]["state"][k], v, rtol=1e-4, atol=1e-5)

    # Losses and validation metrics are reduced over both ranks: they equal the single process's.
    for dist_row, row in zip(ranks[0]["history"], single):
        for key in ("train_loss", "val_loss", "val_rmse_1s", "val_rmse_5s", "val_min_ade", "val_nll",
                    "val_maneuver_acc"):
            assert dist_row[key] == pytest.approx(row[key], rel=1e-4), key
    for a, b in zip(ranks[0]["history"], ranks[1]["history"]):
        assert a["val_rmse_avg"] == b["val_rmse_avg"] and a["train_loss"] == b["train_loss"]
    # Only rank 0 wrote the run folder, once: one header and two epoch rows.
    assert len((out / "metrics.csv").read_text().splitlines()) == 3


def test_ranks_leave_the_group_together_after_a_clean_run(tmp_path):
    # Rank 0 is still busy (writing its last checkpoint) when rank 1 is done: rank 1 must not tear
    # the group down and exit before rank 0 gets there.
    script = tmp_path / "leave_child.py"
    script.write_text(textwrap.dedent(f"""
        import time
        from hltp.runtime.distributed import init_distributed, shutdown
        env = init_distributed("cpu")
        if env.rank == 0:
            time.sleep(1.0)
        entered = time.time()
        shutdown(env)
        with open({str(tmp_path)!r} + f"/rank{{env.rank}}.txt", "w") as f:
            f.write(f"{{entered}} {{time.time()}}")
    """))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone",
                           "--nproc-per-node", "2", str(script)],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (entered0, _), (_, left1) = [map(float, (tmp_path / f"rank{r}.txt").read_text().split()) for r in (0, 1)]
    assert left1 >= entered0
