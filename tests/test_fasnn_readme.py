"""The Python examples in fasnn/README.md (the PyPI page) run and show the stated shapes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "fasnn" / "README.md"


def test_readme_examples_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("onnxscript")
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) == 4
    monkeypatch.chdir(tmp_path)  # the export example writes step.onnx here
    scope: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), scope)
    assert tuple(scope["out"].spikes.shape) == (8, 32, 64)
    assert tuple(scope["out"].spectrum.shape) == (5, 32, 64)
    assert tuple(scope["out"].features().shape) == (32, 448)  # 64 * (2 + 5)
    assert tuple(scope["spectrum"].shape) == (5, 32, 64)
    assert (tmp_path / "step.onnx").stat().st_size > 0
    assert tuple(scope["held"].spikes.shape) == (25, 32, 64)
    assert tuple(scope["y"].shape) == (25, 32, 5)
    assert tuple(scope["spike"].shape) == (32, 64)
