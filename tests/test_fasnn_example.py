"""examples/fasnn_sinusoids.py: every ablation variant learns the two-frequency task."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest
import torch
from single_thread import one_thread  # noqa: F401 (autouse fixture)

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "fasnn_sinusoids.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("fasnn_sinusoids", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up here
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


def test_task_data_has_the_stated_frequencies(example) -> None:
    cfg = example.TaskConfig(noise=0.0)
    x, y = example.make_sinusoids(64, cfg, torch.Generator().manual_seed(0))
    assert x.shape == (16, 64, 1) and set(y.tolist()) == {0, 1}
    # The dominant DFT bin of each noise-free sequence is its class's frequency (1 or 4 cycles).
    peak = torch.fft.rfft(x[:, :, 0], dim=0).abs().argmax(dim=0)
    assert torch.equal(peak, torch.tensor(cfg.freqs, dtype=torch.long)[y])
    # Sampled peaks lie within a quarter period of phase of the true peak: a >= 0.8 gives
    # at least 0.8 cos(pi / 4) for 4 cycles in 16 samples; a <= 1.2 bounds every sample.
    peaks = x.abs().amax(dim=0).squeeze(-1)
    assert peaks.min() >= 0.8 * math.cos(math.pi / 4) and peaks.max() <= 1.2 + 1e-6


@pytest.mark.parametrize("variant, accuracy", [
    ("SNN", 0.88), ("A-SNN", 0.88), ("F-SNN", 0.98), ("FA-SNN", 0.98),
])
def test_each_variant_learns_two_sinusoid_frequencies(example, variant: str, accuracy: float) -> None:
    # 100 Adam steps of batch 64 on 16-sample sinusoids of 1 vs 4 cycles (random phase,
    # amplitude 0.8..1.2, noise 0.1), 1000 held-out sequences; chance is 0.5.
    # Seed 0 measured 0.923, 0.921, 1.000, 1.000 (SNN, A-SNN, F-SNN, FA-SNN).
    cfg = example.TaskConfig(train_steps=100, seed=0)
    assert example.train_variant(variant, cfg) >= accuracy


def test_main_prints_one_accuracy_per_variant(example, capsys) -> None:
    assert example.main(["--variants", "SNN", "FA-SNN", "--train-steps", "3", "--no-progress"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0].strip() for line in lines[1:]] == ["SNN", "FA-SNN"]
    assert all("test accuracy" in line for line in lines[1:])
    with pytest.raises(SystemExit) as exit_info:
        example.main(["--help"])
    assert exit_info.value.code == 0
