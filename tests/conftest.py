"""Shared fixtures. Tests that read ../shared/data skip cleanly where it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("HLTP_SHARED", REPO.parent / "shared"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``, or skip the test when it is not there."""
    data = SHARED / "data"
    if not data.is_dir():
        pytest.skip(f"shared data not found at {data}")
    return data


@pytest.fixture(autouse=True)
def no_load_warning(monkeypatch):
    """A busy test machine would add hltp's load-average warning to stderr, which many tests
    read line by line; tests of the warning set the load average themselves."""
    import hltp.runtime.threads

    monkeypatch.setattr(hltp.runtime.threads, "load_average", lambda: 0.0)
