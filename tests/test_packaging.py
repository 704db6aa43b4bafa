"""The two distributions stay separate: fasnn imports nothing of the application."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_import_fasnn_does_not_import_the_application() -> None:
    code = (
        "import sys, fasnn\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('hltp', 'hltp_export', 'hltp_energy')]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_fasnn_sources_import_only_their_dependencies() -> None:
    allowed = {"torch", "snntorch", "numpy", "fasnn", "__future__", "math", "typing",
               "dataclasses", "functools", "collections", "warnings", "enum", "contextlib"}
    for path in (REPO / "fasnn").glob("*.py"):
        for line in path.read_text().splitlines():
            words = line.split()
            if len(words) >= 2 and words[0] in ("import", "from") and not line.startswith(" "):
                top = words[1].split(".")[0]
                assert top in allowed or top == "", f"{path.name}: imports {top}"


@pytest.mark.slow
def test_fasnn_wheel_contains_only_fasnn(tmp_path: Path) -> None:
    pytest.importorskip("setuptools")
    # Build from a copy: an in-tree build would leave build/ and *.egg-info in the source.
    source = tmp_path / "fasnn"
    shutil.copytree(REPO / "fasnn", source,
                    ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         "-q", "-w", str(tmp_path / "dist"), str(source)],
        check=True,
    )
    (wheel,) = (tmp_path / "dist").glob("fasnn-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        meta = z.read(next(n for n in names if n.endswith("METADATA"))).decode()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"fasnn", next(t for t in tops if t.endswith(".dist-info"))}
    requires = sorted(
        line.split(":", 1)[1].split(">")[0].split("=")[0].split("<")[0].strip()
        for line in meta.splitlines() if line.startswith("Requires-Dist:")
    )
    assert requires == ["numpy", "snntorch", "torch"]


@pytest.mark.slow
def test_every_application_package_is_in_the_wheel(tmp_path: Path) -> None:
    # A package folder missing from the package list works in an editable install and is
    # absent from the wheel (hltp.experiments once was: `hltp demo` failed there). setup.py
    # finds the packages; the built wheel must hold every folder with an __init__.py.
    pytest.importorskip("setuptools")
    source = tmp_path / "src"
    for name in ("hltp", "export", "energy"):
        shutil.copytree(REPO / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy(REPO / name, source / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(tmp_path / "dist"), str(source)], check=True)
    (wheel,) = (tmp_path / "dist").glob("hltp-*.whl")
    with zipfile.ZipFile(wheel) as z:
        in_wheel = {str(Path(n).parent).replace("/", ".") for n in z.namelist() if n.endswith("/__init__.py")}
    on_disk = set()
    for top, folder in {"hltp": "hltp", "hltp_export": "export", "hltp_energy": "energy"}.items():
        for init in (REPO / folder).rglob("__init__.py"):
            on_disk.add(".".join([top, *init.parent.relative_to(REPO / folder).parts]))
    assert {"hltp.training", "hltp.data.readers", "hltp_export"} <= on_disk
    assert in_wheel == on_disk
