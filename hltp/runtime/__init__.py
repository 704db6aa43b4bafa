"""Runtime of every command: threads, memory reuse, precision, distributed ranks, progress bars."""
