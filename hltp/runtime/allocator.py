"""Keep freed memory in the process: big tensors stop paying for fresh pages on every batch.

glibc's ``malloc`` serves every request above its mmap threshold (128 KiB at
first, rising to at most 32 MiB as it adapts) with a fresh ``mmap`` and returns
it to the system on ``free``; the next batch's tensor of the same size is new memory again,
and the kernel clears and maps each of its pages on first touch. The teacher's
activations are such tensors ((B, 192, 150) floats in the iTransformer, 29 MB at
batch 256), so without reuse a large evaluation batch is slower per sample than a
small one. :func:`keep_freed_memory` raises the mmap and trim thresholds (1 and 2
GiB) so freed memory stays in the heap and is reused (what it gains is measured by
``benchmarks/model_speed.py`` with ``HLTP_KEEP_FREED_MEMORY=0|1``; docs/performance.md).

The cost: the process keeps its peak heap until it exits. Every compute command
(those with ``--threads``) calls it at start; ``HLTP_KEEP_FREED_MEMORY=0`` turns it
off. Where ``mallopt`` does not exist (macOS, musl) or refuses the threshold, nothing
changes.
"""

from __future__ import annotations

import ctypes
import os

M_TRIM_THRESHOLD = -1  # glibc's mallopt parameter numbers (malloc.h)
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 1 << 30
TRIM_THRESHOLD = (1 << 31) - 1  # the largest int mallopt takes


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds for this process; True if they were raised."""
    if os.environ.get("HLTP_KEEP_FREED_MEMORY", "1") == "0":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library this process already runs on
    except (OSError, AttributeError, TypeError):  # no mallopt (macOS, musl), or no CDLL(None) (Windows)
        return False
    # The mmap threshold first: setting either one stops glibc adapting them, so a refused
    # mmap threshold must leave the trim threshold alone (a fixed small mmap threshold is slower).
    if mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) != 1:
        return False
    return mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
