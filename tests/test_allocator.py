"""hltp.runtime.allocator: freed big buffers are reused instead of mapped afresh each time."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hltp import cli
from hltp.runtime import allocator

# A child that allocates a 64 MB array and reports, from glibc's mallinfo2, how much of the
# heap is mmapped while it lives and how much freed memory the heap holds after it is gone.
CHILD = """
import ctypes, numpy as np
from hltp.runtime.allocator import keep_freed_memory

class Info(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
                 "fordblks", "keepcost")]

libc = ctypes.CDLL(None)
libc.mallinfo2.restype = Info
applied = keep_freed_memory()
a = np.ones(16 << 20, dtype=np.float32)
mapped = libc.mallinfo2().hblkhd
del a
print(applied, mapped, libc.mallinfo2().fordblks)
"""

MB = 1 << 20


def child_report(keep: str) -> tuple[str, int, int]:
    env = dict(os.environ, HLTP_KEEP_FREED_MEMORY=keep)
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip(f"no glibc mallinfo2 here: {out.stderr.strip().splitlines()[-1]}")
    applied, mapped, free = out.stdout.split()
    return applied, int(mapped), int(free)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt: Linux only")
def test_a_big_buffer_comes_from_the_heap_and_stays_there_when_freed():
    applied, mapped, free = child_report("1")
    if applied != "True":
        pytest.skip("this C library has no mallopt or refuses the threshold")
    off_applied, off_mapped, off_free = child_report("0")
    assert off_applied == "False"
    assert off_mapped >= 64 * MB and off_free < 64 * MB  # by default: its own mapping, unmapped on free
    assert mapped < 64 * MB and free >= 64 * MB          # kept: heap memory, kept for the next batch


def test_compute_commands_keep_freed_memory_and_others_do_not(monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(cli, "keep_freed_memory", lambda: calls.append(1))
    assert cli.main(["eval", "--baseline", "cv", "--data", "/nonexistent", "--threads", "1"]) == 2
    assert calls == [1]
    cli.main(["config", "show", "teacher"])
    assert calls == [1]
    capsys.readouterr()


def test_turned_off_by_the_environment(monkeypatch):
    monkeypatch.setenv("HLTP_KEEP_FREED_MEMORY", "0")
    assert allocator.keep_freed_memory() is False


def test_a_refused_mmap_threshold_leaves_the_trim_threshold_alone(monkeypatch):
    calls = []

    class Libc:
        def __init__(self, accepts):
            self.accepts = accepts

        def mallopt(self, param, value):
            calls.append(param)
            return int(param in self.accepts)

    monkeypatch.setattr(allocator.ctypes, "CDLL", lambda name: Libc(accepts={allocator.M_TRIM_THRESHOLD}))
    assert allocator.keep_freed_memory() is False and calls == [allocator.M_MMAP_THRESHOLD]
    calls.clear()
    monkeypatch.setattr(allocator.ctypes, "CDLL",
                        lambda name: Libc(accepts={allocator.M_MMAP_THRESHOLD, allocator.M_TRIM_THRESHOLD}))
    assert allocator.keep_freed_memory() is True
    assert calls == [allocator.M_MMAP_THRESHOLD, allocator.M_TRIM_THRESHOLD]
    monkeypatch.setattr(allocator.ctypes, "CDLL", lambda name: object())  # a C library without mallopt
    assert allocator.keep_freed_memory() is False
