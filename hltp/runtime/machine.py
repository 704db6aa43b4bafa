"""What a measurement ran on: CPU model, torch's CPU capability, threads, versions, commit.

Every benchmark and every generated result records :func:`machine_stamp`, because speed,
bf16 and int8 behaviour differ between CPU classes (AVX2, AVX-512, AMX): a figure is only
meaningful with the machine that produced it.

>>> stamp = machine_stamp(threads=1)
>>> sorted(stamp) == sorted(STAMP_KEYS)
True
>>> stamp["threads"]
1
>>> format_stamp({"cpu": "X", "torch_cpu_capability": "AVX2", "threads": 2, "torch": "2.13.0",
...               "python": "3.11.7", "commit": "abc1234"})
'X, torch CPU capability AVX2, 2 thread(s), torch 2.13.0, Python 3.11.7, commit abc1234'
"""

from __future__ import annotations

import platform
import subprocess
from pathlib import Path

STAMP_KEYS = ("cpu", "torch_cpu_capability", "threads", "torch", "python", "commit")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :mod:`platform`)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def git_commit(folder: str | Path | None = None) -> str:
    """Short commit of the checkout holding ``folder`` (this package by default), else ``unknown``."""
    where = Path(folder) if folder else Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(where), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def machine_stamp(threads: int | None = None) -> dict[str, object]:
    """``{cpu, torch_cpu_capability, threads, torch, python, commit}`` of this process.

    ``threads`` defaults to torch's intra-op thread count.
    """
    import torch

    return {
        "cpu": cpu_model(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "threads": int(threads if threads is not None else torch.get_num_threads()),
        "torch": torch.__version__.split("+")[0],
        "python": platform.python_version(),
        "commit": git_commit(),
    }


def format_stamp(stamp: dict[str, object]) -> str:
    """One line for a table's caption."""
    return (f"{stamp['cpu']}, torch CPU capability {stamp['torch_cpu_capability']}, "
            f"{stamp['threads']} thread(s), torch {stamp['torch']}, Python {stamp['python']}, "
            f"commit {stamp['commit']}")
