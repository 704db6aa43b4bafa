"""Every benchmark records the machine it ran on (``hltp.runtime.machine.machine_stamp``)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from hltp.runtime.machine import STAMP_KEYS

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("*.py"))


def _calls(path: Path) -> set[str]:
    return {node.func.id for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)}


@pytest.mark.parametrize("script", BENCHMARKS, ids=lambda p: p.name)
def test_every_benchmark_stamps_its_output_with_the_machine(script):
    # A figure without its CPU cannot be compared (bf16 and int8 differ between CPU classes).
    assert {"machine_stamp", "format_stamp"} <= _calls(script)
    assert '"machine": stamp' in script.read_text()  # and into its JSON


def test_a_benchmark_json_holds_the_cpu_capability_and_threads(tmp_path):
    import torch

    out = tmp_path / "layer.json"
    script = next(p for p in BENCHMARKS if p.name == "fasnn_layer.py")
    run = subprocess.run([sys.executable, str(script), "--batch-size", "2", "--steps", "2", "--features", "3",
                          "--repeats", "1", "--warmup", "0", "--variants", "SNN", "--threads", "1",
                          "--json", str(out)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    machine = json.loads(out.read_text())["machine"]
    assert sorted(machine) == sorted(STAMP_KEYS) and machine["threads"] == 1
    assert machine["torch_cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert f"torch CPU capability {machine['torch_cpu_capability']}, 1 thread(s)" in run.stdout
