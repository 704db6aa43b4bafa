"""--threads: the default budget, what it sets, where it is recorded, the load warning."""

from __future__ import annotations

import json
import os

import pytest
import torch

import tiny_registry
from hltp import cli
from hltp.runtime import threads
from hltp.training.runs import TrainRequest, train
from hltp_export import cli as export_cli


@pytest.fixture(autouse=True)
def restore_threads():
    """apply_threads changes the process: its torch threads and OpenMP variables."""
    before, env = torch.get_num_threads(), {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    yield
    torch.set_num_threads(before)
    for k, v in env.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def test_default_divides_the_available_cores_among_ranks_and_workers(monkeypatch):
    monkeypatch.setattr(threads.os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
    monkeypatch.setattr(threads, "busy_cores", lambda: 0.0)  # an idle machine
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    assert threads.available_cores() == 8 and threads.default_threads() == 8
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "2")
    assert threads.default_threads() == 4 and threads.default_threads(workers=1) == 2
    monkeypatch.setenv("LOCAL_WORLD_SIZE", "16")
    assert threads.default_threads() == 1


def test_default_leaves_the_cores_other_jobs_keep_busy(monkeypatch):
    monkeypatch.setattr(threads.os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
    monkeypatch.delenv("LOCAL_WORLD_SIZE", raising=False)
    assert threads.default_threads(load=0.4) == 8 and threads.default_threads(load=3.2) == 5
    assert threads.default_threads(load=3.2, ranks=2) == 2 and threads.default_threads(load=12.0) == 1
    monkeypatch.setattr(threads, "busy_cores", lambda: 6.9)  # what the CLI default reads
    assert threads.default_threads() == 1 and threads.apply_threads(None, warn=False) == 1


def test_busy_cores_are_the_busy_share_of_this_processs_cpus_over_the_window(monkeypatch, tmp_path):
    stat = tmp_path / "stat"
    # cpu0 and cpu2 are ours; cpu1 (not in the affinity) is ignored whatever it does.
    before = ("cpu  0 0 0 0 0 0 0 0\ncpu0 100 0 0 100 0 0 0 0\ncpu1 0 0 0 0 0 0 0 0\n"
              "cpu2 50 0 0 50 0 0 0 0\nintr 1\n")
    after = ("cpu  0 0 0 0 0 0 0 0\ncpu0 175 0 5 115 5 0 0 0\ncpu1 900 0 0 0 0 0 0 0\n"
             "cpu2 50 0 0 150 0 0 0 0\nintr 2\n")
    monkeypatch.setattr(threads, "PROC_STAT", stat)
    monkeypatch.setattr(threads.os, "sched_getaffinity", lambda pid: {0, 2}, raising=False)
    monkeypatch.setattr(threads.time, "sleep", lambda s: stat.write_text(after))
    # cpu0: 80 of 100 ticks busy (iowait counts as idle); cpu2: 0 of 100.
    stat.write_text(before)
    assert threads.busy_cores() == pytest.approx(2 * 80 / 200)
    stat.write_text(before)
    assert threads.default_threads(ranks=1) == 1  # 1.2 cores idle
    stat.write_text(before)
    monkeypatch.setattr(threads.time, "sleep", lambda s: None)  # no tick passed: the load average
    monkeypatch.setattr(threads, "load_average", lambda: 0.25)
    assert threads.busy_cores() == 0.25
    stat.unlink()  # no /proc/stat: the load average, at most the cores
    monkeypatch.setattr(threads, "load_average", lambda: 7.5)
    assert threads.busy_cores() == 2.0
    monkeypatch.setattr(threads, "load_average", lambda: 0.6)
    assert threads.busy_cores() == 0.6 and threads.default_threads(ranks=1) == 1


def test_apply_sets_torch_and_openmp_and_can_be_called_again(capsys, monkeypatch):
    monkeypatch.setattr(threads, "busy_cores", lambda: 0.0)  # the same default in both calls below
    assert threads.apply_threads(1) == 1
    assert torch.get_num_threads() == 1 and os.environ["OMP_NUM_THREADS"] == "1"
    assert threads.apply_threads(2) == 2  # a second call (inter-op already fixed) does not fail
    assert torch.get_num_threads() == 2 and os.environ["OMP_NUM_THREADS"] == "2"
    assert threads.apply_threads(None) == threads.default_threads()
    info = threads.thread_info()
    assert info["torch"] == threads.default_threads() and info["cpu_count"] == threads.available_cores()
    assert capsys.readouterr().err == ""


def test_one_line_warning_when_the_load_already_exceeds_the_cores(monkeypatch, capsys):
    cores = threads.available_cores()
    monkeypatch.setattr(threads, "load_average", lambda: cores + 1.5)
    threads.apply_threads(1)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"load average {cores + 1.5:.1f} already exceeds the {cores}" in err
    assert err.startswith("hltp: warning:") and "--threads 1" in err
    threads.apply_threads(1, warn=False)
    monkeypatch.setenv("LOCAL_RANK", "1")  # only one rank per machine says it
    threads.apply_threads(1)
    monkeypatch.setattr(threads, "load_average", lambda: cores - 0.5)
    monkeypatch.setenv("LOCAL_RANK", "0")
    threads.apply_threads(1)
    assert capsys.readouterr().err == ""


COMMANDS = ("simulate", "prepare", "train", "eval", "predict", "demo", "bench", "energy")


@pytest.mark.parametrize("command", COMMANDS)
def test_every_compute_command_takes_threads(command, capsys):
    with pytest.raises(SystemExit):
        cli.main([command, "--help"])
    assert "--threads N" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        cli.main([command, "--threads", "0"])
    assert e.value.code == 2 and "must be at least 1" in capsys.readouterr().err


@pytest.mark.parametrize("fmt", ("onnx", "nir"))
def test_export_takes_threads(fmt, capsys):
    with pytest.raises(SystemExit):
        export_cli.main([fmt, "--help"])
    assert "--threads N" in capsys.readouterr().out


def test_run_config_records_the_threads_it_trained_with(tmp_path):
    base = dict(kind="teacher", data="memory", epochs=1, batch_size=16, overrides=["train.progress=false"])
    train(TrainRequest(out=str(tmp_path / "a"), threads=1, **base), registry=tiny_registry,
          data=tiny_registry.MemoryData())
    assert torch.get_num_threads() == 1
    assert json.loads((tmp_path / "a" / "config.json").read_text())["train"]["threads"] == 1
    torch.set_num_threads(2)
    train(TrainRequest(out=str(tmp_path / "b"), **base), registry=tiny_registry, data=tiny_registry.MemoryData())
    assert json.loads((tmp_path / "b" / "config.json").read_text())["train"]["threads"] == 2
    # A resume records this machine's threads, not the saved run's.
    train(TrainRequest(out=str(tmp_path / "a"), resume=True, epochs=2, threads=2, kind="teacher",
                       data="memory"), registry=tiny_registry, data=tiny_registry.MemoryData())
    from hltp.training.checkpoint import load_checkpoint

    assert load_checkpoint(tmp_path / "a")["config"]["train"]["threads"] == 2


def test_eval_json_records_threads(tmp_path):
    assert cli.main(["simulate", "--out", str(tmp_path / "sim"), "--minutes", "0.5", "--lanes", "2",
                     "--seed", "3", "--no-progress", "--threads", "1"]) == 0
    assert cli.main(["prepare", "--format", "ngsim", "--input", str(tmp_path / "sim"), "--out",
                     str(tmp_path / "prep"), "--no-progress", "--threads", "1"]) == 0
    out = tmp_path / "cv.json"
    assert cli.main(["eval", "--baseline", "cv", "--data", str(tmp_path / "prep"), "--json", str(out),
                     "--no-progress", "--threads", "1"]) == 0
    report = json.loads(out.read_text())
    assert report["threads"] == {"torch": 1, "interop": torch.get_num_interop_threads(),
                                 "cpu_count": threads.available_cores()}
