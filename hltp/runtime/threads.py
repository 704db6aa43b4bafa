"""``--threads N`` for every compute command: one budget of cores, never oversubscribed.

torch's default takes every core of the machine for each process, so two jobs
on two cores run four busy threads that spin against each other, and each job
runs many times slower than with one thread. Every compute command therefore
takes ``--threads N`` (:func:`hltp.cli.args.add_threads_argument`); its default,
:func:`default_threads`, is the cores this process may run on
(``os.sched_getaffinity``) that other jobs leave idle right now (their idle
time over a tenth of a second in ``/proc/stat``; the load average where there is
no ``/proc/stat``), divided among
the DDP ranks of this machine (``LOCAL_WORLD_SIZE``) and the data-loading
workers. :func:`apply_threads`
sets torch's intra-op and inter-op threads and ``OMP_NUM_THREADS`` (inherited
by data workers and subprocesses), and warns in one line on stderr when the
load average already exceeds the cores.

>>> load_warning(load=3.5, cores=2, threads=2)
'warning: load average 3.5 already exceeds the 2 available cores; --threads 2 competes with the other jobs (timings will vary)'
>>> load_warning(load=1.0, cores=2, threads=2) is None
True
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Callable, Iterator, TextIO

from hltp.errors import UserError

THREADS_HELP = ("torch intra-/inter-op and OpenMP threads; by default the idle cores (those of this "
                "process's CPU affinity that other jobs leave free) divided among the DDP ranks "
                "on this machine")

# How long busy_cores watches the CPUs: /proc/stat counts in 1/100 s ticks, so a tenth of a
# second tells a busy core from an idle one and costs every command that much once.
BUSY_WINDOW_S = 0.1
PROC_STAT = Path("/proc/stat")


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, not the machine's total)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def default_threads(workers: int = 0, ranks: int | None = None, load: float | None = None) -> int:
    """The available cores shared by ``ranks`` processes (default ``LOCAL_WORLD_SIZE``),
    each with ``workers`` data-loading workers besides itself; at least 1.

    Available means in this process's CPU affinity and not already busy: other
    jobs hold ``load`` cores (default :func:`busy_cores`), so only the rest
    (rounded) is shared out. Threads beyond the idle cores only spin against the
    other jobs and slow every one of them down.

    >>> default_threads(ranks=1, load=0.0) == available_cores()
    True
    >>> default_threads(ranks=1, load=available_cores() + 3.0)
    1
    """
    if ranks is None:
        ranks = int(os.environ.get("LOCAL_WORLD_SIZE", "1"))
    cores = available_cores()
    idle = cores - (busy_cores() if load is None else load)
    usable = min(cores, max(1, int(idle + 0.5)))
    return max(1, usable // (max(1, ranks) * (1 + max(0, workers))))


def cpu_ticks(cpus: set[int], stat: str) -> tuple[int, int]:
    """(total, idle) jiffies of ``cpus`` in the text of ``/proc/stat`` (idle includes iowait).

    >>> cpu_ticks({1}, "cpu  9 0 9 9 0 0 0 0\\ncpu0 5 0 5 5 0 0 0 0\\ncpu1 4 0 1 6 2 0 0 0\\n")
    (13, 8)
    """
    total = idle = 0
    for line in stat.splitlines():
        name, *fields = line.split() or [""]
        if name.startswith("cpu") and name[3:].isdigit() and int(name[3:]) in cpus:
            ticks = [int(f) for f in fields[:8]]  # user nice system idle iowait irq softirq steal
            total += sum(ticks)
            idle += ticks[3] + ticks[4]
    return total, idle


def busy_cores(window_s: float = BUSY_WINDOW_S) -> float:
    """How many of this process's cores other jobs keep busy now.

    Their busy share over ``window_s`` seconds in ``/proc/stat``, times the
    cores; where that file is missing, the 1-minute load average. Not the load
    average everywhere: it counts tasks waiting on the disk and lags a minute, so
    it can report a core busy that is idle now.
    """
    cores = available_cores()
    try:
        cpus = os.sched_getaffinity(0)
        before = cpu_ticks(cpus, PROC_STAT.read_text())
        time.sleep(window_s)
        after = cpu_ticks(cpus, PROC_STAT.read_text())
        total, idle = after[0] - before[0], after[1] - before[1]
    except (AttributeError, OSError, ValueError):  # not Linux, or no readable /proc
        total = idle = 0
    if total <= 0:  # no reading, or no tick passed
        return min(float(cores), load_average())
    return cores * (1.0 - idle / total)


def load_average() -> float:
    """The 1-minute load average (0 where the system has none)."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0


def load_warning(*, load: float, cores: int, threads: int) -> str | None:
    """The warning line when the 1-minute load average exceeds the available cores, else None."""
    if load <= cores:
        return None
    return (f"warning: load average {load:.1f} already exceeds the {cores} available cores; "
            f"--threads {threads} competes with the other jobs (timings will vary)")


def apply_threads(threads: int | None = None, *, workers: int = 0, warn: bool = True,
                  stream: TextIO | None = None) -> int:
    """Use ``threads`` (None: :func:`default_threads`) threads in this process; returns the count.

    Inter-op threads can be set only once per process, and not after parallel
    work began: a later call leaves them as they are (recorded by
    :func:`thread_info`) instead of failing.
    """
    import torch  # here, not at the top: the CLI imports this module to build --help

    n = default_threads(workers) if threads is None else int(threads)
    if n < 1:
        raise UserError(f"--threads must be at least 1, got {n}")
    torch.set_num_threads(n)
    if torch.get_num_interop_threads() != n:
        try:
            torch.set_num_interop_threads(n)
        except RuntimeError:  # already set, or parallel work already started
            pass
    os.environ["OMP_NUM_THREADS"] = str(n)
    os.environ["MKL_NUM_THREADS"] = str(n)
    if warn and os.environ.get("LOCAL_RANK", "0") == "0":
        line = load_warning(load=load_average(), cores=available_cores(), threads=n)
        if line is not None:
            print(f"hltp: {line}", file=stream or sys.stderr)
    return n


def thread_info() -> dict[str, int]:
    """``{"torch", "interop", "cpu_count"}``: the thread counts in use, for JSON reports."""
    import torch

    return {"torch": torch.get_num_threads(), "interop": torch.get_num_interop_threads(),
            "cpu_count": available_cores()}


def apply_threads_argument(args: argparse.Namespace) -> None:
    """If the parsed command has ``--threads``, apply it and store the count used in ``args.threads``."""
    if hasattr(args, "threads"):
        args.threads = apply_threads(args.threads)


def process_pool(workers: int) -> ProcessPoolExecutor:
    """``workers`` worker processes, started by spawn: a forked child inherits torch's thread
    pools mid-state and can deadlock in them."""
    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))


@contextlib.contextmanager
def parallel_map(workers: int) -> Iterator[Callable]:
    """A ``map`` over ``workers`` processes (:func:`process_pool`); the builtin for one."""
    if workers <= 1:
        yield map
        return
    with process_pool(workers) as pool:
        yield pool.map
